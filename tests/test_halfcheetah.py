"""HalfCheetah skills (paper: running forward and backward with different gaits): the preset
trains from the CLI, and ``dads analyze`` measures what a skill does on a one-dimensional x: the
mean x-velocity of each skill of a z grid, in m/s from the env's own time step."""

import csv
import json

import numpy as np
import pytest
from cli_helpers import TINY, dads


def test_analyze_reports_each_skills_x_velocity_in_metres_per_second(tmp_path):
    run = tmp_path / "cheetah"
    r = dads("train", "--preset", "halfcheetah", *TINY, "--num-envs", "2", "--hidden", "16",
             "--run-dir", run)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    r = dads("analyze", "--run", run, "--steps", "12")
    assert r.returncode == 0, r.stderr[-2000:]
    result = json.loads(r.stdout)
    out = run / "analysis"
    assert (out / "x_velocity.png").stat().st_size > 1000
    with open(out / "x_velocity.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 15 * 15 == result["x_velocity_skills"]  # the 2-D skills' heatmap grid
    assert result["x_velocity_unit"] == "m/s"
    v = np.array([float(row["x_velocity"]) for row in rows])
    for row, vi in zip(rows, v, strict=True):  # displacement over simulated time, dt = 0.05 s (5 x 10 ms)
        assert float(row["dt"]) == pytest.approx(0.05)
        assert int(row["steps"]) == 12  # HalfCheetah never ends an episode early
        assert vi == pytest.approx((float(row["x_end"]) - float(row["x_start"])) / (12 * 0.05), abs=1e-4)
    assert (result["x_velocity_min"], result["x_velocity_max"]) == pytest.approx((v.min(), v.max()))
    assert result["running_forward"] == pytest.approx(np.mean(v >= 1.0))
    assert result["running_backward"] == pytest.approx(np.mean(v <= -1.0))
    assert not (out / "skill_ends_polar.png").exists()  # one x dim: no headings to plot
