"""Skill coverage and speed (``dads.evaluation``), the speed floor of Delta (``dads.tasks``), the
eval_coverage/eval_speed columns of a training run, checkpoints kept along a run
(``--keep-every``) and ``dads evaluate --along``."""

import contextlib
import csv
import io
import json
import math
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import TINY, TINY_DIAYN, forbid_compiled_init, refused

from dads.evaluation import (
    coverage_grid,
    coverage_metrics,
    sector_coverage,
    sector_of,
    skill_speed,
    skill_speeds,
)
from dads.skills import SkillPrior
from dads.tasks import navigation_metrics, speed_floor_delta

PM = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"  # exported: no kept checkpoints

# ---- pure functions, hand-computed -----------------------------------------------------------


def test_the_jitted_skill_quality_is_the_mean_of_its_parts_over_the_steps_alive():
    """``skill_quality`` and ``discriminator_quality`` compute their means in one jitted program:
    the same numbers as the functions they call, each run on its own on the transitions of the
    steps alive (a finished episode's later steps left out). The references are jitted too: op by
    op they compiled ~140 small programs (11 s in the suite)."""
    import jax

    from dads.evaluation import skill_quality
    from dads.intrinsic_reward import skill_rewards
    from dads.methods.diayn import SkillDiscriminator, discriminator_quality
    from dads.skill_dynamics import SkillDynamics

    prior = SkillPrior("continuous", 2)
    rng = np.random.default_rng(0)
    traj = np.cumsum(rng.normal(size=(7, 3, 5)), axis=0).astype(np.float32)  # (T + 1, skills, obs)
    alive = np.ones((7, 3), bool)
    alive[4:, 1] = False  # skill 1's episode ended after 3 steps
    skills = np.asarray(prior.grid(3), np.float32)[:3]
    dyn = SkillDynamics(input_dims=(2, 3, 4), target_dims=(0, 1), skill_dim=2, hidden=16)
    disc = SkillDiscriminator(input_dims=(0, 1), skill_dim=2, hidden=16, discrete=False)
    d_state, c_state = jax.jit(dyn.init)(jax.random.PRNGKey(1)), jax.jit(disc.init)(jax.random.PRNGKey(2))
    key = jax.random.PRNGKey(3)
    got = skill_quality(dyn, d_state, prior, traj, alive, skills, 6, key, (0, 1))
    got_d = discriminator_quality(disc, c_state, traj, alive, skills, (0, 1))
    # the parts on their own, on the 6 + 3 + 6 transitions alive
    mask = alive[1:].reshape(-1)
    o, n = traj[:-1].reshape(-1, 5)[mask], traj[1:].reshape(-1, 5)[mask]
    z = np.broadcast_to(skills, (6, 3, 2)).reshape(-1, 2)[mask]
    assert len(o) == 15
    lp = lambda a, b, c: dyn.log_prob(d_state, a, b, c)  # noqa: E731
    reward, _ = jax.jit(lambda o, z, n: skill_rewards(lp, o, z, n, key, prior, 6, "code"))(o, z, n)
    err = np.linalg.norm(np.asarray(jax.jit(dyn.predict)(d_state, o, z)) - n[:, :2], axis=-1)
    assert got["eval_reward"] == pytest.approx(float(np.mean(reward)), rel=1e-5)
    assert got["eval_prediction_error"] == pytest.approx(float(err.mean()), rel=1e-5)
    disc_reward = jax.jit(disc.rewards)(c_state, n, z, o)[0]
    assert got_d["eval_reward"] == pytest.approx(float(np.mean(disc_reward)), rel=1e-5)
    assert got["eval_distinctness"] == got_d["eval_distinctness"] > 0


def test_sector_coverage_counts_sectors_seen_from_the_start():
    start = np.array([[1.0, 1.0]] * 6)
    disp = np.array([[6.0, 0.0],     # 0 deg: sector 0
                     [6.0, 0.5],     # 4.8 deg: sector 0 again
                     [0.0, 6.0],     # 90 deg: sector 4
                     [-3.0, -4.0],   # 233.1 deg, exactly 5 m: sector 10 (225-247.5)
                     [1.0, 1.0],     # 1.4 m: too close
                     [0.0, -4.99]])  # 4.99 m: too close
    end = start + disp
    assert list(sector_of(start, end)) == [0, 0, 4, 10, 2, 12]
    assert sector_coverage(start, end) == 3 / 16
    # from the origin instead, the same ends are other displacements: (7, 1) 8.1 deg s0, (7, 1.5) s0,
    # (1, 7) 81.9 deg s3, (-2, -3) 3.6 m, (2, 2) 2.8 m, (1, -3.99) 4.1 m: two sectors
    assert sector_coverage(np.zeros((6, 2)), end) == 2 / 16


