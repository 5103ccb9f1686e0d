"""The MBRL action planner before and after its exact speed-up, and the opt-in bf16 rollouts
all measured in one process on the same machine:

- ``before``: the rollout as it was (``all_members_returns`` below): every ensemble member on
  every candidate, candidate k keeping member k mod 3's draw;
- ``after``: ``dads.methods.ensemble.action_returns``: each member on its own candidates only
  (the same draws, a third of the matmuls), the rollout noise drawn before the scan;
- ``after, bf16``: the same with ``--plan-dtype bfloat16`` (bf16 matmul inputs, float32
  accumulation; opt-in).

Parts: ``latency`` (one decision on Ant's dimensions, 1 and 5 envs, three planner settings),
``collection`` (weak-oracle collection on the Ant, 5 envs: env steps/s of planner + simulator),
``decisions`` (bf16 against float32 first actions from the same states and keys on an ensemble
fitted to 20k random Ant steps, against float32 with another key: the planner's own sampling
spread; and Delta on 4 goals with each), ``learning`` (point-mass weak-oracle MBRL, 3 seeds per
dtype: the final eval_delta, eval_success, model_error).

    python bench/mbrl_planner.py [latency collection decisions learning]
"""

from __future__ import annotations

import sys
import tempfile
import time
from dataclasses import replace
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from _common import save, timeit

import dads.methods.mbrl as mbrl
from dads.collect import Collector
from dads.envs import make_env
from dads.methods.ensemble import Ensemble, ensemble_for
from dads.trainer import train

VARIANTS = ("before", "after", "after, bf16")


def all_members_returns(ens, state, plans, obs0, reward, key):
    """The rollout before the speed-up (the code as it was): every member on every candidate."""
    k = plans.shape[0]
    member = jnp.arange(k) % ens.members
    start = jnp.broadcast_to(obs0, (k,) + obs0.shape)

    def step(obs, xs):
        a, kk = xs
        nxt = ens.sample_next(state, obs, a, member, kk)
        return nxt, reward(nxt)

    keys = jax.random.split(key, plans.shape[1])
    _, rewards = jax.lax.scan(step, start, (jnp.moveaxis(plans, 1, 0), keys))
    return jnp.sum(rewards, 0)


_AFTER = mbrl.action_returns


def use(variant: str, ens: Ensemble) -> Ensemble:
    """Point the planner at ``variant``'s rollout; returns the ensemble to plan with."""
    mbrl.action_returns = all_members_returns if variant == "before" else _AFTER
    mbrl._decide.cache_clear()
    return replace(ens, plan_dtype="bfloat16" if "bf16" in variant else "float32")


def latency() -> list[dict]:
    rows = []
    for k, r in ((64, 2), (32, 2), (128, 3)):
        cfg = mbrl.mbrl_config("ant", "random", plan_candidates=k, plan_refinements=r)
        base = Ensemble(29, 8, tuple(range(2, 29)), cfg.method.ensemble_size, cfg.hidden)
        state = base.init(jax.random.PRNGKey(0))
        for envs in (1, 5):
            keys = jax.random.split(jax.random.PRNGKey(1), envs)
            means = jnp.zeros((envs, cfg.method.plan_horizon, 8))
            obs, goals = jnp.zeros((envs, 29)), jnp.full((envs, 2), 10.0)
            row = {"K": k, "R": r, "H": cfg.method.plan_horizon, "envs": envs}
            for v in VARIANTS:
                decide = mbrl.make_decide(use(v, base), cfg, (0, 1))
                call = partial(decide, state, keys, means, obs, goals)
                row[f"{v} ms"] = round(1e3 * timeit(lambda c=call: np.asarray(c()), repeats=10, warmup=2), 1)
            row["speed-up"] = round(row["before ms"] / row["after ms"], 2)
            row["bf16 speed-up"] = round(row["before ms"] / row["after, bf16 ms"], 2)
            rows.append(row)
            print(row, flush=True)
    return rows


def collection(steps: int = 60) -> list[dict]:
    cfg = mbrl.mbrl_config("ant", "weak-oracle")
    venv, spec = make_env(cfg)
    base = ensemble_for(cfg, spec)
    state = base.init(jax.random.PRNGKey(0))
    rows = []
    try:
        for v in VARIANTS:
            planner = mbrl.ActionPlanner(use(v, base), cfg, spec.xy_dims, cfg.num_envs)
            col = Collector(venv, spec, mbrl.GoalPrior(cfg.method.goal_range), None, seed=0, policy=planner)
            col.collect(state, 3, jax.random.PRNGKey(0))  # compile
            planner.take_ms()  # the timings from here on
            t = time.perf_counter()
            traj = col.collect(state, steps, jax.random.PRNGKey(1))
            rate = len(traj.obs) / (time.perf_counter() - t)
            rows.append({"variant": v, "env steps": len(traj.obs), "env_steps_per_s": round(rate, 1),
                         "planner ms per call": round(planner.take_ms(), 1)})  # fmt: skip
            print(rows[-1], flush=True)
    finally:
        venv.close()
    return rows


