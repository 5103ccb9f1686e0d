"""The results scripts of bench/ that turn runs into the docs' tables, on small hand-made runs whose
numbers are computed by hand: bench/humanoid_runs.py (Humanoid skills) and
bench/hierarchical_seeds.py (fig. 8 left over skills seeds)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).parents[1] / "bench"


def _bench(script: str, *args, results: Path) -> subprocess.CompletedProcess:
    env = {"DADS_BENCH_RESULTS": str(results), "PATH": "/usr/bin:/bin"}
    return subprocess.run([sys.executable, str(BENCH / script), *map(str, args)], capture_output=True,
                          text=True, env=env, cwd=BENCH.parent)  # fmt: skip


def _csv(path: Path, header: list[str], rows: list[list]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows([header, *rows])


def _humanoid_run(root: Path) -> Path:
    run = root / "humanoid-xy"
    run.mkdir(parents=True)
    cfg = {"xy_prior": True, "skill_type": "continuous", "skill_dim": 2, "hidden": 256}
    (run / "config.json").write_text(json.dumps(cfg))
    # 12 iterations of 4,000 steps at 1,000 env steps/s: the first ten end 200 episodes each (20 steps
    # long), the last two 8 and 4 (500 and 1000 steps long)
    episodes = [200 * (i + 1) for i in range(10)] + [2008, 2012]
    rows = [[i, 4000 * (i + 1), e, 1000.0, 0.1 * i] for i, e in enumerate(episodes)]
    header = ["iteration", "env_steps", "episodes", "env_steps_per_s", "intrinsic_reward"]
    _csv(run / "metrics.csv", header, rows)
    skills = [[0, -1, -1, 1000, 2.5, 10.0], [1, 1, -1, 400, 1.0, 100.0], [2, -1, 1, 30, 0.2, -170.0],
              [3, 1, 1, 1000, 0.5, 0.0]]  # fmt: skip
    header = ["skill", "z0", "z1", "steps_upright", "distance", "heading_deg"]
    _csv(run / "analysis-1000" / "upright.csv", header, skills)
    return run


def test_humanoid_runs_tabulates_the_training_curve_and_the_skills(tmp_path):
    run = _humanoid_run(tmp_path)
    out = _bench("humanoid_runs.py", run, "--figure", tmp_path / "curve.png", results=tmp_path)
    assert out.returncode == 0, out.stderr
    record = json.loads((tmp_path / "humanoid-skills.json").read_text())
    assert record["command"].startswith("python bench/humanoid_runs.py")
    # 48,000 env steps in 48 s; episode length 20 over the first ten iterations, over the last ten
    # eight of 20, one of 500 and one of 1000: (8 * 20 + 500 + 1000) / 10 = 166
    # median steps up (400 + 1000) / 2 = 700; two of four up for 1000 steps; median distance 0.75, max
    # 2.5; two walk (>= 1 m), headings 10 and 100 degrees: sectors 4 and 6
    assert record["rows"] == [["`humanoid-xy`", "x-y prior, continuous D = 2", 256, "48,000", "0.0",
                               "20 → 166", 4, "700", "50%", "0.75 / 2.50", "50%", 2]]  # fmt: skip
    assert (tmp_path / "curve.png").stat().st_size > 1000
    # per 500,000 steps: one window; per 20,000: env steps 4k-16k (rewards 0-0.3, 800 episodes), 20k-36k
    # (0.4-0.8, 1000 episodes), 40k-48k (0.9-1.1; 200 + 8 + 4 episodes in 12,000 steps: 57 long)
    assert record["training"]["rows"] == [["`humanoid-xy`", "0-0.5", 12, "0.5500", "24"]]
    out = _bench("humanoid_runs.py", run, "--window", "20000", results=tmp_path)
    assert json.loads((tmp_path / "humanoid-skills.json").read_text())["training"]["rows"] == [
        ["`humanoid-xy`", "0-0.02", 4, "0.1500", "20"], ["`humanoid-xy`", "0.02-0.04", 5, "0.6000", "20"],
        ["`humanoid-xy`", "0.04-0.06", 3, "1.0000", "57"]]  # fmt: skip
    plan = tmp_path / "plan.json"  # what dads plan prints, saved
    report = {"goal": [5, -2.5], "reward": "dense", "delta": 0.8386, "final_distance": 4.1646, "reached": 0}
    plan.write_text(json.dumps(report))
    out = _bench("humanoid_runs.py", run, "--plans", plan, results=tmp_path)
    assert out.returncode == 0, out.stderr
    plans = json.loads((tmp_path / "humanoid-skills.json").read_text())["plans"]
    assert plans["rows"] == [["5, -2.5", "dense", "0.84", "4.16", "0%"]]
    out = _bench("humanoid_runs.py", run, "--plans", tmp_path / "missing.json", results=tmp_path)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert "missing.json: no such file" in out.stderr


def test_humanoid_runs_refuses_a_run_without_its_analysis_in_one_line(tmp_path):
    run = _humanoid_run(tmp_path)
    (run / "analysis-1000" / "upright.csv").unlink()
    out = _bench("humanoid_runs.py", run, results=tmp_path)
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert out.stderr.strip().splitlines() == [
        f"humanoid_runs.py: {run}/analysis-1000/upright.csv not found: run dads analyze --run {run} "
        f"--steps 1000 --out {run}/analysis-1000 first"]  # fmt: skip
    out = _bench("humanoid_runs.py", tmp_path / "nothing", results=tmp_path)
    assert out.returncode == 2 and "not a training run directory" in out.stderr
    assert "Traceback" not in out.stderr


def _meta(root: Path, name: str, deltas: list[float], finished: bool = True) -> None:
    run = root / name
    rows = [[25 * (i + 1), 50_000 * (i + 1), d] for i, d in enumerate(deltas)]
    _csv(run / "metrics.csv", ["iteration", "env_steps", "eval_delta"], rows)
    method, seed = name.split("-")[:2]
    skills = {"dads": "ant-xy", "diayn": "ant-xy-diayn"}[method] + f"-seed{seed[1:]}"
    (run / "config.json").write_text(json.dumps({"method": {"skills_run": f"/somewhere/{skills}"}}))
    if finished:
        (run / "summary.json").write_text("{}")


def test_hierarchical_seeds_takes_the_last_delta_of_each_finished_meta_controller(tmp_path):
    meta = tmp_path / "meta"
    _meta(meta, "dads-s0-goal10_10", [0.9, 0.5])
    _meta(meta, "dads-s1-goal10_10", [0.9, 0.7])
    _meta(meta, "dads-s2-goal10_10", [0.9, 0.6])
    _meta(meta, "dads-s3-goal10_10", [0.1], finished=False)  # still training: left out
    _meta(meta, "diayn-s0-goal10_10", [1.0, 0.8])
    out = _bench("hierarchical_seeds.py", meta, "--name", "fig8", results=tmp_path)
    assert out.returncode == 0, out.stderr
    record = json.loads((tmp_path / "fig8.json").read_text())
    assert record["meta_steps"] == [100_000]
    rows = {r[0]: r for r in record["rows"]}
    assert len(record["rows"]) == 2  # one goal: one row per method
    # the IQM of 0.5, 0.7, 0.6 is 0.6; one value is its own IQM, with no interval
    assert rows["dads"][:4] == ["dads", 3, "10,10", "0.500 · 0.700 · 0.600"]
    assert rows["dads"][4].startswith("0.600 [")
    assert rows["diayn"][1:5] == [1, "10,10", "0.800", "0.800"]
    assert rows["dads"][5] == "`ant-xy-seed0` · `ant-xy-seed1` · `ant-xy-seed2`"


def test_hierarchical_seeds_gives_each_goal_then_their_mean_and_keeps_seeds_with_every_goal(tmp_path):
    meta = tmp_path / "meta"
    for seed, (a, b) in enumerate([(0.5, 0.9), (0.7, 0.8), (0.6, 1.0)]):
        _meta(meta, f"dads-s{seed}-goal10_10", [1.0, a])
        _meta(meta, f"dads-s{seed}-goal-10_-10", [1.0, b])
    _meta(meta, "dads-s3-goal10_10", [0.1])  # no (-10, -10) yet: left out of every row
    out = _bench("hierarchical_seeds.py", meta, "--name", "fig8", results=tmp_path)
    assert out.returncode == 0, out.stderr
    rows = [r[:4] for r in json.loads((tmp_path / "fig8.json").read_text())["rows"]]
    assert rows == [["dads", 3, "-10,-10", "0.900 · 0.800 · 1.000"],
                    ["dads", 3, "10,10", "0.500 · 0.700 · 0.600"],
                    ["dads", 3, "mean of -10,-10 and 10,10", "0.700 · 0.750 · 0.800"]]  # fmt: skip