def test_every_sector_reached_is_full_coverage():
    angles = np.radians((np.arange(16) + 0.5) * 22.5)
    end = 6.0 * np.stack([np.cos(angles), np.sin(angles)], -1)
    assert sector_coverage(np.zeros((16, 2)), end) == 1.0
    assert sector_coverage(np.zeros((15, 2)), end[:15]) == 15 / 16
    assert sector_coverage(np.zeros((16, 2)), end, radius=6.5) == 0.0


def test_speed_is_the_median_straight_line_distance_per_step():
    start = np.zeros((3, 2))
    end = np.array([[3.0, 4.0], [6.0, 8.0], [0.0, 0.0]])
    np.testing.assert_allclose(skill_speeds(start, end, np.array([50, 20, 10])), [0.1, 0.5, 0.0])
    assert skill_speed(start, end, np.array([50, 20, 10])) == pytest.approx(0.1)
    assert skill_speed(start, end, 10) == pytest.approx(0.5)  # [0.5, 1.0, 0]: median 0.5


def test_coverage_metrics_of_a_rollout_count_the_steps_taken_alive():
    # 3 skills, 4 steps, obs (x, y, v): skill 0 runs +2 m/step in x, skill 1 reaches (0, -6) in 2
    # steps and its episode ends (the rollout holds its last observation), skill 2 stays
    traj = np.zeros((5, 3, 3))
    traj[:, 0, 0] = [0, 2, 4, 6, 8]
    traj[:, 1, 1] = [0, -3, -6, -6, -6]
    alive = np.ones((5, 3), bool)
    alive[3:, 1] = False
    m = coverage_metrics(traj, alive, (0, 1))
    assert m["eval_speed"] == pytest.approx(2.0)  # median of 2, 3 (6 m in 2 steps), 0
    assert m["eval_coverage"] == 2 / 16  # 8 m at 0 deg, 6 m at 270 deg
    assert set(coverage_metrics(traj, alive, (0,))) == {"eval_speed"}  # one x-y dim: no sectors


def test_the_coverage_grid_is_5x5_or_every_discrete_skill():
    grid = coverage_grid(SkillPrior("continuous", 2))
    assert grid.shape == (25, 2) and sorted(set(grid[:, 0])) == [-1.0, -0.5, 0.0, 0.5, 1.0]
    np.testing.assert_array_equal(coverage_grid(SkillPrior("discrete", 6)), np.eye(6))


def test_speed_floor_delta_of_a_straight_run():
    # 14 m at 0.1 m/step for 200 steps: there at step 140; sum_{t=1}^{140} (14 - 0.1 t) = 1960 - 987
    assert speed_floor_delta(14.0, 0.1, 200) == pytest.approx(973 / 200 / 14)  # 0.3475
    assert speed_floor_delta(1.0, 0.5, 4) == pytest.approx(0.125)  # d = 0.5, 0, 0, 0
    assert speed_floor_delta(10.0, 0.0, 50) == 1.0
    assert speed_floor_delta(2.0, 5.0, 10) == 0.0
    assert math.isnan(speed_floor_delta(0.0, 0.1, 200))


def test_speed_floor_delta_is_navigation_metrics_delta_of_that_run():
    goal = np.array([-8.4, 11.2])  # 14 m
    t = np.arange(1, 201)[:, None]
    positions = np.minimum(t * 0.1, 14.0) * goal / 14.0
    assert speed_floor_delta(14.0, 0.1, 200) == pytest.approx(navigation_metrics(positions, goal)["delta"])


