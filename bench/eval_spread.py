"""How much an evaluation of the same weights moves, and why: the paper goals planned with
``--seeds`` planning seeds, then the same episodes with the first action of each episode moved by
one float32 ulp (``np.nextafter``), the size of the rounding differences between two CPUs' XLA
and MuJoCo builds (FMA contraction, vector widths).

    python bench/eval_spread.py --run ant-xy --seeds 30 --out results/eval_spread_ant-xy.json

It writes per planning seed the mean Delta over the 6 goals (unperturbed and perturbed), the 95%
interval half-width of the mean over n seeds for n = 3, 6, 12, ..., and the spread of 3-seed
means (what an evaluation with ``dads evaluate --seeds 3`` reports): if the perturbed episodes
differ from the unperturbed ones as much as two seeds do, floating-point differences between
CPUs act as a new draw of the planning seeds, and two 3-seed evaluations differ by about the
spread of 3-seed means.
"""

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

import dads
from dads.envs import true_next_obs
from dads.protocols import PAPER_GOALS
from dads.statistics import mean_ci
from dads.tasks import navigation_metrics


def episodes(skills, seed: int, steps: int, perturb: bool) -> list[float]:
    """Delta of one episode per paper goal, all in lockstep, planning seed ``seed``."""
    from gymnasium.vector import AutoresetMode, SyncVectorEnv

    goals = np.asarray(PAPER_GOALS, np.float32)
    venv = SyncVectorEnv([lambda: skills.make_env(episode_length=steps)] * len(goals),
                         autoreset_mode=AutoresetMode.SAME_STEP)  # fmt: skip
    planner = dads.SkillPlanner(skills, goal=goals, seed=seed, action_space=venv.single_action_space)
    obs, _ = venv.reset(seed=seed)
    planner.reset(obs)
    xy = list(skills.spec.xy_dims[:2])
    positions = []
    for t in range(steps):
        action = planner.act(obs)
        if perturb and t == 0:
            action = np.nextafter(action.astype(np.float32), np.float32(np.inf))
        obs, _, term, trunc, info = venv.step(action)
        positions.append(true_next_obs(obs, term | trunc, info)[:, xy])  # not the autoreset's obs
    venv.close()
    pos = np.stack(positions)
    return [navigation_metrics(pos[:, i], goals[i])["delta"] for i in range(len(goals))]


def table(values: dict) -> tuple[list[str], list[list[str]]]:
    """The docs' table of ``values`` (docs/planning.md, ``<!-- dads:results eval_spread_ant-xy -->``)."""
    widths = ", ".join(f"{n}: {w:.3f}" for n, w in values["half_width_by_seeds"].items())
    lo, hi = values["three_seed_means_p2.5_p97.5"]
    rows = [
        ["mean dense Delta over the planning seeds", f"{values['mean']:.3f}"],
        ["the same episodes, each one's first action one float32 ulp larger",
         f"{values['mean_perturbed']:.3f}"],
        ["episodes the one-ulp change alters", f"{values['episodes_changed_by_one_ulp']:.0%}"],
        ["mean change of an episode's Delta from one ulp",
         f"{values['episode_abs_change_from_one_ulp']:.3f}"],
        ["mean difference of an episode's Delta between two planning seeds",
         f"{values['episode_abs_difference_between_seeds']:.3f}"],
        ["standard deviation of one planning seed's 6-goal mean", f"{values['sd_of_seed_means']:.3f}"],
        ["95% range of a 3-seed evaluation's mean", f"[{lo:.3f}, {hi:.3f}]"],
        ["95% interval half-width of the mean, by planning seeds", widths],
        ["planning seeds for a half-width of 0.02 (normal approximation)",
         str(values["seeds_for_half_width_0.02"])],
    ]  # fmt: skip
    return ["measure", "value"], rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--run", default="ant-xy")
    p.add_argument("--seeds", type=int, default=30)
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--out", default=None)
    p.add_argument("--table-of", default=None, metavar="FILE",
                   help="instead of measuring: rewrite FILE (this script's output) with its docs table")
    a = p.parse_args(argv)
    if a.table_of:
        record = json.loads(Path(a.table_of).read_text())
        record["columns"], record["rows"] = table(record["values"])
        Path(a.table_of).write_text(json.dumps(record, indent=2) + "\n")
        return
    skills = dads.load(a.run)
    start = time.time()
    plain = np.array([episodes(skills, s, a.steps, False) for s in range(a.seeds)])
    nudged = np.array([episodes(skills, s, a.steps, True) for s in range(a.seeds)])
    seconds = time.time() - start
    means = plain.mean(1)
    rng = np.random.default_rng(0)
    threes = np.array([means[rng.choice(a.seeds, 3, replace=False)].mean() for _ in range(2000)])
    widths = {}
    for n in (3, 6, 12, 24, 48, 96):
        if n <= a.seeds:
            _, lo, hi = mean_ci(means[:n], 3)
            widths[n] = float((hi - lo) / 2)
    se = float(means.std(ddof=1))
    values = {
        "seed_mean_delta": means.tolist(), "perturbed_seed_mean_delta": nudged.mean(1).tolist(),
        "mean": float(means.mean()), "mean_perturbed": float(nudged.mean()),
        "episode_abs_change_from_one_ulp": float(np.abs(plain - nudged).mean()),
        "episode_abs_difference_between_seeds": float(np.abs(plain[1:] - plain[:-1]).mean()),
        "episodes_changed_by_one_ulp": float((np.abs(plain - nudged) > 1e-6).mean()),
        "sd_of_seed_means": se, "half_width_by_seeds": widths,
        "seeds_for_half_width_0.02": int(np.ceil((1.96 * se / 0.02) ** 2)),
        "three_seed_means_p2.5_p97.5": [float(np.percentile(threes, q)) for q in (2.5, 97.5)],
    }  # fmt: skip
    print(json.dumps(values, indent=2))
    if a.out:
        given = sys.argv[1:] if argv is None else argv
        record = {"command": "python bench/eval_spread.py " + " ".join(given),
                  "run": a.run, "seeds": a.seeds, "steps": a.steps, "seconds": round(seconds, 1),
                  "cpu": platform.processor() or platform.machine(), "date": time.strftime("%Y-%m-%d"),
                  "values": values}  # fmt: skip
        record["columns"], record["rows"] = table(values)
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(record, indent=2) + "\n")


if __name__ == "__main__":
    main()
