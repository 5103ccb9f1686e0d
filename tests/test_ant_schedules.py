"""bench/ant_schedules.py, docs/benchmarks.md section 10's figure and table: the mean over training
seeds is taken at the kept checkpoints every seed has, the best seed is the lowest dense Delta at a
kept checkpoint, the markdown rows are the table's, and a missing curve is one line and exit 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).parents[1] / "bench" / "ant_schedules.py"


def _entry(ckpt: str, env_steps: int, delta: float, reached: float, hours: float) -> dict:
    return {"checkpoint": ckpt, "env_steps": env_steps, "train_hours": hours, "coverage": 0.5,
            "median_speed": 0.1, "results": {
                "dense/planner": {"delta_mean": delta, "reached": reached, "delta_floor": 0.3},
                "sparse/planner": {"delta_mean": 0.9, "reached": 0.0, "delta_floor": 0.3}}}  # fmt: skip


def _run(tmp: Path, name: str, entries: list[dict]) -> Path:
    run = tmp / name
    (run / "eval" / "along-paper-goals").mkdir(parents=True)
    (run / "eval" / "along-paper-goals" / "curve.json").write_text(json.dumps({"checkpoints": entries}))
    return run


def _script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)


def test_seed_mean_best_seed_and_rows(tmp_path):
    # Three seeds; all keep 0.5M and 1.0M; seed 2 also has a rotating checkpoint and no 1.5M.
    s0 = _run(tmp_path, "s0", [_entry("kept/ckpt_000996.npz", 500_000, 0.8, 0.0, 0.5),
                               _entry("kept/ckpt_001996.npz", 1_000_000, 0.6, 0.5, 1.0),
                               _entry("kept/ckpt_002996.npz", 1_500_000, 0.3, 1.0, 1.5)])  # fmt: skip
    s1 = _run(tmp_path, "s1", [_entry("kept/ckpt_000996.npz", 500_000, 0.9, 0.0, 0.7),
                               _entry("kept/ckpt_001996.npz", 1_000_000, 0.5, 0.5, 1.2)])  # fmt: skip
    s2 = _run(tmp_path, "s2", [_entry("kept/ckpt_000996.npz", 500_000, 1.0, 0.0, 0.6),
                               _entry("ckpt_001200.npz", 600_000, 0.2, 1.0, 0.7),
                               _entry("kept/ckpt_001996.npz", 1_000_000, 0.7, 1.0, 1.1)])  # fmt: skip
    out = _script(f"off={s0},{s1},{s2}", f"one={s0}", "--out", str(tmp_path / "fig.png"))
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "fig.png").stat().st_size > 10_000
    rep = json.loads(out.stdout)
    means = rep["off"]["mean_over_seeds"]
    assert [m["env_steps"] for m in means] == [500_000, 1_000_000]  # 1.5M: one seed; 0.6M: rotating
    assert abs(means[0]["delta_mean"] - 0.9) < 1e-9 and abs(means[1]["delta_mean"] - 0.6) < 1e-9
    assert means[1]["delta_per_seed"] == [0.6, 0.5, 0.7] and means[1]["seeds"] == 3
    lo, hi = means[1]["delta_ci"]
    assert 0.5 <= lo < 0.6 < hi <= 0.7
    assert abs(means[1]["reached"] - 2 / 3) < 1e-9 and abs(means[0]["train_hours"] - 0.6) < 1e-9
    # best seed: the lowest Delta at a kept checkpoint (s0's 1.5M), not s2's rotating 0.2
    assert rep["off"]["best_seed"] == {"run": str(s0), "checkpoint": "kept/ckpt_002996.npz",
                                       "env_steps": 1_500_000, "delta_mean": 0.3}  # fmt: skip
    assert rep["one"]["mean_over_seeds"] == [] and len(rep["one"]["seeds"]) == 1

    md = _script(f"off={s0},{s2}", "--markdown")
    assert md.returncode == 0, md.stderr
    rows = md.stdout.strip().splitlines()
    assert rows[0] == "| off s0 | 0.50M | 0.50 | 0.80 | 0% | 0% | 0.30 | 8/16 | 0.100 |"
    assert rows[4] == "| off s1 | 0.60M (newest) | 0.70 | 0.20 | 100% | 0% | 0.30 | 8/16 | 0.100 |"
    assert len(rows) == 6


def test_two_seeds_have_no_interval(tmp_path):
    s0 = _run(tmp_path, "s0", [_entry("kept/ckpt_000996.npz", 500_000, 0.8, 0.0, 0.5)])
    s1 = _run(tmp_path, "s1", [_entry("kept/ckpt_000996.npz", 500_000, 0.6, 0.0, 0.5)])
    out = _script(f"off={s0},{s1}", "--out", str(tmp_path / "fig.png"))
    assert out.returncode == 0, out.stderr
    (m,) = json.loads(out.stdout)["off"]["mean_over_seeds"]
    assert m["delta_ci"] is None and abs(m["delta_mean"] - 0.7) < 1e-9


def test_missing_curve_is_one_line(tmp_path):
    out = _script(f"off={tmp_path / 'nope'}", "--out", str(tmp_path / "fig.png"))
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0 and "dads evaluate --run" in out.stderr
    bad = _script("no-equals-sign")
    assert bad.returncode == 2 and "expected LABEL=RUN_DIR" in bad.stderr