def test_training_seconds_from_metrics_rows(tmp_path):
    from dads.protocols import training_seconds

    # 100 env steps per row at 100, 50, 100 and 1 env steps/s: 1, 2, 1 and 100 s, the last (a
    # paused process) counted as 5x the median 1.5 s; the first row's steps are the second's
    # difference; the last row is longer than the header (a run resumed across new columns)
    (tmp_path / "metrics.csv").write_text("iteration,env_steps,env_steps_per_s\n1,200,100\n2,300,50\n"
                                          "3,400,100\n4,500,1,0.5,0.1\n")  # fmt: skip
    steps, seconds = training_seconds(tmp_path)
    np.testing.assert_array_equal(steps, [200, 300, 400, 500])
    np.testing.assert_allclose(seconds, [1.0, 3.0, 4.0, 11.5])
    assert training_seconds(tmp_path / "nowhere") is None


# ---- a tiny run kept along the way ---------------------------------------------------------


@pytest.fixture(scope="module")
def kept_run(tmp_path_factory):
    from dads.cli import main

    run = tmp_path_factory.mktemp("kept") / "pm"
    # 8 envs: 104 env steps per 100 collected; initial collection 104, then 208, 312, 416, 520
    bar = io.StringIO()
    with contextlib.redirect_stderr(bar), contextlib.redirect_stdout(io.StringIO()):
        assert main(["train", "--run-dir", str(run), *TINY, "--total-env-steps", "520", "--keep-every", "200",
                     "--progress"]) == 0  # fmt: skip
    (run / "progress.txt").write_text(bar.getvalue())
    return run


