"""The scripts of docs/benchmarks.md section 10. bench/ant_schedules.py (figure and table): the mean
over training seeds is taken at the kept checkpoints every seed has, the best seed is the lowest
dense Delta at a kept checkpoint, the markdown rows are the table's, and a missing curve is one
line and exit 2. bench/skill_ends_along.py: the farthest skill end per heading sector, per kept
checkpoint of a real (tiny) run."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from cli_helpers import TINY

SCRIPT = Path(__file__).parents[1] / "bench" / "ant_schedules.py"
ALONG = Path(__file__).parents[1] / "bench" / "skill_ends_along.py"
sys.path.insert(0, str(ALONG.parent))  # the scripts import bench/_common.py, as when run as scripts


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


def test_farthest_per_sector_by_hand():
    _spec = importlib.util.spec_from_file_location("skill_ends_along", ALONG)
    mod = importlib.util.module_from_spec(_spec)
    _spec.loader.exec_module(mod)
    start = np.array([[1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [2.0, 0.0], [0.0, 0.0]])
    # east 3 m (sector 0), east 6 m (sector 0), north 4 m (4), west 1 m from x=2 (8), south-south-east
    end = np.array([[4.0, 1.0], [6.0, 0.0], [0.0, 4.0], [1.0, 0.0], [1.0, -7.0]])
    far = mod.farthest_per_sector(start, end)
    want = np.zeros(16)
    want[0], want[4], want[8] = 6.0, 4.0, 1.0
    want[int(np.degrees(np.arctan2(-7.0, 1.0)) % 360 // 22.5)] = np.hypot(1.0, 7.0)  # 278 deg: 12
    np.testing.assert_allclose(far, want)
    assert int(np.degrees(np.arctan2(-7.0, 1.0)) % 360 // 22.5) == 12


def test_skill_ends_along_a_tiny_run(tmp_path):
    from dads.cli import main

    run = tmp_path / "pm"
    with contextlib.redirect_stderr(io.StringIO()), contextlib.redirect_stdout(io.StringIO()):
        assert main(["train", "--run-dir", str(run), *TINY, "--total-env-steps", "520",
                     "--keep-every", "200"]) == 0  # fmt: skip
    cmd = [sys.executable, str(ALONG), f"pm={run}", "--grid", "9", "--steps", "20",
           "--out", str(tmp_path / "along.png")]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rep = json.loads((tmp_path / "along.json").read_text())
    rows = rep["runs"]["pm"]
    kept = ["checkpoints/kept/ckpt_000001.npz", "checkpoints/kept/ckpt_000003.npz"]
    assert [r["checkpoint"] for r in rows] == kept
    assert [r["env_steps"] for r in rows] == [208, 416]
    for r in rows:
        assert len(r["farthest_m"]) == 16 and min(r["farthest_m"]) >= 0
        assert r["sectors_reached"] == sum(d >= 5.0 for d in r["farthest_m"])
        assert max(r["farthest_m"]) > 0 and r["median_speed"] > 0
    assert (tmp_path / "along.png").stat().st_size > 5_000
    bare = tmp_path / "bare"
    bare.mkdir()
    refused = subprocess.run([sys.executable, str(ALONG), f"x={bare}", "--out", str(tmp_path / "x.png")],
                             capture_output=True, text=True, timeout=120)  # fmt: skip
    assert refused.returncode == 2 and "no kept checkpoints" in refused.stderr
    assert refused.stderr.strip().count("\n") == 0
