"""What limits zero-shot navigation with a run's skills: the skills, the skill dynamics' predictions,
or the planner? On the six paper goals (dense reward, 200 steps, H_Z = 10), for each seed:

- ``mppi``: the default planner (what `dads evaluate` runs), stochastic policy;
- ``mppi-deterministic``: the same with the policy's mean action;
- ``oracle``: at every decision, K = 50 skills from the prior are each *executed* for H_Z real
  steps from the current MuJoCo state (K copies of the environment) and the one with the best
  summed dense reward is kept: what greedy H_Z-step decisions could reach with these skills if
  the predictions were perfect (optimistic: it also picks the luckiest policy noise);
- ``random``: a random skill per decision.

For each: mean Delta, the fraction of episodes that reached the goal (1.5 m), and among those the
fraction of the steps after the first arrival spent within 2 m ("holding"). Plus the skills'
coverage of directions: how many of 16 direction sectors a 15 x 15 grid of skills reaches with a
displacement of at least 5 m in 200 steps, and the median 200-step displacement.

    python bench/planning_diagnostics.py RUN [--seeds 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import jax
import numpy as np

from dads.analysis import rollout_skills
from dads.envs import make_env
from dads.evaluation import env_policy
from dads.protocols import goal_set
from dads.runs import load_run
from dads.tasks import REACH_RADIUS, navigation_metrics
from dads.zero_shot import navigate

H_Z, STEPS, K = 10, 200, 50


def oracle_episode(run, goal: np.ndarray, seed: int, candidates: int = K) -> np.ndarray:
    """Positions (STEPS, 2) of one greedy-oracle episode towards ``goal``."""
    cfg, spec, prior = run.models.cfg, run.models.spec, run.models.prior
    venv, _ = make_env(replace(cfg, episode_length=10**6), num_envs=candidates)
    policy = env_policy(run.models.sac, run.sac_state.actor, spec, venv.single_action_space)
    envs = [e.unwrapped for e in venv.envs]
    xy = list(spec.xy_dims[:2])
    rng = np.random.default_rng(seed)
    key = jax.random.PRNGKey(seed)
    try:
        venv.reset(seed=seed)
        qpos, qvel = envs[0].data.qpos.copy(), envs[0].data.qvel.copy()
        positions = []
        for _ in range(STEPS // H_Z):
            for e in envs:
                e.set_state(qpos, qvel)
            obs = np.stack([e._get_obs() for e in envs])
            z = prior.sample_np(rng, candidates)
            path, score = [], np.zeros(candidates)
            for k in jax.random.split(key, H_Z + 1)[1:]:
                obs, *_ = venv.step(policy(obs, z, k))
                u = obs[:, xy]
                score -= np.linalg.norm(goal - u, axis=-1)
                path.append(u)
            key = jax.random.split(key)[0]
            best = int(np.argmax(score))
            positions += [p[best] for p in path]
            qpos, qvel = envs[best].data.qpos.copy(), envs[best].data.qvel.copy()
    finally:
        venv.close()
    return np.asarray(positions)


def holding(positions: np.ndarray, goal: np.ndarray, radius: float = 2.0) -> float:
    """Fraction of the steps after the first arrival (1.5 m) spent within ``radius``; NaN if never."""
    d = np.linalg.norm(positions - goal, axis=-1)
    hit = np.flatnonzero(d <= REACH_RADIUS)
    return float(np.mean(d[hit[0]:] <= radius)) if len(hit) else float("nan")


def summarise(episodes: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    m = [navigation_metrics(p, g) for p, g in episodes]
    hold = [holding(p, g) for p, g in episodes]
    per_goal: dict[str, list[float]] = {}
    for (_, g), x in zip(episodes, m, strict=True):
        per_goal.setdefault(f"{g[0]:g},{g[1]:g}", []).append(x["delta"])
    return {"delta_mean": float(np.mean([x["delta"] for x in m])),
            "delta_std": float(np.std([x["delta"] for x in m])),
            "reached": float(np.mean([x["reached"] for x in m])),
            "holding_after_arrival": float(np.nanmean(hold)) if np.isfinite(hold).any() else None,
            "final_distance_mean": float(np.mean([x["final_distance"] for x in m])),
            "delta_per_goal": {k: round(float(np.mean(v)), 3) for k, v in per_goal.items()}}  # fmt: skip


def coverage(run) -> dict:
    g = np.linspace(-1, 1, 15, dtype=np.float32)
    skills = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    traj, _ = rollout_skills(run, skills, STEPS, seed=0)
    xy = list(run.models.spec.xy_dims[:2])
    disp = traj[-1][:, xy] - traj[0][:, xy]
    dist = np.linalg.norm(disp, axis=-1)
    angle = np.arctan2(disp[:, 1], disp[:, 0])
    sectors = np.floor((angle + np.pi) / (2 * np.pi) * 16).astype(int) % 16
    covered = sorted(set(sectors[dist >= 5.0].tolist()))
    return {"sectors_of_16_reached_5m": len(covered), "median_displacement_200": float(np.median(dist)),
            "max_displacement_200": float(dist.max())}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("run")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--out", default=None)
    ns = p.parse_args()
    run = load_run(ns.run)
    goals = goal_set("paper-goals")
    out: dict = {"run": ns.run, "env_steps": run.meta.get("env_steps"), "seeds": ns.seeds}
    modes = {"mppi": {}, "mppi-deterministic": {"deterministic": True}, "random": {"random_skills": True}}
    for name, kw in modes.items():
        eps = []
        for seed in range(ns.seeds):
            res = navigate(run, goals, steps=STEPS, seed=seed, **kw)
            eps += [(res.positions[1:, i], goals[i]) for i in range(len(goals))]
        out[name] = summarise(eps)
        print(name, json.dumps(out[name]), flush=True)
    eps = [(oracle_episode(run, g, seed), g) for seed in range(ns.seeds) for g in goals]
    out["oracle"] = summarise(eps)
    print("oracle", json.dumps(out["oracle"]), flush=True)
    out["coverage"] = coverage(run)
    print(json.dumps(out, indent=2))
    if ns.out:
        Path(ns.out).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
