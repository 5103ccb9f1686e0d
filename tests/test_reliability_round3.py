"""Run files and commands under hostile and unlucky faults, round three: upper bounds on every
size flag, disk full during ``evaluate`` and ``export``, outputs that never overwrite a previous
result, a custom environment that raises or returns a wrong shape, ``dads sweep`` signalled.
docs/reliability.md lists them."""

import contextlib
import dataclasses
import errno
import io
import json
import os
import shutil
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import TINY, refused

from dads.config import MAX_INT, PRESETS, UPPER_BOUNDS, TrainConfig, field_docs, preset_config
from dads.errors import ConfigError
from dads.run_files import load_config_file

PRETRAINED = Path(__file__).parents[1] / "pretrained" / "point-mass-dads"


def _flag(name):
    return "--" + name.replace("_", "-")


# ---- 5. upper bounds on every size flag ------------------------------------------------------------


def _method_defaults():
    from dads.methods import gcrl, hierarchical, mbrl

    yield hierarchical.DEFAULTS
    for module in (gcrl, mbrl):
        yield module.DEFAULTS
        yield from module.PER_ENV.values()


def test_every_size_flag_has_a_documented_upper_bound_above_every_preset():
    from dads.method import method_configs

    defaults = [dataclasses.asdict(TrainConfig()),
                *(dataclasses.asdict(c()) for c in method_configs().values())]  # fmt: skip
    for cls in (TrainConfig, *method_configs().values()):  # the shared bounds and each method's own
        docs = field_docs(cls)
        for name, bound in (UPPER_BOUNDS if cls is TrainConfig else cls.__dict__.get("BOUNDS", {})).items():
            assert f"At most {bound:,}" in docs[name], name  # in the field docstring, so in --help
            for values in [*PRESETS.values(), *_method_defaults(), *defaults]:
                assert values.get(name, 0) * 4 <= bound, (name, values.get(name))  # generously above
            assert bound < MAX_INT


DADS_BOUNDS = {"num_experts": 64, "num_alt_skills": 10_000}
"""DADS's own size bounds (``DADSConfig.BOUNDS``), flags of ``dads train`` too."""


@pytest.mark.parametrize("name", sorted({**UPPER_BOUNDS, **DADS_BOUNDS}))
def test_a_size_flag_over_its_bound_is_one_line_before_anything_is_written(tmp_path, capsys, name):
    from dads.methods.configs import DADSConfig

    assert DADSConfig.BOUNDS == DADS_BOUNDS
    run = tmp_path / "run"
    bound = {**UPPER_BOUNDS, **DADS_BOUNDS}[name]
    assert refused(capsys, f"{_flag(name)} must be <= {bound:,}", "train", "--run-dir", run,
                   _flag(name), bound + 1)  # fmt: skip
    assert not run.exists()


def test_batch_size_1e9_is_one_line(tmp_path, capsys):
    run = tmp_path / "run"
    assert refused(capsys, "--batch-size must be <= 16,384", "train", "--run-dir", run, "--batch-size",
                   10**9)  # fmt: skip
    assert refused(capsys, "invalid int value: '1e9'", "train", "--run-dir", run, "--batch-size", "1e9")
    assert not run.exists()


def test_a_config_validate_accepts_is_read_back_from_its_config_json(tmp_path, capsys):
    """validate and the reader of config.json agree: --total-env-steps 1e18 trained and then its
    own config.json was refused by plan, evaluate and every --resume."""
    path = tmp_path / "config.json"
    for name, bound in UPPER_BOUNDS.items():
        if name == "skill_dim":
            continue  # discrete presets have 128; continuous at 256 below
        cfg = preset_config("point-mass", **{name: bound}).validate()
        path.write_text(cfg.to_json())
        assert load_config_file(path) == cfg
    cfg = preset_config("point-mass", skill_dim=256, seed=MAX_INT, arena_size=1e15).validate()
    path.write_text(cfg.to_json())
    assert load_config_file(path) == cfg
    for big in ({"total_env_steps": 10**18}, {"seed": MAX_INT + 1}, {"arena_size": 1e16}):
        with pytest.raises(ConfigError, match="out of range|must be <="):
            preset_config("point-mass", **big).validate()
    assert refused(capsys, "--total-env-steps must be <= 1,000,000,000,000", "train", "--run-dir",
                   tmp_path / "r", "--total-env-steps", 10**18)  # fmt: skip
    assert not (tmp_path / "r").exists()


