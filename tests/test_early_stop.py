"""``--stop-when-flat STEPS``: a goal-reaching run (GCRL, MBRL, meta-controller) ends before its
budget once its training-time Delta has not improved by more than ``FLAT_TOLERANCE`` in STEPS env
steps (the issue's "2M steps or until flat for 0.5M"); the rule against hand-computed histories,
the stop at the first flat evaluation of a real run, a stopped run staying finished (resume and
``dads reproduce`` train nothing), and the refusals."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import refused

from dads.config import TrainConfig
from dads.methods.gcrl import gcrl_config
from dads.methods.mbrl import mbrl_config
from dads.metrics import read_metrics
from dads.run_dir import FLAT_TOLERANCE, FlatStop, flat_for
from dads.trainer import run_state, train, train_to_budget


def test_flat_for_hand_computed():
    h = [(0, 1.0), (100, 0.9), (200, 0.89), (300, 0.895)]
    # window 200: the evaluations at <= 100 steps are old (best 0.9); best of all 0.89: 0.01 <= 0.02
    assert flat_for(h, 200)
    # window 250: only the first is old (1.0); 1.0 - 0.89 = 0.11 > 0.02: still improving
    assert not flat_for(h, 250)
    assert not flat_for(h, 301) and not flat_for(h, 0) and not flat_for([], 100)  # too short / off
    assert flat_for(h, 250, tolerance=0.2)
    # exactly the tolerance is flat (binary fractions: no rounding), a hair more is not
    assert flat_for([(0, 1.0), (10, 0.75)], 10, tolerance=0.25)
    assert not flat_for([(0, 1.0), (10, 0.75 - 1e-6)], 10, tolerance=0.25)
    assert flat_for([(0, 1.0), (10, 0.99)], 10)
    assert not flat_for([(0, 1.0), (10, 1.0 - 2 * FLAT_TOLERANCE)], 10)
    # a worse newest value does not undo an improvement made inside the window
    assert not flat_for([(0, 1.0), (50, 0.5), (100, 1.2)], 100)


def test_flat_stop_history_skips_rows_without_an_evaluation(tmp_path):
    cfg = TrainConfig(stop_when_flat=100)
    stop = FlatStop(cfg, "eval_delta", tmp_path, resumed=False)
    assert not stop.add({"env_steps": 0, "eval_delta": 1.0})
    assert not stop.add({"env_steps": 50, "eval_delta": float("nan")})  # no evaluation in this row
    assert not stop.add({"env_steps": 60})
    assert stop.add({"env_steps": 100, "eval_delta": 0.99}) and stop.history == [(0, 1.0), (100, 0.99)]
    off = FlatStop(replace(cfg, stop_when_flat=0), "eval_delta", tmp_path, resumed=False)
    assert not off.add({"env_steps": 0, "eval_delta": 1.0})
    assert not off.add({"env_steps": 10**6, "eval_delta": 1.0})


def _history(run_dir):
    rows = read_metrics(run_dir)
    return [(int(r["env_steps"]), r["eval_delta"]) for r in rows if np.isfinite(r["eval_delta"])]


@pytest.fixture(scope="module")
def flat_gcrl(tmp_path_factory):
    """A dense GCRL point-mass run evaluated every iteration (400 steps) with a 1,600-step window
    and a 40k budget it does not reach (measured: it stops at 8,400 steps, 16 evaluations)."""
    run_dir = tmp_path_factory.mktemp("flat") / "gcrl"
    cfg = gcrl_config("point-mass", "dense", goal_range=3.0, total_env_steps=40_000, eval_every=1,
                      stop_when_flat=1600, run_dir=str(run_dir), progress=False)  # fmt: skip
    return cfg, train(cfg.validate())


def test_gcrl_stops_at_its_first_flat_evaluation(flat_gcrl):
    cfg, summary = flat_gcrl
    run_dir = Path(cfg.run_dir)
    h = _history(run_dir)
    assert summary["stopped_flat"] is True and summary["env_steps"] < cfg.total_env_steps
    assert h[-1][0] == summary["env_steps"]  # the last row trained is the evaluation that was flat
    assert flat_for(h, 1600) and not any(flat_for(h[:i], 1600) for i in range(1, len(h)))
    assert h[-1][0] - h[0][0] >= 1600  # it watched a whole window
    saved = json.loads((run_dir / "summary.json").read_text())
    assert saved == summary


def test_a_flat_stopped_run_stays_finished_and_trains_on_without_the_rule(flat_gcrl, tmp_path):
    import shutil

    cfg, summary = flat_gcrl
    copy = tmp_path / "run"
    shutil.copytree(cfg.run_dir, copy)
    cfg = replace(cfg, run_dir=str(copy))
    rows = len(read_metrics(copy))
    assert run_state(cfg) == "finished"  # dads reproduce reuses it
    assert train_to_budget(cfg) == ("finished", summary)
    assert train(cfg, resume=True) == summary and len(read_metrics(copy)) == rows  # nothing trained
    # a wider window than the one it stopped under: not flat by it, so the run is resumable
    assert run_state(replace(cfg, stop_when_flat=10_000)) == "resumable"
    # without the rule it trains on to a new budget
    more = replace(cfg, stop_when_flat=0, total_env_steps=summary["env_steps"] + 800)
    assert run_state(more) == "resumable"
    state, after = train_to_budget(more)
    assert state == "resumable" and after["env_steps"] == summary["env_steps"] + 800
    assert "stopped_flat" not in after and len(read_metrics(copy)) == rows + 2
    resumes = [json.loads(x) for x in (copy / "resumes.jsonl").read_text().splitlines()]
    assert resumes[-1]["overrides"]["stop_when_flat"] == 0 and resumes[-1]["before"]["stop_when_flat"] == 1600


def test_a_resume_records_the_default_a_config_written_before_the_field_had(flat_gcrl, tmp_path):
    """A run whose config.json predates ``stop_when_flat`` (the Ant GCRL runs) resumed with it:
    resumes.jsonl records the value the run had, the default 0, not null."""
    import shutil

    cfg, summary = flat_gcrl
    copy = tmp_path / "old"
    shutil.copytree(cfg.run_dir, copy)
    saved = json.loads((copy / "config.json").read_text())
    del saved["stop_when_flat"]
    (copy / "config.json").write_text(json.dumps(saved))
    out = train(replace(cfg, run_dir=str(copy), stop_when_flat=2000), resume=True)
    line = json.loads((copy / "resumes.jsonl").read_text().splitlines()[-1])
    assert line["overrides"] == {"stop_when_flat": 2000} and line["before"] == {"stop_when_flat": 0}
    assert out["env_steps"] >= summary["env_steps"]


def test_mbrl_stops_when_flat(tmp_path):
    cfg = mbrl_config("point-mass", "random", total_env_steps=20_000, run_dir=str(tmp_path / "mbrl"),
                      goal_range=4.0, eval_every=1, stop_when_flat=800, collect_steps=400,
                      initial_collect_steps=400, dynamics_steps=20, plan_candidates=16, plan_refinements=1,
                      plan_horizon=5, progress=False)  # fmt: skip
    summary = train(cfg.validate())
    h = _history(cfg.run_dir)
    assert summary["stopped_flat"] is True and summary["env_steps"] == h[-1][0] < 20_000
    assert flat_for(h, 800) and not any(flat_for(h[:i], 800) for i in range(1, len(h)))


@pytest.mark.parametrize("argv,needle", [
    (["train", "--stop-when-flat", "1000"], "a dads run has none"),  # DADS has no goal evaluation
    (["train", "--algorithm", "diayn", "--stop-when-flat", "1000"], "a diayn run has none"),
    (["gcrl", "--env", "point-mass", "--stop-when-flat", "1000", "--eval-every", "0"], "--eval-every > 0"),
    (["gcrl", "--env", "point-mass", "--stop-when-flat", "-1"], "--stop-when-flat must be >= 0"),
])  # fmt: skip
def test_stop_when_flat_refusals(argv, needle, capsys):
    assert refused(capsys, needle, *argv)