def _rows(run):
    with open(run / "metrics.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_keep_every_keeps_the_checkpoints_that_pass_a_multiple(kept_run):
    from dads import checkpoint
    from dads.runs import CKPT_RE, list_checkpoints, list_kept

    rows = _rows(kept_run)
    steps = [104] + [int(r["env_steps"]) for r in rows]
    assert steps == [104, 208, 312, 416, 520]
    passing = [int(r["iteration"]) for r, before in zip(rows, steps, strict=False)
               if int(r["env_steps"]) // 200 > before // 200]  # fmt: skip
    kept = list_kept(kept_run)
    assert [int(CKPT_RE.search(p.name).group(1)) for p in kept] == passing == [1, 3]  # 200 and 400 passed
    # no replay buffer in a kept checkpoint; the rotating ones of this off-policy run have it
    from dads.runs import load_run

    template = load_run(kept_run).models.template()  # shapes only: what a checkpoint is read into
    assert checkpoint.load(kept[0], template)[2] == {}
    assert any(k.startswith("replay/") for k in checkpoint.load(list_checkpoints(kept_run)[0], template)[2])


def test_a_kept_checkpoint_loads_and_plans(kept_run, monkeypatch):
    import jax

    from dads.errors import CheckpointError
    from dads.runs import list_kept, load_run
    from dads.zero_shot import navigate

    forbid_compiled_init(monkeypatch)
    first = load_run(kept_run, checkpoint=list_kept(kept_run)[0])
    newest = load_run(kept_run)
    assert (first.meta["iteration"], first.meta["env_steps"]) == (1, 208)
    assert newest.meta["iteration"] == 4
    leaves = zip(jax.tree_util.tree_leaves(first.sac_state.actor),
                 jax.tree_util.tree_leaves(newest.sac_state.actor), strict=True)  # fmt: skip
    assert any(not np.array_equal(a, b) for a, b in leaves)  # another state than the newest
    res = navigate(first, np.array([[1.0, 1.0]]), steps=10)
    assert np.isfinite(res.metrics[0]["delta"]) and res.positions.shape == (11, 1, 2)
    with pytest.raises(CheckpointError, match="no such file"):
        load_run(kept_run, checkpoint=kept_run / "checkpoints" / "kept" / "ckpt_000099.npz")


def test_a_run_logs_coverage_and_speed_last_and_in_its_summary_and_progress_bar(kept_run):
    from dads.metrics import COLUMNS, DIAYN_COLUMNS

    header = next(csv.reader(open(kept_run / "metrics.csv")))
    assert header[-2:] == ["eval_coverage", "eval_speed"] == COLUMNS[-2:] == DIAYN_COLUMNS[-2:]
    assert header[:-2] == [c for c in COLUMNS if c not in ("eval_coverage", "eval_speed")]
    last = _rows(kept_run)[-1]
    cov, speed = float(last["eval_coverage"]), float(last["eval_speed"])
    assert cov in {k / 16 for k in range(17)} and 0 <= speed < 1.0  # point-mass: at most 1 m per step
    summary = json.loads((kept_run / "summary.json").read_text())
    assert summary["eval_coverage"] == pytest.approx(cov)
    assert summary["eval_speed"] == pytest.approx(speed, 1e-5)
    events = b"".join(p.read_bytes() for p in (kept_run / "tb").iterdir())
    assert b"eval_coverage" in events and b"eval_speed" in events
    # the --eval-skills grid is untouched (4 skills), the coverage grid is its own
    assert np.load(kept_run / "plots" / "traces_final.npz")["skills"].shape == (4, 2)
    bar = (kept_run / "progress.txt").read_text()
    assert f"cov={cov:.2f}" in bar and "speed=" in bar, bar[-500:]


def test_the_progress_bar_shows_coverage_and_speed():
    from dads.method import get_method

    row = {"intrinsic_reward": 0.5, "dynamics_nll": 1.0, "discriminator_loss": 2.0, "alpha": 0.1}
    for name in ("dads", "diayn"):
        progress = get_method(name).progress
        assert "cov" not in progress(row)
        shown = progress({**row, "eval_coverage": 0.8125, "eval_speed": 0.0934})
        assert shown["cov"] == "0.81" and shown["speed"] == "0.0934", shown


def test_a_diayn_run_logs_coverage_and_speed(tmp_path):
    from dads.cli import main

    run = tmp_path / "diayn"
    assert main(["train", "--algorithm", "diayn", "--run-dir", str(run), *TINY_DIAYN,
                 "--total-env-steps", "200"]) == 0  # fmt: skip
    header = next(csv.reader(open(run / "metrics.csv")))
    assert header[-2:] == ["eval_coverage", "eval_speed"] and "discriminator_loss" in header
    last = _rows(run)[-1]
    assert 0 <= float(last["eval_coverage"]) <= 1 and float(last["eval_speed"]) >= 0


# ---- dads evaluate --along ------------------------------------------------------------------

ALONG = ["--protocol", "paper-goals", "--reward", "dense", "--seeds", "1", "--steps", "10", "--scale", "0.3"]


def _along(capsys, run):
    from dads.cli import main

    capsys.readouterr()
    assert main(["evaluate", "--run", str(run), "--along", *ALONG]) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_along_writes_the_curve_and_reuses_what_it_evaluated(kept_run, capsys):
    first = _along(capsys, kept_run)
    out = kept_run / "eval" / "along-paper-goals"
    assert first["out"] == str(out)
    assert [c["checkpoint"] for c in first["checkpoints"]] == ["kept/ckpt_000001.npz", "kept/ckpt_000003.npz",
                                                              "ckpt_000004.npz"]  # kept, then the newest
    assert [c["env_steps"] for c in first["checkpoints"]] == [208, 416, 520]
    assert (first["evaluated"], first["reused"]) == (3, 0)
    hours = [c["train_hours"] for c in first["checkpoints"]]
    assert hours == sorted(hours) and hours[-1] > 0
    for c in first["checkpoints"]:
        r = c["results"]["dense/planner"]
        assert 0 <= r["reached"] <= 1 and np.isfinite(r["delta_mean"]) and r["episodes"] == 6
        assert 0 <= r["delta_floor"] <= 1 and c["median_speed"] >= 0
        assert 0 <= c["coverage"] <= 1 and c["coverage"] * 16 == round(c["coverage"] * 16)  # of 16 sectors
    with open(out / "curve.csv", newline="") as f:
        table = list(csv.DictReader(f))
    assert [int(r["env_steps"]) for r in table] == [208, 416, 520]
    assert [float(r["coverage"]) for r in table] == [c["coverage"] for c in first["checkpoints"]]
    assert [float(r["median_speed"]) for r in table] == [c["median_speed"] for c in first["checkpoints"]]
    assert {r["result"] for r in table} == {"dense/planner"}
    assert (out / "curve.png").stat().st_size > 1000 and (out / "curve.json").is_file()
    episodes = out / "kept_ckpt_000001" / "episodes.csv"
    stamp = episodes.stat().st_mtime_ns

    second = _along(capsys, kept_run)  # nothing new: every row reused
    assert (second["evaluated"], second["reused"]) == (0, 3)
    assert episodes.stat().st_mtime_ns == stamp
    assert [c["results"] for c in second["checkpoints"]] == [c["results"] for c in first["checkpoints"]]

    kept3 = kept_run / "checkpoints" / "kept" / "ckpt_000003.npz"
    os.utime(kept3, ns=(kept3.stat().st_atime_ns, kept3.stat().st_mtime_ns + 10**9))  # a rewritten file
    third = _along(capsys, kept_run)
    assert (third["evaluated"], third["reused"]) == (1, 2)
    assert episodes.stat().st_mtime_ns == stamp


def test_evaluate_along_refuses_a_run_with_no_kept_checkpoints(kept_run, tmp_path, capsys):
    plain = tmp_path / "plain"
    shutil.copytree(kept_run, plain, ignore=shutil.ignore_patterns("kept", "eval"))
    assert refused(capsys, "no kept checkpoints", "evaluate", "--run", plain, "--along", *ALONG)
    assert not (plain / "eval").exists()


def test_bench_navigation_curve_is_a_call_of_evaluate_along(kept_run, tmp_path, capsys, monkeypatch):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "navigation_curve.py"
    spec = importlib.util.spec_from_file_location("navigation_curve", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    archive = tmp_path / "archive"  # checkpoints copied aside, as for a run without --keep-every
    archive.mkdir()
    shutil.copy(kept_run / "checkpoints" / "kept" / "ckpt_000001.npz", archive)
    for argv in ([], [str(archive)]):
        monkeypatch.setattr("sys.argv", ["navigation_curve.py", str(kept_run), *argv, "--seeds", "1",
                                         "--out", str(tmp_path / f"curve{len(argv)}")])  # fmt: skip
        capsys.readouterr()
        bench.main()
        report = json.loads(capsys.readouterr().out)
        assert report["checkpoints"] == (3 if not argv else 1) == report["evaluated"]
        assert [r["env_steps"] for r in report["rows"]] == ([208, 416, 520] if not argv else [208])
        assert set(report) >= {"first_below_0.5", "first_below_0.35"}
        curve = json.loads((tmp_path / f"curve{len(argv)}" / "curve.json").read_text())
        assert curve["options"]["steps"] == 200 and curve["options"]["rewards"] == ["dense"]


def test_a_kept_checkpoint_warm_restarts_a_run_with_an_empty_replay(kept_run, tmp_path):
    from dads.cli import main

    warm = tmp_path / "warm"  # what the README says: the run's config, the kept file, --resume
    (warm / "checkpoints").mkdir(parents=True)
    for name in ("config.json", "env_spec.json"):
        shutil.copy(kept_run / name, warm / name)
    shutil.copy(kept_run / "checkpoints" / "kept" / "ckpt_000003.npz", warm / "checkpoints")
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["train", "--resume", str(warm), "--total-env-steps", "624", "--no-progress"]) == 0
    rows = _rows(warm)
    assert [(int(r["iteration"]), int(r["env_steps"])) for r in rows] == [(4, 520), (5, 624)]


# ---- one checkpoint of a run: evaluate, analyze, export ---------------------------------------


def _cli_json(capsys, *argv):
    from dads.cli import main

    capsys.readouterr()
    assert main([str(a) for a in argv]) == 0
    return json.loads(capsys.readouterr().out)


def test_evaluate_a_kept_checkpoint_instead_of_the_newest(kept_run, capsys):
    kept = "checkpoints/kept/ckpt_000001.npz"  # relative to the run
    one = _cli_json(capsys, "evaluate", "--run", kept_run, "--checkpoint", kept, *ALONG)
    assert one["env_steps"] == 208 and one["out"] == str(kept_run / "eval" / "paper-goals-ckpt_000001")
    newest = _cli_json(capsys, "evaluate", "--run", kept_run, *ALONG)
    named = _cli_json(capsys, "evaluate", "--run", kept_run, "--checkpoint",
                      kept_run / "checkpoints" / "ckpt_000004.npz", *ALONG)  # fmt: skip
    assert newest["env_steps"] == named["env_steps"] == 520
    assert named["dense/planner"] == newest["dense/planner"]  # the newest, named: the same episodes
    along = {c["checkpoint"]: c["results"] for c in _along(capsys, kept_run)["checkpoints"]}
    want = along["kept/ckpt_000001.npz"]["dense/planner"]["delta_mean"]
    assert one["dense/planner"]["delta"]["mean"] == pytest.approx(want)  # as --along evaluated it


def test_export_a_kept_checkpoint_with_its_own_metrics(kept_run, tmp_path, capsys, monkeypatch):
    import jax

    import dads.runs
    from dads.runs import load_run

    out = tmp_path / "exported"
    kept = kept_run / "checkpoints" / "kept" / "ckpt_000003.npz"
    loads = []
    monkeypatch.setattr(dads.runs, "load_run", lambda *a, **k: loads.append(a) or load_run(*a, **k))
    _cli_json(capsys, "export", "--run", kept_run, "--checkpoint", kept, "--out", out)
    monkeypatch.undo()
    assert len(loads) == 1  # the run is loaded once (it was loaded twice: to refuse, then to export)
    exported, source = load_run(out), load_run(kept_run, checkpoint=kept)
    assert exported.meta["env_steps"] == 416 and exported.meta["exported_from"] == str(kept)
    for a, b in zip(jax.tree_util.tree_leaves(exported.sac_state.actor),
                    jax.tree_util.tree_leaves(source.sac_state.actor), strict=True):  # fmt: skip
        np.testing.assert_array_equal(a, b)
    assert [int(r["env_steps"]) for r in _rows(out)] == [208, 312, 416]  # the run's rows up to it
    assert not (out / "summary.json").exists()  # the run's summary is about its end, not this checkpoint


def test_analyze_a_kept_checkpoint(kept_run, capsys):
    kept = "checkpoints/kept/ckpt_000001.npz"
    report = _cli_json(capsys, "analyze", "--run", kept_run, "--checkpoint", kept, "--steps", "10")
    assert report["out"] == str(kept_run / "analysis-ckpt_000001")
    assert (kept_run / "analysis-ckpt_000001" / "skill_ends_polar.png").stat().st_size > 1000


def test_analyze_at_env_steps_takes_the_first_checkpoint_kept_at_or_past_them(kept_run, tmp_path, capsys):
    """Kept at 208 and 416 env steps (iterations 1 and 3): --at 208 is the first, 209-416 the second."""
    from dads.checkpoint import read_meta
    from dads.runs import kept_at, list_kept

    first, second = list_kept(kept_run)
    assert read_meta(first)["env_steps"] == 208 and read_meta(second)["iteration"] == 3
    assert [kept_at(kept_run, n) for n in (1, 208, 209, 416)] == [first, first, second, second]
    report = _cli_json(capsys, "analyze", "--run", kept_run, "--at", "300", "--steps", "10")
    assert report["out"] == str(kept_run / "analysis-ckpt_000003")
    # --compare: every run at its checkpoint kept at ENV_STEPS, said per run with how far its skills go
    both = _cli_json(capsys, "analyze", "--compare", kept_run, kept_run, "--at", "100", "--labels", "a,b",
                     "--steps", "10", "--out", tmp_path / "c")  # fmt: skip
    newest = _cli_json(capsys, "analyze", "--compare", kept_run, "--labels", "n", "--steps", "10",
                       "--out", tmp_path / "n")  # fmt: skip
    assert [r["env_steps"] for r in both["runs"]] == [208, 208] and newest["runs"][0]["env_steps"] == 520
    assert both["runs"][0] == both["runs"][1] | {"label": "a"}  # the same checkpoint, the same numbers
    assert both["final_normalised_std"]["a"] == both["runs"][0]["final_normalised_std"]
    assert both["final_normalised_std"]["a"] != newest["final_normalised_std"]["n"]  # another state
    t = both["runs"][0]["travelled_m"]
    assert 0 < t["min"] <= t["median"] <= t["max"] < 10  # point-mass: at most 1 m per step
    assert json.loads((tmp_path / "c" / "compare.json").read_text())["runs"] == both["runs"]
    x, kept = tmp_path / "x", "checkpoints/kept/ckpt_000001.npz"
    for argv, needle in (
        (["--run", kept_run, "--at", "417"], "kept at or past 417 env steps; those kept are at 208, 416"),
        (["--run", kept_run, "--at", "0"], "--at must be > 0"),
        (["--run", kept_run, "--at", "208", "--checkpoint", kept], "give one of them"),
        (["--compare", kept_run, PM, "--at", "1", "--out", x], f"{PM}: no checkpoint kept at or past 1 env"),
        (["--figure", "hierarchical", "--compare", kept_run, "--at", "1", "--out", x], "--at picks"),
    ):  # fmt: skip
        assert refused(capsys, needle, "analyze", *argv)
    assert not (tmp_path / "x").exists()  # refused before anything is written


def test_compare_reports_the_distance_each_runs_variance_skills_travel(tmp_path):
    """The median and range over the variance skills of ||x-y at the end - x-y at the start||,
    averaged over each skill's rollouts: recomputed here from the rollouts it measures."""
    from dads.analysis import VARIANCE_REPEATS, compare, rollout_skills, variance_skills
    from dads.runs import load_run

    run = load_run(PM)
    res = compare([run], ["d"], tmp_path, steps=6, seed=3)
    skills = variance_skills(run.models.prior, 3)
    obs, _ = rollout_skills(run, np.repeat(skills, VARIANCE_REPEATS, 0), 6, 4)  # compare's seed + 1
    xy = list(run.models.spec.xy_dims)
    per_skill = np.linalg.norm(obs[-1][:, xy] - obs[0][:, xy], axis=-1).reshape(len(skills), VARIANCE_REPEATS)
    want = per_skill.mean(1)
    got = res["runs"][0]["travelled_m"]
    assert got == pytest.approx({"median": np.median(want), "min": want.min(), "max": want.max()})
    assert res["runs"][0]["env_steps"] == run.meta["env_steps"] > 0


def test_a_checkpoint_that_is_not_the_runs_is_refused(kept_run, tmp_path, capsys):
    stray = tmp_path / "ckpt_000001.npz"
    shutil.copy(kept_run / "checkpoints" / "kept" / "ckpt_000001.npz", stray)
    for argv, needle in (
        (["evaluate", "--run", kept_run, "--checkpoint", "nope.npz", *ALONG], "no such file"),
        (["evaluate", "--run", kept_run, "--checkpoint", stray, *ALONG], "not one of"),
        (["evaluate", "--run", kept_run, "--along", "--checkpoint", stray, *ALONG], "give one of them"),
        (["export", "--run", kept_run, "--checkpoint", "nope.npz", "--out", tmp_path / "e"], "no such file"),
        (["analyze", "--compare", kept_run, kept_run, "--checkpoint", stray], "needs --run"),
    ):
        assert refused(capsys, needle, *map(str, argv))
    assert not (tmp_path / "e").exists()


def test_an_evaluation_reports_its_own_spread_over_planning_seeds():
    from dads.protocols import aggregate
    from dads.statistics import mean_ci

    # two goals per seed; the seeds' means are 0.3, 0.5 and 0.9 (by hand)
    deltas = {0: (0.2, 0.4), 1: (0.5, 0.5), 2: (0.8, 1.0)}
    rows = [{"seed": s, "delta": d, "steps_to_goal": float("nan"), "final_distance": 1.0,
             "reached": 0.0, "final_success": 0.0} for s, ds in deltas.items() for d in ds]  # fmt: skip
    out = aggregate(rows)["delta"]
    assert out["seed_means"] == pytest.approx([0.3, 0.5, 0.9])
    assert out["mean"] == pytest.approx(1.7 / 3)
    _, lo, hi = mean_ci(np.array([0.3, 0.5, 0.9]))
    assert out["ci95"] == pytest.approx([float(lo), float(hi)]) and 0.3 <= lo < hi <= 0.9
    assert out["half_width"] == pytest.approx((hi - lo) / 2)
    one = aggregate([r for r in rows if r["seed"] == 0])["delta"]
    assert one["seed_means"] == pytest.approx([0.3]) and np.isnan(one["half_width"])  # 1 seed: no interval


def test_the_interquartile_mean_over_training_seeds_and_its_interval():
    from dads.statistics import iqm_ci

    point, lo, hi = iqm_ci([0.9, 0.4, 0.6, 0.7, 0.5])  # cut one at each end: mean(0.5, 0.6, 0.7), by hand
    assert point == pytest.approx(0.6) and 0.4 <= lo < point < hi <= 0.9
    assert np.isnan(iqm_ci([0.4, 0.6])[1])  # two seeds: no interval
    assert iqm_ci([0.5, 0.5, 0.5]) == (0.5, 0.5, 0.5)
