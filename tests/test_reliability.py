"""Long runs: resume after SIGKILL, corrupt checkpoints, the numerics guard, determinism, locking."""

import csv
import fcntl
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import jax
import numpy as np
import pytest
from cli_helpers import dads, no_jax_cache_env, one_line_error, refused

from dads import checkpoint
from dads.collect import Collector
from dads.config import ConfigError, preset_config
from dads.envs import EnvSpec
from dads.jax_cache import drop_torn_entries
from dads.runs import Models, list_checkpoints, load_latest
from dads.skills import SkillPrior
from dads.trainer import train

# the width and alternatives of test_reliability_windows's and test_reliability_files's runs: the
# same programs, compiled once for the three files (the suite shares JAX's compilation cache)
FAST = ["--total-env-steps", "3000", "--checkpoint-every", "1", "--eval-every", "0", "--hidden", "16",
        "--num-alt-skills", "4", "--no-progress"]  # fmt: skip
EXPECTED_STEPS = 3000  # 1000 initial + 5 iterations of 400: the run ends at 3000


def _rows(run):
    with open(run / "metrics.csv") as f:
        return list(csv.DictReader(f))


def _assert_consistent(run):
    rows = _rows(run)
    iters = [int(r["iteration"]) for r in rows]
    assert iters == list(range(1, len(iters) + 1)), iters  # no duplicated or missing rows
    steps = [int(r["env_steps"]) for r in rows]
    assert steps == [1000 + 400 * i for i in iters]
    cfg = preset_config("point-mass", hidden=16, num_alt_skills=4)
    template = Models.build(cfg, _spec()).template()  # the tree's shapes, nothing compiled
    for p in list_checkpoints(run):
        checkpoint.load(p, template)
    return rows


def _spec():
    return EnvSpec("point-mass", 3, 2, (0, 1), (0, 1))