def test_the_number_of_goals_steps_and_seeds_of_a_navigation_is_bounded(tmp_path, capsys):
    from dads.runs import load_run
    from dads.tasks import MAX_GOALS
    from dads.zero_shot import navigate

    pm = str(PRETRAINED)
    assert refused(capsys, "--num-random must be <= 1,000", "evaluate", "--run", pm, "--protocol",
                   "random-goals", "--num-random", 100_000, "--out", tmp_path / "e")  # fmt: skip
    assert refused(capsys, "--seeds must be <= 1,000", "evaluate", "--run", pm, "--protocol", "paper-goals",
                   "--seeds", 10**6, "--out", tmp_path / "e")  # fmt: skip
    assert refused(capsys, "--steps must be <= 100,000", "plan", "--run", pm, "--goal", "1,1", "--steps",
                   10**7, "--out", tmp_path / "p")  # fmt: skip
    assert not (tmp_path / "e").exists() and not (tmp_path / "p").exists()
    with pytest.raises(ConfigError, match=f"at most {MAX_GOALS:,} goals at once, got 100,000"):
        navigate(load_run(PRETRAINED), np.zeros((100_000, 2)))


# ---- 8. disk full during evaluate and export ----------------------------------------------------------


@pytest.fixture
def pm(tmp_path):
    return Path(shutil.copytree(PRETRAINED.resolve(), tmp_path / "pm"))


