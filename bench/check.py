"""Guard the benchmark numbers: read bench/results/*.json (written by the other scripts) and fail,
one line per broken guard, when a number falls below its floor. `make bench` runs it last.

    python bench/check.py [RESULTS_DIR]

The floors are ratios measured in the same run (machine-independent as far as they can be) or
absolute targets (named in each guard), set with room for the noise of shared 2-core machines: they catch a
regression (a lost jit, a host round trip, a reward that stops fusing), not a 10% wobble.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path

from _common import RESULTS

Guard = tuple[str, Callable[[dict], bool]]


def _rows(where: Callable[[dict], bool], test: Callable[[dict], bool]) -> Callable[[dict], bool]:
    """A guard that holds when `test` holds for every row selected by `where` (and one exists)."""

    def check(result: dict) -> bool:
        rows = [r for r in result["rows"] if where(r)]
        return bool(rows) and all(test(r) for r in rows)

    return check


def _any(r: dict) -> bool:
    return True


def _prof(row: dict, key: str) -> float:
    return row["profile_one_iteration"][key]


def _per_transition(r: dict) -> bool:
    return r.get("alt_sharing", "per-transition") == "per-transition"


def _loop_agent_at_roofline(result: dict) -> bool:
    """The reward-bound agent phases (per-transition alternatives, float32) at 0.6 of the roofline."""
    roof = result["f32_matmul_roofline_gflops"]
    return _rows(lambda r: r["reward_dtype"] == "float32" and _per_transition(r),
                 lambda r: _prof(r, "agent_phase_gflops") >= 0.6 * roof)(result)  # fmt: skip


def _loop_sps(result: dict, preset: str, sharing: str, L: int = 100, dtype: str = "float32") -> float:
    (row,) = [r for r in result["rows"] if (r["preset"], r.get("alt_sharing", "per-transition"),
              r.get("num_alt_skills", 100), r["reward_dtype"]) == (preset, sharing, L, dtype)]  # fmt: skip
    return row["env_steps_per_s"]


def _loop_bf16_speedup(result: dict) -> bool:
    """bf16 rewards (SAC in float32) at least 1.15x the all-float32 off-policy loop with
    per-transition alternatives, whose time is the reward's (1.3x on AVX512-BF16 CPUs, 2.1x on
    AMX ones; a bf16 path that fell back to float32 gives 1.0x). Elsewhere SAC dominates."""
    off = "ant-xy-offpolicy", "per-transition"
    return _loop_sps(result, *off, dtype="bfloat16") >= 1.15 * _loop_sps(result, *off)


def _onpolicy_rewards_once(result: dict) -> bool:
    """On-policy: rewards once per iteration make the agent phase at least 2x faster than the
    per-batch schedule, timed in the same run (3.2x measured: ~8x less reward arithmetic)."""
    return _rows(lambda r: r["preset"] == "ant-xy-onpolicy" and r["reward_dtype"] == "float32"
                 and _per_transition(r),
                 lambda r: _prof(r, "agent_phase_per_batch_rewards_s")
                 >= 2.0 * _prof(r, "agent_phase_s"))(result)  # fmt: skip


def _shared_speedup(result: dict) -> bool:
    """Off-policy, float32: shared alternatives (L = 100) at least 2.5x per-transition (4.2x)."""
    off = "ant-xy-offpolicy"
    return _loop_sps(result, off, "batch") >= 2.5 * _loop_sps(result, off, "per-transition")


def _shared_large_L_cheap(result: dict) -> bool:
    """Shared alternatives make L nearly free: L = 1000 at least 0.5x the steps/s of L = 100."""
    off = "ant-xy-offpolicy", "batch"
    return _loop_sps(result, *off, L=1000) >= 0.5 * _loop_sps(result, *off, L=100)


def _bf16_learns_as_well(result: dict) -> bool:
    """Each bf16 variant's mean eval reward and distinctness at least 0.8 of float32's."""
    rows = {r["variant"]: r for r in result["rows"]}
    ref = rows.pop("float32")
    return bool(rows) and all(r[k]["mean"] >= 0.8 * ref[k]["mean"] for r in rows.values()
                              for k in ("eval_reward", "eval_distinctness"))  # fmt: skip


def _shared_learns_as_well(result: dict) -> bool:
    """Shared alternatives: mean eval reward and distinctness at least 0.8 of per-transition's, and
    planning Delta at most 1.25x of it."""
    rows = {r["variant"]: r for r in result["rows"]}
    ref, shared = rows["per-transition"], rows["batch"]
    return (all(shared[k]["mean"] >= 0.8 * ref[k]["mean"] for k in ("eval_reward", "eval_distinctness"))
            and shared["planning_delta"]["mean"] <= 1.25 * ref["planning_delta"]["mean"])  # fmt: skip


def _scaling_linear_in_L(result: dict) -> bool:
    s = {r["value"]: r["s_per_iteration"] for r in result["rows"] if r["vary"] == "num_alt_skills"}
    return 2.5 <= s[500] / s[100] <= 7.0  # cost ~ a + b L: 4.3x expected from 100 to 500


GUARDS: dict[str, list[Guard]] = {
    "sac_throughput": [
        (
            "SAC at 256x256 at least 1.5x SB3 (target 2x)",
            _rows(lambda r: r["hidden"] == 256, lambda r: r["ratio"] is not None and r["ratio"] >= 1.5),
        ),
        (
            "SAC updates at least 0.6 of the XLA matmul roofline",
            _rows(_any, lambda r: r["ours_fraction_of_roofline"] >= 0.6),
        ),
    ],
    "reward_throughput": [
        (
            "float32 full-observation reward at least 0.5 of the roofline (target: half the roofline)",
            _rows(lambda r: r["model"] == "humanoid-full", lambda r: r["f32_fraction_of_roofline"] >= 0.5),
        ),
        (
            "float32 x-y prior reward at least 0.5 of the roofline",
            _rows(lambda r: r["model"] == "ant-xy-prior", lambda r: r["f32_fraction_of_roofline"] >= 0.5),
        ),
        (
            "bf16 reward error (mean abs) at most 0.01",
            _rows(_any, lambda r: r["bf16_reward_abs_error_mean"] <= 0.01),
        ),
    ],
    "loop_throughput": [
        ("float32 agent phase at least 0.6 of the matmul roofline", _loop_agent_at_roofline),
        (
            "float32 loop at least 0.5 of its roofline ceiling",
            _rows(
                lambda r: r["reward_dtype"] == "float32",
                lambda r: r["env_steps_per_s"] >= 0.5 * _prof(r, "ceiling_env_steps_per_s"),
            ),
        ),
        ("bf16 rewards at least 1.15x float32 end to end", _loop_bf16_speedup),
        ("on-policy rewards once per iteration at least 2x the per-batch agent phase",
         _onpolicy_rewards_once),
        ("shared alternatives at least 2.5x per-transition off-policy", _shared_speedup),
        ("shared alternatives: L = 1000 at least 0.5x the speed of L = 100", _shared_large_L_cheap),
        (
            "shared alternatives (L = 100, float32): agent phase SAC-bound (SAC at least 0.7 of it)",
            _rows(lambda r: r.get("alt_sharing") == "batch" and r.get("num_alt_skills") == 100
                  and r["reward_dtype"] == "float32",
                  lambda r: _prof(r, "sac_fraction_of_agent_phase") >= 0.7),
        ),
    ],
    "planner_latency": [
        (
            "dense MPPI decision (x-y prior, 1 goal) under 20 ms (target: 20 ms on a CPU)",
            _rows(
                lambda r: r["planner"] == "dense" and r["goals"] == 1,
                lambda r: r["ms_per_decision_state_free"] < 20.0,
            ),
        ),
        (
            "state-free planning faster than step by step",
            _rows(_any, lambda r: r["ms_per_decision_state_free"] < r["ms_per_decision_step_by_step"]),
        ),
    ],
    "memory": [("every preset under 4 GiB peak RSS", _rows(_any, lambda r: r["peak_rss_mib"] < 4096))],
    "scaling": [("iteration time linear in L (100 -> 500: 2.5x to 7x)", _scaling_linear_in_L)],
    "bf16_effect": [("bf16 opt-ins learn the point-mass 0.8 as well as float32", _bf16_learns_as_well)],
    "alt_sharing_learning": [
        ("shared alternatives learn the point-mass 0.8 as well as per-transition", _shared_learns_as_well)
    ],
}


def check(results: Path) -> tuple[list[str], list[str]]:
    """(passed, failed) guard descriptions for the result files in `results`."""
    passed, failed = [], []
    for name, guards in GUARDS.items():
        path = results / f"{name}.json"
        if not path.is_file():
            failed.append(f"{name}: not run ({path} missing)")
            continue
        result = json.loads(path.read_text())
        for text, guard in guards:
            try:
                ok = guard(result)
            except (KeyError, TypeError, ValueError, ZeroDivisionError) as e:
                ok, text = False, f"{text} (result file lacks {e})"
            (passed if ok else failed).append(f"{name}: {text}")
    return passed, failed


def main(argv: list[str]) -> int:
    results = Path(argv[0]) if argv else RESULTS
    passed, failed = check(results)
    for line in passed:
        print(f"ok    {line}")
    for line in failed:
        print(f"FAIL  {line}")
    print(f"{len(passed)} guards hold, {len(failed)} fail")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