def _start(args, jax_cache):
    """One ``dads`` process with its own compilation cache: processes of a test run one after
    another (each killed before the next starts), so the next loads what the last compiled."""
    return subprocess.Popen([sys.executable, "-m", "dads.cli", *map(str, args)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, env=no_jax_cache_env(jax_cache))  # fmt: skip


def test_sigkill_at_random_points_then_resume(tmp_path):
    run, cache = tmp_path / "run", tmp_path / "jax-cache"
    rng = random.Random(0)
    proc = _start(["train", "--run-dir", run, *FAST], cache)
    for _ in range(3):  # three kills
        target = len(_rows(run)) if (run / "metrics.csv").exists() else 0
        target += rng.randint(0, 1)
        deadline = time.time() + 120
        while time.time() < deadline and proc.poll() is None:
            if (run / "metrics.csv").exists() and len(_rows(run)) >= target and list_checkpoints(run):
                break
            time.sleep(0.05)
        time.sleep(rng.uniform(0.0, 0.4))
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        _assert_consistent(run)
        proc = _start(["train", "--resume", run, "--no-progress"], cache)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err[-2000:]
    rows = _assert_consistent(run)
    assert int(rows[-1]["env_steps"]) == EXPECTED_STEPS
    summary = json.loads((run / "summary.json").read_text())
    assert summary["env_steps"] == EXPECTED_STEPS
    # the compilation cache the killed processes shared: an entry torn by a kill was dropped by
    # the next start, so every entry left is whole (and the resumed processes loaded entries)
    assert list(cache.glob("*-cache")) and drop_torn_entries(cache) == []


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """One finished FAST run (trained in-process once); each test works on its own copy."""
    from dads.cli import main

    run = tmp_path_factory.mktemp("finished") / "run"
    assert main(["train", "--run-dir", str(run), *FAST]) == 0
    return run


def _copy(run, tmp_path):
    return Path(shutil.copytree(run, tmp_path / "run"))


def test_truncated_checkpoint_is_survived(finished, tmp_path):
    run = _copy(finished, tmp_path)
    newest = list_checkpoints(run)[0]
    newest.write_bytes(newest.read_bytes()[:100])  # torn write
    r = dads("train", "--resume", run, "--total-env-steps", "3400", "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "skipping checkpoint" in r.stderr and "cannot read" in r.stderr
    rows = _assert_consistent(run)
    assert int(rows[-1]["env_steps"]) == 3400
    assert len(rows) == 6  # resumed from iteration 4, the torn 5 done again, then 6


def test_resume_of_a_finished_run_does_nothing(finished, tmp_path, capsys):
    from dads.cli import main

    run = _copy(finished, tmp_path)
    before = (run / "metrics.csv").read_text()
    assert main(["train", "--resume", str(run), "--no-progress"]) == 0
    assert (run / "metrics.csv").read_text() == before
    assert [p.name for p in list_checkpoints(run)] == [p.name for p in list_checkpoints(finished)]


def poison_dynamics_batch(monkeypatch, at: int) -> None:
    """Fault injection from the test: the trainer's skill-dynamics phase gets NaN next states at
    its ``at``-th call (iteration ``at`` of a new run)."""
    from dads import trainer

    real = trainer.make_phases

    def make_phases(models, *args, **kwargs):
        phases, calls = real(models, *args, **kwargs), [0]

        def dynamics(skill_state, actor, batches):
            calls[0] += 1
            if calls[0] == at:
                batches = {**batches, "next_obs": np.full_like(batches["next_obs"], np.nan)}
            return phases.dynamics(skill_state, actor, batches)

        return phases._replace(dynamics=dynamics)

    monkeypatch.setattr(trainer, "make_phases", make_phases)


def test_injected_nan_stops_the_run_and_keeps_the_last_good_checkpoint(tmp_path, monkeypatch, capsys):
    from dads.cli import main

    run = tmp_path / "run"
    poison_dynamics_batch(monkeypatch, at=3)
    assert main(["train", "--run-dir", str(run), *FAST]) == 3
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err
    assert "non-finite skill-dynamics loss at iteration 3" in lines[0]
    assert "ckpt_000002.npz" in lines[0]
    monkeypatch.undo()
    assert [int(r["iteration"]) for r in _rows(run)] == [1, 2]
    assert list_checkpoints(run)[0].name == "ckpt_000002.npz"
    _assert_consistent(run)
    # and the run resumes from there once the fault is gone
    r = dads("train", "--resume", run, "--no-progress")
    assert r.returncode == 0, r.stderr[-2000:]
    assert int(_assert_consistent(run)[-1]["env_steps"]) == EXPECTED_STEPS


def test_resume_into_a_different_architecture_fails_clearly(finished, tmp_path, capsys):
    run = _copy(finished, tmp_path)
    cfg_before = (run / "config.json").read_text()
    metrics_before = (run / "metrics.csv").read_text()
    # a resume keeps the run's architecture: refused before anything loads (issue 20, window 9)
    assert refused(capsys, "--hidden cannot change on resume",
                   "train", "--resume", run, "--hidden", "64", "--total-env-steps", "5000")  # fmt: skip
    assert (run / "config.json").read_text() == cfg_before  # nothing overwritten
    assert (run / "metrics.csv").read_text() == metrics_before
    assert one_line_error(dads("train", "--resume", tmp_path / "nope"), "not a dads run directory")


def test_a_run_directory_is_locked_against_a_second_process(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    with open(run / ".lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        f.write("4242\n")  # a trainer writes its pid there (dads sweep's fault test reads it)
        f.flush()
        with pytest.raises(ConfigError, match=r"in use by another dads process \(pid 4242\)"):
            train(preset_config("point-mass", run_dir=str(run), total_env_steps=1, progress=False))
        assert (run / ".lock").read_text() == "4242\n"  # the refused process changed nothing


def test_same_seed_same_metrics(tmp_path):
    def run(name):
        cfg = preset_config("point-mass", run_dir=str(tmp_path / name), total_env_steps=2200,
                            hidden=16, num_alt_skills=4, eval_every=0, progress=False)  # fmt: skip
        train(cfg)
        return [{k: v for k, v in r.items() if k != "env_steps_per_s"} for r in _rows(tmp_path / name)]

    a, b = run("a"), run("b")
    assert len(a) == 3 and a == b


class _NaNAfter(gym.Wrapper):
    """Produces a non-finite observation at its 5th step."""

    def __init__(self, env):
        super().__init__(env)
        self.t = 0

    def step(self, action):
        self.t += 1
        obs, r, term, trunc, info = self.env.step(action)
        if self.t == 5:
            obs = obs * np.nan
        return obs, r, term, trunc, info


def test_nonfinite_environment_state_is_reset_and_counted():
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    from dads.envs import PointMass

    venv = SyncVectorEnv([lambda: gym.wrappers.TimeLimit(_NaNAfter(PointMass()), 50) for _ in range(2)],
                         autoreset_mode=AutoresetMode.SAME_STEP)  # fmt: skip
    cfg = preset_config("point-mass", hidden=16)
    m = Models.build(cfg, _spec())
    col = Collector(venv, _spec(), SkillPrior("continuous", 2), m.sac.act, seed=0)
    tr = col.collect(jax.jit(m.sac.init)(jax.random.PRNGKey(0)).actor, 10, jax.random.PRNGKey(0))
    assert tr.nonfinite_resets == 2
    assert np.isfinite(tr.obs).all() and np.isfinite(tr.next_obs).all()
    assert len(tr.obs) == 20 - 2  # the broken transitions are never stored


def test_load_latest_skips_corrupt_and_refuses_mismatch(tmp_path):
    cfg = preset_config("point-mass", hidden=16, run_dir=str(tmp_path / "r"), total_env_steps=1,
                        progress=False, eval_every=0, checkpoint_every=1)  # fmt: skip
    train(cfg)
    models = Models.build(cfg, _spec())
    paths = list_checkpoints(tmp_path / "r")
    assert len(paths) == 2  # iteration 0 and 1
    paths[0].write_bytes(b"garbage")
    with pytest.warns(UserWarning, match="skipping checkpoint"):
        _, meta, _ = load_latest(models, tmp_path / "r")
    assert meta["iteration"] == 0
    other = Models.build(preset_config("point-mass", hidden=8), _spec())
    with pytest.raises(checkpoint.CheckpointError, match="does not fit"):
        load_latest(other, tmp_path / "r")


def test_train_to_budget_from_every_state_a_run_can_be_in(finished, tmp_path):
    """What `dads sweep` and `dads reproduce` do with a trial's run directory, however they find it."""
    from dads.trainer import run_state, train_to_budget

    run = _copy(finished, tmp_path)
    saved = json.loads((run / "config.json").read_text())
    cfg = preset_config("point-mass", **{**saved, "run_dir": str(run)})  # the copy, not the original
    before = (run / "metrics.csv").read_text()
    assert train_to_budget(cfg)[0] == "finished" and (run / "metrics.csv").read_text() == before
    bigger = preset_config("point-mass", **{**cfg.__dict__, "total_env_steps": 3400})
    assert run_state(bigger) == "resumable"  # a larger budget, or a run whose process was killed
    state, summary = train_to_budget(bigger)
    assert state == "resumable" and summary["env_steps"] == 3400
    rows = _assert_consistent(run)
    assert (run / "metrics.csv").read_text().startswith(before) and len(rows) == 6  # extended, not redone
    # killed before its first checkpoint: a config and a metrics header but nothing to resume from
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / "metrics.csv").write_text("iteration,env_steps\n")
    small = preset_config("point-mass", **{**cfg.__dict__, "run_dir": str(fresh), "total_env_steps": 1400})
    assert run_state(small) == "new"
    state, summary = train_to_budget(small)
    assert state == "new" and summary["env_steps"] == 1400 and _assert_consistent(fresh)
