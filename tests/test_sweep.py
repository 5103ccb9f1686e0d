"""`dads sweep`: configs x seeds as Ray Tune trials, fault retries, re-runs, refusals, the report."""

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import no_jax_cache_env, refused

from dads.config import ConfigError
from dads.metrics import read_metrics
from dads.statistics import iqm, mean_ci
from dads.sweep import Sweep, check_existing, parse_assignment, parse_seeds, report, trial_config, trial_name


def _iterations(run: Path) -> list[int]:
    return [int(r["iteration"]) for r in read_metrics(run)]


def test_local_sweep_retries_a_killed_trial_and_reports_the_trials_metrics(tmp_path, capsys):
    """Two trials (one grid point, two seeds: the report's statistics over seeds) on a local Ray
    cluster, one at a time; the first trial's worker is SIGKILLed after its second checkpoint,
    retried, and resumes from that checkpoint. The grid's product and trial names are tested
    without training below. One sweep for both: each `dads sweep` starts a Ray cluster and a JAX
    process (alone 60.6 s against 53.8 + 46.0 s for the two sweeps before, benchmarks section 21)."""
    out = tmp_path / "sw"
    names = ["num_alt_skills=4_seed=0", "num_alt_skills=4_seed=1"]
    run = out / names[0]
    fast = ["--set", "total_env_steps=3000", "--set", "checkpoint_every=1", "--set", "eval_every=1",
            "--set", "eval_skills=4", "--set", "episode_length=60", "--set", "hidden=32"]  # fmt: skip
    argv = ["sweep", "--seeds", "0-1", "--grid", "num_alt_skills=4", *fast, "--max-concurrent", "1"]
    # not the suite's compilation cache (a killed process could leave a torn entry in it, see
    # conftest): the CLI's own, in a directory of this test, whose torn entries the next process
    # drops at its start; the retried trial and the second one load what the killed one compiled
    proc = subprocess.Popen([sys.executable, "-m", "dads.cli", *argv, "--run-dir", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=no_jax_cache_env(tmp_path / "jax-cache"), start_new_session=True)  # fmt: skip
    try:
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None:  # wait for 2 rows and a checkpoint after them
            ckpts = sorted((run / "checkpoints").glob("ckpt_*.npz")) if run.is_dir() else []
            if (run / "metrics.csv").is_file() and len(_iterations(run)) >= 2 and len(ckpts) >= 2:
                break
            time.sleep(0.1)
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        before = read_metrics(run)
        pid = int((run / ".lock").read_text())  # the trainer holding the run: the Ray worker
        assert pid != proc.pid
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stderr[-3000:]
    result = json.loads(stdout)
    assert result["trials"] == names and sorted(result["trained"]) == names and not result["failed"]
    assert result["retries"] == {names[0]: 1}, stderr[-3000:]
    assert f"retry  {names[0]}" in stderr
    rows = read_metrics(run)
    assert _iterations(run) == list(range(1, len(rows) + 1))  # consecutive: none lost, none twice
    steps = [r["env_steps"] for r in rows]
    assert steps[-1] == 3000 and steps.count(3000) == 1  # the budget is reached once
    # resumed, not restarted: the rows before the kill are the very rows written then (a rerun
    # from zero would write the same numbers but another throughput)
    kept = len(before) - 1  # the newest row may be newer than the newest checkpoint
    assert [r["env_steps_per_s"] for r in rows[:kept]] == [r["env_steps_per_s"] for r in before[:kept]]
    assert list((tmp_path / "jax-cache").glob("*-cache"))  # the trials compiled into the CLI's cache

    finals = {}
    for n in names:  # ordinary run directories: config, metrics, TensorBoard, checkpoints, summary
        trial = out / n
        cfg = json.loads((trial / "config.json").read_text())
        assert cfg["method"]["num_alt_skills"] == int(n[15])
        assert cfg["seed"] == int(n[-1]) and cfg["hidden"] == 32
        assert (trial / "tb").is_dir() and list((trial / "checkpoints").glob("ckpt_*.npz"))
        assert json.loads((trial / "summary.json").read_text())["env_steps"] == 3000
        finals[n] = [r["eval_reward"] for r in read_metrics(trial) if math.isfinite(r["eval_reward"])][-1]
    # the report: one row (the grid point), the statistics of its 2 seeds' metrics.csv
    with open(out / "report" / "report.csv", newline="") as f:
        rep = list(csv.DictReader(f))
    assert [(r["num_alt_skills"], r["seeds"]) for r in rep] == [("4", "2")]
    seeds = np.array([finals[f"num_alt_skills=4_seed={s}"] for s in (0, 1)])
    assert float(rep[0]["mean"]) == pytest.approx(seeds.mean(), rel=1e-5)
    assert float(rep[0]["iqm"]) == pytest.approx(seeds.mean(), rel=1e-5)  # 2 seeds: nothing trimmed
    assert float(rep[0]["ci_low"]) <= float(rep[0]["mean"]) <= float(rep[0]["ci_high"])
    assert (out / "report" / "curves.png").stat().st_size > 5000
    assert "| num_alt_skills | seeds |" in (out / "report" / "report.md").read_text()
    assert json.loads((out / "sweep.json").read_text())["grid"] == {"num_alt_skills": [4]}

    # the same command again (on the sweep moved elsewhere): every trial is finished, so nothing
    # trains (Ray is not started)
    out = Path(shutil.move(out, tmp_path / "moved"))
    before_again = {n: (out / n / "metrics.csv").read_text() for n in names}
    from dads.cli import main

    assert main([*argv, "--run-dir", str(out)]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["trained"] == [] and again["finished_before"] == names
    assert {n: (out / n / "metrics.csv").read_text() for n in names} == before_again
    # a trial directory that holds a run of another config is refused, before anything runs
    assert refused(capsys, "holds a run with hidden=32", "sweep", "--seeds", "0",
                   "--grid", "num_alt_skills=4", *fast, "--set", "hidden=64", "--run-dir", out)  # fmt: skip


@pytest.mark.parametrize("argv,needle", [
    (["--grid", "no_such_field=1,2"], "unknown field 'no_such_field'"),
    (["--grid", "hidden="], "--grid hidden=: no values"),
    (["--grid", "hidden=32,"], "an empty value"),
    (["--grid", "hidden=a,b"], "'a' is not a int"),
    (["--grid", "hidden=32", "--grid", "hidden=64"], "given twice"),
    (["--grid", "hidden=32", "--set", "hidden=64"], "both in --grid and --set"),
    (["--set", "seed=3"], "use --seeds"),
    (["--set", "batch_size=0"], "--batch-size must be >= 1"),
    (["--seeds", "4-1"], "range is empty"),
    (["--seeds", "a"], "--seeds takes A-B"),
    (["--seeds", "0,0"], "repeated"),
    (["--address", "127.0.0.1:1"], "no Ray cluster reachable"),
    (["--address", "nohost"], "--address takes auto or HOST:PORT"),
    (["--max-concurrent", "0"], "--max-concurrent must be >= 1"),
    (["--cpus-per-trial", "0"], "--cpus-per-trial must be > 0"),
    (["--cpus-per-trial", "9999"], "--cpus-per-trial 9999: the Ray cluster has"),  # more than there are
])  # fmt: skip
def test_bad_sweep_specs_give_one_line_before_any_trial(argv, needle, tmp_path, capsys):
    out = tmp_path / "sw"
    assert refused(capsys, needle, "sweep", *argv, "--run-dir", out)
    assert not out.exists()  # nothing written, nothing started


def test_bad_sweep_commands_give_one_line(tmp_path, capsys, monkeypatch):
    assert refused(capsys, "needs --run-dir", "sweep")
    assert refused(capsys, "no such directory", "sweep", "--report", tmp_path / "nope")
    (tmp_path / "empty").mkdir()
    assert refused(capsys, "no run directories", "sweep", "--report", tmp_path / "empty")
    assert refused(capsys, "drop --run-dir", "sweep", "--report", tmp_path, "--run-dir", tmp_path)
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the extra were not installed
    assert refused(capsys, "pip install -e '.[sweep]'", "sweep", "--run-dir", tmp_path / "sw")


def test_the_core_package_never_imports_ray():
    code = ("import sys, dads.cli, dads.trainer, dads.sweep, dads.reproduce; "
            "sys.exit('ray' in sys.modules)")  # fmt: skip
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# ---- units ----------------------------------------------------------------------------------------
def test_seed_ranges_and_typed_assignments():
    assert parse_seeds("0-4") == (0, 1, 2, 3, 4) and parse_seeds("3") == (3,)
    assert parse_seeds("0,2,5") == (0, 2, 5)
    assert parse_assignment("num_alt_skills=50,100", "--grid") == ("num_alt_skills", [50, 100])
    assert parse_assignment("actor-lr=1e-4", "--set") == ("actor_lr", [1e-4])
    assert parse_assignment("xy_prior=false,true", "--grid") == ("xy_prior", [False, True])
    assert parse_assignment("xy_dims=0,1", "--set") == ("xy_dims", ["0,1"])  # --set does not split
    assert parse_assignment("hidden=32,32", "--grid") == ("hidden", [32])  # repeated values once
    assert trial_name({"xy_prior": False, "skills_run": "a/b"}, 2) == "xy_prior=False_skills_run=a-b_seed=2"


def test_trials_are_the_product_of_the_grid_times_the_seeds(tmp_path):
    sw = Sweep.from_args("point-mass", "0-2", ["hidden=32,64", "xy_prior=true,false"],
                         ["total_env_steps=500"], str(tmp_path))  # fmt: skip
    trials = sw.trials()
    assert len(trials) == 2 * 2 * 3 and len({t.name for t in trials}) == 12
    t = trials[-1]
    assert (t.cfg.hidden, t.cfg.xy_prior, t.cfg.seed, t.cfg.total_env_steps) == (64, False, 2, 500)
    assert Path(t.cfg.run_dir) == (tmp_path / t.name).absolute() and t.cfg.progress is False


def test_a_trial_config_older_than_a_field_is_rerun_and_another_config_refused(tmp_path):
    (t,) = Sweep.from_args("point-mass", "0", [], ["total_env_steps=500"], str(tmp_path)).trials()
    run = Path(t.cfg.run_dir)
    run.mkdir(parents=True)
    saved = t.cfg.flat()  # the flat config.json of an older run
    del saved["reward_dtype"]  # written before the field existed
    (run / "config.json").write_text(json.dumps({**saved, "total_env_steps": 300}))
    check_existing([t])  # its default is what the sweep asks for; a new budget is allowed
    (run / "config.json").write_text(json.dumps({**saved, "hidden": 7}))
    with pytest.raises(ConfigError, match="holds a run with hidden=7"):
        check_existing([t])
    (run / "config.json").write_text("[1, 2]")
    with pytest.raises(ConfigError, match="not a JSON object .*; move that run away"):
        check_existing([t])


def test_algorithm_flag_and_skills_run_paths(tmp_path, monkeypatch):
    import dads.sweep

    seen = {}

    def fake_run_sweep(sweep, *args, **kwargs):  # stands in for Ray: only the sweep's spec matters here
        seen["sweep"] = sweep
        return {"failed": {"x": "boom"}}

    monkeypatch.setattr(dads.sweep, "run_sweep", fake_run_sweep)
    from dads.cli import main

    assert main(["sweep", "--algorithm", "diayn", "--seeds", "1", "--run-dir", str(tmp_path)]) == 1  # failed
    (t,) = seen["sweep"].trials()
    assert t.cfg.algorithm == "diayn" and t.cfg.seed == 1
    monkeypatch.chdir(tmp_path)
    given = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"
    rel = os.path.relpath(given, tmp_path)
    sets = ["algorithm=hierarchical", f"skills_run={rel}", "goal=6,6"]
    sw = Sweep.from_args("point-mass", "0", [], sets, "sw")
    # trials run in Tune's own directories
    assert sw.trials()[0].cfg.method.skills_run == str(given.resolve())


def test_baselines_take_their_own_defaults():
    from dads.methods.gcrl import DEFAULTS as GCRL
    from dads.methods.mbrl import DEFAULTS as MBRL

    g = trial_config("point-mass", {"algorithm": "gcrl", "goal_reward": "sparse"})
    assert (g.algorithm, g.env, g.method.goal_reward) == ("gcrl", "point-mass", "sparse")
    assert g.method.goal_range == GCRL["goal_range"]
    m = trial_config("ant-xy-offpolicy", {"algorithm": "mbrl", "mbrl_variant": "weak-oracle"})
    assert (m.algorithm, m.env, m.method.mbrl_variant, m.hidden) == ("mbrl", "ant", "weak-oracle",
                                                                      MBRL["hidden"])
    d = trial_config("point-mass", {"algorithm": "diayn"})
    assert d.algorithm == "diayn" and d.batch_size == 256  # a DIAYN run on the preset's schedule
    assert not hasattr(d.method, "num_alt_skills")  # without the preset's DADS fields
    with pytest.raises(ConfigError, match="skills_run=RUN"):
        trial_config("point-mass", {"algorithm": "hierarchical"})


def _fake_run(path: Path, cfg: dict, values: list[float]) -> None:
    path.mkdir(parents=True)
    (path / "config.json").write_text(json.dumps(cfg))
    lines = ["iteration,env_steps,eval_reward"]
    lines += [f"{i + 1},{100 * (i + 1)},{v}" for i, v in enumerate(values)]
    (path / "metrics.csv").write_text("\n".join(lines) + "\n")


def test_report_statistics_on_hand_made_runs(tmp_path):
    finals = [1.0, 2.0, 3.0, 10.0]  # IQM of 4 seeds: the middle two, (2 + 3) / 2
    for s, v in enumerate(finals):
        _fake_run(tmp_path / f"a{s}", {"hidden": 32, "seed": s}, [0.0, v, ""] if s == 0 else [0.0, v])
    _fake_run(tmp_path / "b0", {"hidden": 64, "seed": 0}, [5.0, 7.0])
    (tmp_path / "sweep.json").write_text(json.dumps({"grid": {"hidden": [32, 64]}}))
    res = report(tmp_path)
    a, b = res["rows"]
    assert (a["hidden"], a["seeds"], b["hidden"], b["seeds"]) == (32, 4, 64, 1)
    assert a["mean"] == pytest.approx(4.0) and a["iqm"] == pytest.approx(2.5)  # the empty cell is skipped
    assert a["ci_low"] < 4.0 < a["ci_high"] and b["mean"] == b["ci_low"] == b["ci_high"] == 7.0
    assert report(tmp_path, by=[])["rows"][0]["seeds"] == 5  # --by nothing: one row for all runs
    with pytest.raises(ConfigError, match="not a column"):
        report(tmp_path, metric="eval_delta")
    with pytest.raises(ConfigError, match="unknown field"):
        report(tmp_path, by=["nope"])


def test_statistics_against_hand_computed_values():
    assert float(iqm(np.array([1.0, 2.0, 3.0, 10.0]))) == 2.5
    assert float(iqm(np.array([4.0, 6.0]))) == 5.0
    m, lo, hi = mean_ci(np.array([[1.0], [1.0]]))
    assert m[0] == lo[0] == hi[0] == 1.0  # equal seeds: a zero-width interval
