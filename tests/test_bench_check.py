"""bench/check.py, the guard over the benchmark results: it passes good numbers and fails, one line
per guard, on a regressed number, a missing benchmark or a result file of the wrong shape."""

from __future__ import annotations

import copy
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

CHECK = Path(__file__).parents[1] / "bench" / "check.py"
sys.path.insert(0, str(CHECK.parent))  # check.py imports bench/_common.py, as when run as a script
_spec = importlib.util.spec_from_file_location("bench_check", CHECK)
bench_check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bench_check)


def _loop_row(preset, dtype, sps, sharing="per-transition", L=100):
    prof = {"agent_phase_gflops": 140.0, "ceiling_env_steps_per_s": 260.0, "agent_phase_s": 1.6,
            "agent_phase_per_batch_rewards_s": 5.2, "sac_fraction_of_agent_phase": 0.95}  # fmt: skip
    return {"preset": preset, "reward_dtype": dtype, "env_steps_per_s": sps, "alt_sharing": sharing,
            "num_alt_skills": L, "profile_one_iteration": prof}  # fmt: skip


GOOD = {
    "sac_throughput": {"rows": [
        {"hidden": 256, "ratio": 2.0, "ours_fraction_of_roofline": 0.8},
        {"hidden": 512, "ratio": 1.7, "ours_fraction_of_roofline": 1.0},
    ]},
    "reward_throughput": {"rows": [
        {"model": m, "f32_fraction_of_roofline": 0.95, "bf16_reward_abs_error_mean": 0.003}
        for m in ("ant-xy-prior", "humanoid-full")
    ]},
    "loop_throughput": {"f32_matmul_roofline_gflops": 150.0, "rows": [
        _loop_row("ant-xy-onpolicy", "float32", 220.0), _loop_row("ant-xy-onpolicy", "bfloat16", 230.0),
        _loop_row("ant-xy-offpolicy", "float32", 200.0), _loop_row("ant-xy-offpolicy", "bfloat16", 300.0),
        _loop_row("ant-xy-offpolicy", "float32", 600.0, "batch"),
        _loop_row("ant-xy-offpolicy", "float32", 400.0, "batch", 1000),
    ]},
    "planner_latency": {"rows": [
        {"planner": p, "goals": 1, "ms_per_decision_step_by_step": slow, "ms_per_decision_state_free": fast}
        for p, slow, fast in (("dense", 30.0, 2.3), ("sparse", 500.0, 25.0))
    ]},
    "memory": {"rows": [{"preset": "point-mass", "peak_rss_mib": 970.0}]},
    "scaling": {"rows": [{"vary": "num_alt_skills", "value": 100, "s_per_iteration": 6.6},
                         {"vary": "num_alt_skills", "value": 500, "s_per_iteration": 27.6}]},
    "bf16_effect": {"rows": [
        {"variant": v, "eval_reward": {"mean": r}, "eval_distinctness": {"mean": d}}
        for v, r, d in (("float32", 1.1, 12.0), ("bf16 rewards", 1.0, 11.0),
                        ("bf16 rewards + bf16 SAC", 1.1, 13.0))
    ]},
    "alt_sharing_learning": {"rows": [
        {"variant": v, "eval_reward": {"mean": r}, "eval_distinctness": {"mean": d},
         "planning_delta": {"mean": p}}
        for v, r, d, p in (("per-transition", 1.18, 12.0, 0.26), ("batch", 1.24, 11.9, 0.26))
    ]},
}  # fmt: skip


def _write(tmp_path: Path, results: dict) -> Path:
    for name, result in results.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(result))
    return tmp_path


def test_good_numbers_pass(tmp_path):
    passed, failed = bench_check.check(_write(tmp_path, GOOD))
    assert failed == []
    assert len(passed) == sum(len(g) for g in bench_check.GUARDS.values())


@pytest.mark.parametrize(
    "name, path, value, expect",
    [
        ("sac_throughput", ("rows", 0, "ratio"), 1.2, "1.5x SB3"),
        ("sac_throughput", ("rows", 0, "ratio"), None, "1.5x SB3"),  # SB3 not installed
        ("reward_throughput", ("rows", 1, "f32_fraction_of_roofline"), 0.3, "full-observation"),
        ("loop_throughput", ("rows", 3, "env_steps_per_s"), 220.0, "bf16 rewards"),
        ("loop_throughput", ("rows", 0, "env_steps_per_s"), 100.0, "roofline ceiling"),
        ("loop_throughput", ("rows", 0, "profile_one_iteration", "agent_phase_per_batch_rewards_s"), 2.0,
         "once per iteration"),
        ("loop_throughput", ("rows", 4, "env_steps_per_s"), 450.0, "2.5x per-transition"),
        ("loop_throughput", ("rows", 5, "env_steps_per_s"), 280.0, "L = 1000"),
        ("loop_throughput", ("rows", 4, "profile_one_iteration", "sac_fraction_of_agent_phase"), 0.5,
         "SAC-bound"),
        ("planner_latency", ("rows", 0, "ms_per_decision_state_free"), 25.0, "under 20 ms"),
        ("memory", ("rows", 0, "peak_rss_mib"), 5000.0, "4 GiB"),
        ("scaling", ("rows", 1, "s_per_iteration"), 7.0, "linear in L"),
        ("bf16_effect", ("rows", 2, "eval_distinctness", "mean"), 8.0, "0.8 as well"),
        ("alt_sharing_learning", ("rows", 1, "planning_delta", "mean"), 0.4, "0.8 as well"),
    ],
)
def test_a_regressed_number_fails_its_guard(tmp_path, name, path, value, expect):
    results = copy.deepcopy(GOOD)
    node = results[name]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    _, failed = bench_check.check(_write(tmp_path, results))
    assert len(failed) == 1 and failed[0].startswith(name) and expect in failed[0], failed


def test_missing_benchmark_and_wrong_shape_fail(tmp_path):
    results = copy.deepcopy(GOOD)
    del results["memory"]
    del results["scaling"]["rows"][0]["s_per_iteration"]
    _, failed = bench_check.check(_write(tmp_path, results))
    assert any("memory: not run" in f for f in failed)
    assert any(f.startswith("scaling") and "lacks" in f for f in failed)


def test_cli_exit_status(tmp_path):
    (tmp_path / "good").mkdir()
    good_dir = _write(tmp_path / "good", GOOD)
    good = subprocess.run([sys.executable, str(CHECK), str(good_dir)], capture_output=True, text=True)
    assert good.returncode == 0, good.stdout
    assert "0 fail" in good.stdout
    empty = tmp_path / "empty"
    empty.mkdir()
    bad = subprocess.run([sys.executable, str(CHECK), str(empty)], capture_output=True, text=True)
    assert bad.returncode == 1
    assert bad.stdout.count("FAIL") == len(bench_check.GUARDS) and "Traceback" not in bad.stderr
