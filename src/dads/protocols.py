"""The paper's navigation evaluation protocols (spec section 7), run on a trained run.

- ``paper-goals``: the released code's six Ant goals (10,10), (-10,10), (-10,-10), (10,-10),
  (0,-10), (5,10);
- ``random-goals``: a seeded set in [-15, 15]^2 (the same set for every run);
- ``distance-sweep``: goals at 5, 10, ..., 30 m in evenly spaced directions.

Each protocol runs with dense and/or sparse rewards over several seeds. Outputs, in
``OUT = RUN/eval/<protocol>/``: ``episodes.csv`` (one row per goal, seed and reward),
``summary.json`` (mean and std over goals and seeds), ``trajectories_<reward>.png`` and
``delta_vs_distance.png`` (with its data in ``delta_vs_distance.csv``).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from dads.errors import ConfigError
from dads.jsonio import dumps
from dads.method import method_for
from dads.plots import plot_navigation, plot_points
from dads.runs import LoadedRun
from dads.tasks import REACH_RADIUS
from dads.zero_shot import navigate

PAPER_GOALS = np.array([[10, 10], [-10, 10], [-10, -10], [10, -10], [0, -10], [5, 10]], float)
PROTOCOLS = ("paper-goals", "random-goals", "distance-sweep")
METRICS = ("delta", "steps_to_goal", "final_distance", "success", "reached", "final_success")
"""Summarised per reward and mode (``dads.tasks.navigation_metrics``): ``success`` and ``reached``
are the same number, 1 when the goal was within 1.5 m at some step; ``final_success`` 1 when the
episode ended within 1.5 m."""


def goal_set(protocol: str, num_random: int = 20, directions: int = 8,
             distances: tuple[float, ...] = (5, 10, 15, 20, 25, 30),
             min_distance: float = 0.0) -> np.ndarray:  # fmt: skip
    """The (n, 2) goals of a protocol (before any scaling). ``min_distance``: random-goals keeps
    the first ``num_random`` draws at least that far from the origin (Delta divides by ||g||, so a
    goal next to the start is ill-posed; 0 keeps the plain seeded draws)."""
    if protocol == "paper-goals":
        return PAPER_GOALS.copy()
    if protocol == "random-goals":
        draws = np.random.default_rng(2020).uniform(-15, 15, (num_random + 1000, 2))
        return draws[np.linalg.norm(draws, axis=-1) >= min_distance][:num_random]
    if protocol == "distance-sweep":
        angles = 2 * np.pi * np.arange(directions) / directions
        unit = np.stack([np.cos(angles), np.sin(angles)], -1)
        return np.concatenate([d * unit for d in distances])
    raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")


def aggregate(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Mean and std of each metric over rows (steps_to_goal over the episodes that reached)."""
    out = {}
    for m in METRICS:
        v = np.array([r[m] for r in rows], float)
        v = v[np.isfinite(v)]
        out[m] = {"mean": float(v.mean()) if len(v) else float("nan"),
                  "std": float(v.std()) if len(v) else float("nan"), "n": int(len(v))}  # fmt: skip
    return out


def evaluate_protocol(run: LoadedRun, protocol: str, out_dir: Path,
                      rewards: tuple[str, ...] = ("dense", "sparse"), seeds: tuple[int, ...] = (0, 1, 2),
                      steps: int = 200, scale: float = 1.0, random_baseline: bool = False,
                      num_random: int = 20, min_distance: float = 0.0) -> dict:  # fmt: skip
    """Run a protocol; writes the outputs listed in the module docstring and returns the summary."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    goals = goal_set(protocol, num_random=num_random, min_distance=min_distance) * scale
    cfg = run.models.cfg
    method = method_for(cfg)
    if method.own_reward is not None:  # a policy trained for one reward: evaluated with it
        rewards = (method.own_reward(cfg),)
    if random_baseline and method.no_skills and not isinstance(method.navigator, str):
        raise ConfigError(f"--random-baseline (random skills) needs a skills run; this is a "
                          f"{cfg.algorithm} run")  # fmt: skip
    modes = [method.acts_by]
    modes += ["random-skills"] if random_baseline else []
    arena = cfg.arena_size if cfg.env == "point-mass" else None
    rows: list[dict] = []
    for reward in rewards:
        for mode in modes:
            for seed in seeds:
                res = navigate(run, goals, sparse=reward != "dense", steps=steps, seed=seed,
                               random_skills=mode == "random-skills",
                               sparse_reward="unit" if reward == "sparse-unit" else "released")  # fmt: skip
                for g, m in zip(goals, res.metrics, strict=True):
                    rows.append({"protocol": protocol, "reward": reward, "mode": mode, "seed": seed,
                                 "goal_x": g[0], "goal_y": g[1],
                                 "goal_distance": float(np.linalg.norm(g)), **m})  # fmt: skip
                if seed == seeds[0]:
                    plot_navigation(res.positions, goals, out_dir / f"trajectories_{reward}_{mode}.png",
                                    f"{protocol}, {reward} reward, {mode} (seed {seed})",
                                    REACH_RADIUS, arena=arena)  # fmt: skip
    with open(out_dir / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    summary = {"protocol": protocol, "steps": steps, "scale": scale, "seeds": list(seeds),
               "goals": goals.tolist(), "results": {}}  # fmt: skip
    for reward in rewards:
        for mode in modes:
            sel = [r for r in rows if r["reward"] == reward and r["mode"] == mode]
            summary["results"][f"{reward}/{mode}"] = aggregate(sel)
    (out_dir / "summary.json").write_text(dumps(summary, indent=2))
    _delta_vs_distance(rows, out_dir)
    return summary


def _delta_vs_distance(rows: list[dict], out_dir: Path) -> None:
    """Delta's mean and std per goal distance: points with error bars, joined by lines only for
    the distance sweep (made for it; elsewhere a distance may hold a single goal)."""
    dist = np.array([round(r["goal_distance"], 1) for r in rows])
    xs = np.unique(dist)
    curves, table = {}, []
    for key in sorted({(r["reward"], r["mode"]) for r in rows}):
        sel = np.array([(r["reward"], r["mode"]) == key for r in rows])
        deltas = np.array([r["delta"] for r in rows])
        mean = np.array([deltas[sel & (dist == x)].mean() for x in xs])
        std = np.array([deltas[sel & (dist == x)].std() for x in xs])
        curves["/".join(key)] = (mean, std)
        n = [len({(r["goal_x"], r["goal_y"]) for r, d in zip(rows, dist, strict=True) if d == x}) for x in xs]
        table += [{"reward": key[0], "mode": key[1], "goal_distance": x, "delta_mean": m, "delta_std": s,
                   "goals": k} for x, m, s, k in zip(xs, mean, std, n, strict=True)]  # fmt: skip
    sweep = rows[0]["protocol"] == "distance-sweep"
    plot_points(xs, curves, out_dir / "delta_vs_distance.png", "goal distance (m)", "Delta (lower is better)",
                "Delta per goal distance (mean +- std over goals and seeds)", joined=sweep)  # fmt: skip
    with open(out_dir / "delta_vs_distance.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(table)