def _fill_disk_at(monkeypatch, name):
    """The one writer runs out of space half-way through the file ``name`` (what a full disk does)."""
    from dads import safe_io

    real = safe_io.atomic_write

    def atomic_write(path, write):
        if Path(path).name != name:
            return real(path, write)

        def half(f):
            buf = io.BytesIO()
            write(buf)
            f.write(buf.getvalue()[: len(buf.getvalue()) // 2])
            f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")

        return real(path, half)

    monkeypatch.setattr(safe_io, "atomic_write", atomic_write)


def _main(capsys, *argv):
    from dads.cli import main

    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, [ln for ln in captured.err.splitlines() if ln.strip()]


def _files(d):
    return {p.relative_to(d): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


EVAL = ("--protocol", "paper-goals", "--reward", "dense", "--steps", "20")


@pytest.mark.parametrize("full_at", ["episodes.csv", "summary.json"])
def test_disk_full_during_evaluate_keeps_the_previous_outputs_whole_and_says_so(pm, capsys, monkeypatch,
                                                                                full_at):  # fmt: skip
    out = pm / "eval" / "paper-goals"
    assert _main(capsys, "evaluate", "--run", pm, *EVAL, "--seeds", "1")[0] == 0
    before = _files(out)
    _fill_disk_at(monkeypatch, full_at)
    code, _, err = _main(capsys, "evaluate", "--run", pm, *EVAL, "--seeds", "2")
    assert code == 4 and len(err) == 1, err
    assert f"no space left on device writing {out}" in err[0] and "dads evaluate stopped" in err[0]
    assert "its previous outputs are kept whole" in err[0] and "run dads evaluate again" in err[0]
    assert "checkpoint" not in err[0] and "--resume" not in err[0] and "start it again" not in err[0]
    assert _files(out) == before  # nothing new beside the old (no episodes.csv of 2 seeds, no stage)
    assert sorted(p.name for p in out.iterdir()) == sorted(str(p) for p in before)


def test_disk_full_during_export_leaves_no_partial_out_and_a_retry_works(pm, tmp_path, capsys, monkeypatch):
    out = tmp_path / "exported"
    for name in ("metrics.csv", "model.npz", "config.json"):
        with monkeypatch.context() as m:
            _fill_disk_at(m, name if name != "model.npz" else "model.npz")
            if name == "model.npz":  # checkpoints go through their own atomic writer
                from dads import checkpoint

                def full(path, write, real=checkpoint.atomic_write_bytes):
                    if Path(path).name == "model.npz":
                        raise checkpoint.disk_full(path)
                    return real(path, write)

                m.setattr(checkpoint, "atomic_write_bytes", full)
            code, _, err = _main(capsys, "export", "--run", pm, "--out", out)
        assert code == 4 and len(err) == 1, (name, err)
        assert "dads export stopped" in err[0] and "run dads export again" in err[0], err
        assert "checkpoint" not in err[0].split("stopped")[1] and "start it again" not in err[0]
        assert not out.exists() or not any(out.iterdir()), name  # no partial --out
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".exported")]
    code, outp, err = _main(capsys, "export", "--run", pm, "--out", out)  # the retry, without --force
    assert code == 0, err
    assert {"config.json", "model.npz", "metrics.csv"} <= {p.name for p in out.iterdir()}


# ---- 10. outputs never overwrite a previous result ------------------------------------------------


def test_plan_twice_keeps_the_first_plan_and_says_where_the_second_went(pm, capsys):
    plans = pm / "plans"
    code, out1, _ = _main(capsys, "plan", "--run", pm, "--goal", "3,3", "--steps", "5")
    assert code == 0
    first = _files(plans)
    code, out2, err = _main(capsys, "plan", "--run", pm, "--goal", "3,3", "--steps", "6")
    assert code == 0 and len(err) == 1 and "plan_3_3_dense.json exists (kept)" in err[0], err
    assert "plan_3_3_dense-2.json" in err[0]
    assert json.loads(out2)["figure"] == str(plans / "plan_3_3_dense-2.png")
    assert {p: b for p, b in _files(plans).items() if p in first} == first  # the first plan untouched
    assert _main(capsys, "plan", "--run", pm, "--goal", "3,3", "--steps", "5")[0] == 0
    assert (plans / "plan_3_3_dense-3.json").is_file() and (plans / "plan_3_3_dense-3.png").is_file()


def _fake_demo(monkeypatch, calls):
    """run_demo without its minute of training and planning: a 'train' that leaves what a finished
    run leaves (config.json, a checkpoint, summary.json, the final traces)."""
    import dads.demo
    import dads.trainer

    def train(cfg, resume=False, on_row=None):
        calls.append(cfg.seed)
        run = Path(cfg.run_dir)
        (run / "checkpoints").mkdir(parents=True, exist_ok=True)
        (run / "plots").mkdir(exist_ok=True)
        (run / "config.json").write_text(cfg.to_json())
        (run / "checkpoints" / "ckpt_000001.npz").write_bytes(b"x")
        (run / "plots" / "traces_final.png").write_bytes(b"png")
        summary = {"env_steps": cfg.total_env_steps, "seconds": 1, "eval_skills": 9, "eval_reward": 1.0,
                   "max_intrinsic_reward": 2.0, "eval_distinctness": 3.0, "eval_prediction_error": 0.1}
        (run / "summary.json").write_text(json.dumps(summary))
        return summary

    monkeypatch.setattr(dads.trainer, "train", train)
    plan = {"delta": 0.5, "random_delta": 0.9, "reached": 3}
    monkeypatch.setattr(dads.demo, "_plan_quadrants", lambda run_dir, seed: plan)


def test_the_demo_run_again_keeps_its_directory_and_what_plan_wrote_there(tmp_path, capsys, monkeypatch):
    from dads.demo import run_demo

    calls = []
    _fake_demo(monkeypatch, calls)
    demo = tmp_path / "demo"
    run_demo(demo)
    assert calls == [0]
    (demo / "plans").mkdir()
    (demo / "plans" / "plan_3_3_dense.json").write_text("mine\n")  # README: dads plan --run runs/demo
    capsys.readouterr()
    run_demo(demo)  # make demo again: the finished run is planned with again, nothing deleted
    out = capsys.readouterr().out
    assert calls == [0] and "holds a previous demo (kept; delete it to start over)" in out
    assert "planning with it again" in out
    assert (demo / "plans" / "plan_3_3_dense.json").read_text() == "mine\n"
    with pytest.raises(ConfigError, match="--seed cannot change"):
        run_demo(demo, seed=1)
    assert (demo / "plans" / "plan_3_3_dense.json").read_text() == "mine\n" and calls == [0]
    (tmp_path / "other").mkdir()
    with pytest.raises(ConfigError, match="not a demo directory"):
        run_demo(tmp_path / "other")


# ---- 11. a custom environment that raises or returns a wrong shape -------------------------------------


def test_an_environment_that_raises_or_returns_a_wrong_shape_is_one_line_and_the_run_resumes(
        tmp_path, monkeypatch, capsys):  # fmt: skip
    import dads.trainer
    from dads.runs import list_checkpoints

    real = dads.trainer.make_env
    bad_at = 200  # env steps (all envs together) before the fault

    def faulty(kind):
        def make_env(cfg):
            venv, spec = real(cfg)
            step, reset0, count = venv.step, venv.envs[0].reset, [0]

            def bad_step(action):
                count[0] += venv.num_envs
                if count[0] > bad_at and kind == "step raises":
                    raise RuntimeError("the simulator exploded\nsecond line of its message")
                obs, r, term, trunc, info = step(action)
                wrong = count[0] > bad_at and kind == "wrong shape"
                return (obs[:, :2] if wrong else obs), r, term, trunc, info

            def bad_reset(**kwargs):  # a sub-env's reset: called by the vector env's autoreset
                if count[0] > bad_at:
                    raise ValueError("reset failed")
                return reset0(**kwargs)

            venv.step = bad_step
            if kind == "reset raises":
                venv.envs[0].reset = bad_reset
            return venv, spec

        return make_env

    args = [*TINY, "--total-env-steps", "400", "--checkpoint-every", "1", "--eval-every", "0",
            "--episode-length", "20"]  # fmt: skip
    needles = {"step raises": "the environment's step raised RuntimeError: the simulator exploded",
               "reset raises": "the environment's step raised ValueError: reset failed",
               "wrong shape": "the environment's step returned an observation of shape (8, 2), "
                              "expected (8, 3)"}
    for kind, needle in needles.items():
        run = tmp_path / kind.replace(" ", "-")
        with monkeypatch.context() as m:
            m.setattr(dads.trainer, "make_env", faulty(kind))
            code, _, err = _main(capsys, "train", "--run-dir", run, *args)
        assert code == 3 and len(err) == 1 and needle in err[0], (kind, err)
        kept = list_checkpoints(run)
        assert kept and f"last good checkpoint: {kept[0]}" in err[0] and "second line" not in err[0]
    code, out, err = _main(capsys, "train", "--resume", run, "--no-progress")  # the env fixed: it resumes
    assert code == 0, err
    assert json.loads(out)["env_steps"] >= 400


# ---- 13. dads sweep signalled ---------------------------------------------------------------------------


@pytest.mark.parametrize("signum,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_the_sweep_with_its_exit_code_and_restores_the_handlers(tmp_path, signum, code):
    from dads.errors import Interrupted
    from dads.sweep import _stop_on_signals, check_stopped

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    previous, stopped = _stop_on_signals(tmp_path)
    try:
        check_stopped(stopped, tmp_path)  # no signal: nothing
        os.kill(os.getpid(), signum)  # recorded only (raising inside Ray's C calls would tear them)
        assert stopped == {"signum": signum}
        with pytest.raises(Interrupted) as e:
            check_stopped(stopped, tmp_path)
        assert e.value.exit_code == code and "run the same dads sweep command again" in str(e.value)
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
    assert {s: signal.getsignal(s) for s in before} == before


def _descendants(pid):
    parent = {}
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                parent[int(p.name)] = int((p / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    out = set()
    for q in parent:
        a = q
        while a in parent and a != pid:
            a = parent[a]
        if a == pid and q != pid:
            out.add(q)
    return out


def _alive(pids):
    alive = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if state != "Z":
            alive.add(p)
    return alive


@pytest.fixture(scope="module")
def sweep_jax_cache(tmp_path_factory):
    """The CLI's own compilation cache, one for both sweeps below (run one after the other): the
    SIGKILLed sweep's trial loads what the SIGTERMed one compiled. Not the suite's cache: a killed
    process may leave a torn entry, which the CLI's own cache drops when a process starts."""
    return tmp_path_factory.mktemp("sweep-jax-cache")


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGTERM", "SIGKILL"])
def test_a_sweep_signalled_or_killed_leaves_no_ray_process(tmp_path, how, sweep_jax_cache):
    """SIGTERM: exit 143 and one line (Ray printed a C stack and exited 1); SIGKILL: Ray's processes
    (DashboardAgent, RuntimeEnvAgent stayed) are killed by the sweep's reaper within seconds."""
    import subprocess
    import sys

    from cli_helpers import no_jax_cache_env

    out = tmp_path / "sw"
    argv = ["sweep", "--seeds", "0", "--set", "total_env_steps=100000", "--set", "hidden=16",
            "--set", "eval_every=0", "--set", "checkpoint_every=1", "--max-concurrent", "1"]  # fmt: skip
    proc = subprocess.Popen([sys.executable, "-m", "dads.cli", *argv, "--run-dir", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=no_jax_cache_env(sweep_jax_cache), start_new_session=True)  # fmt: skip
    ray_pids = set()
    try:
        run = out / "seed=0"
        deadline = time.time() + 300
        while time.time() < deadline and proc.poll() is None and not list(run.glob("checkpoints/ckpt_*.npz")):
            ray_pids |= _descendants(proc.pid)
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        ray_pids |= _descendants(proc.pid)
        assert len(ray_pids) >= 3  # raylet, GCS, agents, the trial's worker, the reaper
        os.kill(proc.pid, getattr(signal, how))
        _, stderr = proc.communicate(timeout=120)
        if how == "SIGTERM":
            err = [ln for ln in stderr.splitlines() if ln.strip() and "dads: " in ln]
            assert proc.returncode == 143, stderr[-3000:]
            assert len(err) == 1 and "interrupted (SIGTERM)" in err[0], stderr[-3000:]
            assert "Traceback" not in stderr and "*** SIG" not in stderr, stderr[-3000:]
        deadline = time.time() + 30
        while time.time() < deadline and _alive(ray_pids):
            time.sleep(0.5)
        left = {p: Path(f"/proc/{p}/cmdline").read_bytes()[:80] for p in _alive(ray_pids)}
        assert not left, left
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        for p in _alive(ray_pids):
            with contextlib.suppress(OSError):
                os.kill(p, signal.SIGKILL)