def decisions(random_steps: int = 20_000, fit_steps: int = 2000, states: int = 50) -> dict:
    cfg = mbrl.mbrl_config("ant", "random")
    venv, spec = make_env(cfg)
    base = ensemble_for(cfg, spec)
    try:
        col = Collector(venv, spec, mbrl.GoalPrior(cfg.method.goal_range), None, seed=0,
                        fixed_skills=np.full((cfg.num_envs, 2), np.nan, np.float32),
                        policy=mbrl.random_actions(spec.act_dim))  # fmt: skip
        traj = col.collect(None, random_steps // cfg.num_envs, jax.random.PRNGKey(0))
    finally:
        venv.close()
    state = base.init(jax.random.PRNGKey(0))
    state = base.fit_normaliser(state, traj.obs, traj.action, traj.next_obs)
    fit = mbrl._fit_phase(base)
    rng = np.random.default_rng(0)
    for _ in range(fit_steps // 200):
        idx = rng.integers(0, len(traj.obs), (200, base.members, cfg.batch_size))
        state, info = fit(state, traj.obs[idx], traj.action[idx], traj.next_obs[idx])
    pick = rng.choice(len(traj.obs), states, replace=False)
    obs = jnp.asarray(traj.obs[pick])
    angle = rng.uniform(0, 2 * np.pi, states)
    goals = jnp.asarray(obs[:, :2] + 10.0 * np.stack([np.cos(angle), np.sin(angle)], 1), jnp.float32)
    means = jnp.zeros((states, cfg.method.plan_horizon, spec.act_dim))
    first = {}
    for name, v, seed in (("f32", "after", 1), ("f32, other key", "after", 2), ("bf16", "after, bf16", 1)):
        decide = mbrl.make_decide(use(v, base), cfg, spec.xy_dims)
        first[name] = np.asarray(decide(state, jax.random.split(jax.random.PRNGKey(seed), states), means, obs,
                                        goals))[:, 0]  # fmt: skip
    gap = lambda a, b: float(np.mean(np.abs(first[a] - first[b])))  # noqa: E731
    cos = lambda a, b: float(np.mean(np.sum(first[a] * first[b], 1) / (  # noqa: E731
        np.linalg.norm(first[a], axis=1) * np.linalg.norm(first[b], axis=1) + 1e-9)))
    out = {"model": f"ensemble fitted to {random_steps} random Ant steps ({fit_steps} Adam steps, "
                    f"model_nll {float(info['model_nll']):.3f})", "states": states,
           "mean |a_bf16 - a_f32|, same keys": round(gap("bf16", "f32"), 4),
           "mean |a_f32 - a_f32|, another key": round(gap("f32, other key", "f32"), 4),
           "cosine bf16 vs f32, same keys": round(cos("bf16", "f32"), 3),
           "cosine f32 vs f32, another key": round(cos("f32, other key", "f32"), 3)}  # fmt: skip
    nav_goals = np.array([[8.0, 8.0], [-8.0, 8.0], [-8.0, -8.0], [8.0, -8.0]], np.float32)
    for name, v in (("f32", "after"), ("bf16", "after, bf16")):
        ens = use(v, base)
        _, _, metrics, _ = mbrl.run_episodes(ens, state, cfg, spec.xy_dims, nav_goals, 200, seed=0)
        out[f"Delta on 4 goals, {name}"] = round(float(np.mean([m["delta"] for m in metrics])), 3)
    print(out, flush=True)
    return out


def learning(seeds: int = 3, steps: int = 3000) -> list[dict]:
    rows = []
    for dtype in ("float32", "bfloat16"):
        runs = []
        for seed in range(seeds):
            with tempfile.TemporaryDirectory() as d:
                cfg = mbrl.mbrl_config("point-mass", "weak-oracle", total_env_steps=steps, seed=seed,
                                       run_dir=f"{d}/run", plan_dtype=dtype, progress=False)  # fmt: skip
                t = time.perf_counter()
                s = train(cfg.validate())
                runs.append({**{k: s[k] for k in ("eval_delta", "eval_success", "model_error")},
                             "seconds": time.perf_counter() - t})  # fmt: skip
        row = {"plan_dtype": dtype, "seeds": seeds, "env_steps": steps}
        for k in ("eval_delta", "eval_success", "model_error", "seconds"):
            vals = [r[k] for r in runs]
            row[k] = {"mean": round(float(np.mean(vals)), 3), "values": [round(float(x), 3) for x in vals]}
        rows.append(row)
        print(row, flush=True)
    return rows


if __name__ == "__main__":
    parts = sys.argv[1:] or ["latency", "collection", "decisions", "learning"]
    result = {p: globals()[p]() for p in parts}
    save("mbrl_planner" + ("" if not sys.argv[1:] else "_" + "_".join(parts)), result)
