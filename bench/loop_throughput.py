"""Whole training-loop throughput (env steps/s) of ant-xy-onpolicy and ant-xy-offpolicy, with
per-transition alternatives (the released behaviour) and shared ones (``--alt-sharing batch``,
L = 100, 500, 1000), exact (float32) and with the opt-in bf16 rewards, against raw gymnasium
Ant-v5 stepping with random actions measured in the same process; plus where an iteration's
time goes, the FLOPs of its update phases (XLA's cost model) and the ceiling those FLOPs put on
the loop at the measured matmul roofline.

    python bench/loop_throughput.py [PRESET ...]
"""

from __future__ import annotations

import json
import tempfile
import time

import gymnasium as gym
import numpy as np
from _common import matmul_roofline, save, timeit, xla_flops

from dads.config import preset_config
from dads.metrics import read_metrics
from dads.trainer import train


def raw_ant(steps: int = 5000) -> float:
    env = gym.make("Ant-v5", exclude_current_positions_from_observation=False,
                   include_cfrc_ext_in_observation=False, terminate_when_unhealthy=False,
                   max_episode_steps=200)  # fmt: skip
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (steps, 8)).astype(np.float32)
    t = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def loop(preset: str, iterations: int, **overrides) -> float:
    """Median env_steps_per_s over the iterations after the first (which compiles)."""
    cfg0 = preset_config(preset)
    total = cfg0.initial_collect_steps * (not cfg0.on_policy) + iterations * cfg0.collect_steps
    with tempfile.TemporaryDirectory() as d:
        cfg = preset_config(preset, run_dir=f"{d}/run", total_env_steps=total, progress=False,
                            eval_every=0, checkpoint_every=10**6, **overrides)  # fmt: skip
        train(cfg)
        rows = read_metrics(f"{d}/run")
    return float(np.median([r["env_steps_per_s"] for r in rows[1:]]))


def profile(preset: str, raw: float, roof: float, **overrides) -> dict:
    """Seconds of each part of one iteration, timed separately with the trainer's own pieces:
    collection, the dynamics phase, the agent phase as the trainer runs it (on-policy: rewards once
    over the iteration's transitions + SAC on fixed rewards; off-policy: rewards recomputed per
    batch) and its parts (``rewards_s``: the reward computations alone; ``sac_only_s``: the same
    SAC updates on given rewards). On-policy also times the per-batch schedule earlier versions
    ran (``agent_phase_per_batch_rewards_s``). Plus the GFLOP of each update phase (XLA's cost
    model) and the env steps/s an iteration could reach if its updates ran at the matmul roofline
    `roof` (FLOP/s) and its collection at the raw stepping rate `raw`."""
    import jax
    import jax.numpy as jnp

    from dads.collect import Collector
    from dads.envs import make_env
    from dads.replay import ReplayBuffer
    from dads.runs import Models
    from dads.trainer import make_phases

    cfg = preset_config(preset, **overrides)
    venv, spec = make_env(cfg)
    models = Models.build(cfg, spec)
    state = models.init(jax.random.PRNGKey(0))
    sac0, dyn0 = state["sac"], state["dynamics"]
    ph = make_phases(models)
    col = Collector(venv, spec, models.prior, models.sac.act)
    per_iter = -(-cfg.collect_steps // cfg.num_envs)
    buf = ReplayBuffer(10_000, spec.obs_dim, cfg.skill_dim, spec.act_dim)
    key = jax.random.PRNGKey(1)
    col.collect(sac0.actor, per_iter, key)  # compile the policy and the key split
    t = time.perf_counter()
    buf.add(**col.collect(sac0.actor, per_iter, key).as_dict())
    t_collect = time.perf_counter() - t
    venv.close()
    rng = np.random.default_rng(0)
    dyn_b = buf.sample(rng, cfg.dynamics_steps, cfg.batch_size)
    ag_b = buf.sample(rng, cfg.agent_steps, cfg.batch_size)
    idx = buf.sample_indices(rng, cfg.agent_steps, cfg.batch_size)
    data = {k: jnp.asarray(v) for k, v in buf.contents().items()}
    ready = jax.block_until_ready
    zeros = jnp.zeros(len(buf))
    run_dyn = lambda: ready(ph.dynamics(dyn0, sac0.actor, dyn_b))  # noqa: E731
    run_per_batch = lambda: ready(ph.agent(sac0, dyn0, ag_b, key))  # noqa: E731
    run_rewards_once = lambda: ready(ph.rewards(dyn0, data, key))  # noqa: E731
    run_sac = lambda: ready(ph.agent_fixed(sac0, data, zeros, idx, key))  # noqa: E731
    one_batch = {k: v[0] for k, v in ag_b.items()}
    rewards_per_batch = jax.jit(lambda b, k: ph.rewards(dyn0, b, k))
    run_rewards_per_batch = lambda: ready([rewards_per_batch(one_batch, k)  # noqa: E731
                                           for k in jax.random.split(key, cfg.agent_steps)])
    # FLOPs: XLA counts a loop body once, so count one step, with the reward in one block (the
    # same arithmetic as the blocked lax.map the trainer runs on a CPU)
    first = lambda b: {k: v[:1] for k, v in b.items()}  # noqa: E731
    count = make_phases(models, reward_block_rows=0)
    flops_dyn = cfg.dynamics_steps * xla_flops(count.dynamics, dyn0, sac0.actor, first(dyn_b))
    flops_sac = cfg.agent_steps * xla_flops(count.agent_fixed, sac0, data, zeros, idx[:1], key)
    out = {"collect_s": t_collect, "dynamics_phase_s": timeit(run_dyn, 3), "sac_only_s": timeit(run_sac, 3)}
    if cfg.on_policy:
        flops_rew = xla_flops(count.rewards, dyn0, data, key)
        out["rewards_s"] = timeit(run_rewards_once, 3)
        out["agent_phase_s"] = timeit(lambda: (run_rewards_once(), run_sac()), 3)
        out["agent_phase_per_batch_rewards_s"] = timeit(run_per_batch, 3)
    else:
        flops_rew = cfg.agent_steps * xla_flops(count.rewards, dyn0, one_batch, key)
        out["rewards_s"] = timeit(run_rewards_per_batch, 3)
        out["agent_phase_s"] = timeit(run_per_batch, 3)
    out = {k: round(v, 3) for k, v in out.items()}
    steps = per_iter * cfg.num_envs
    flops_ag = flops_rew + flops_sac
    return {
        **out,
        "sac_fraction_of_agent_phase": round(out["sac_only_s"] / out["agent_phase_s"], 2),
        "dynamics_phase_gflop": round(flops_dyn / 1e9, 1),
        "rewards_gflop": round(flops_rew / 1e9, 1),
        "sac_gflop": round(flops_sac / 1e9, 1),
        "agent_phase_gflop": round(flops_ag / 1e9, 1),
        "agent_phase_gflops": round(flops_ag / out["agent_phase_s"] / 1e9, 1),
        "ceiling_env_steps_per_s": round(steps / ((flops_dyn + flops_ag) / roof + steps / raw), 1),
    }


VARIANTS = [  # (preset, iterations, overrides)
    ("ant-xy-onpolicy", 3, {}),
    ("ant-xy-onpolicy", 3, {"alt_sharing": "batch"}),
    ("ant-xy-offpolicy", 5, {}),
    *[("ant-xy-offpolicy", 8, {"alt_sharing": "batch", "num_alt_skills": L}) for L in (100, 500, 1000)],
]


if __name__ == "__main__":
    import sys

    raw = raw_ant()
    roof = matmul_roofline(512)  # the reward's dominant product, hidden 512
    rows = []
    only = sys.argv[1:]  # optional preset names
    for preset, iters, extra in VARIANTS:
        if only and preset not in only:
            continue
        for rdt, sdt in (("float32", "float32"), ("bfloat16", "float32")):
            over = {**extra, "reward_dtype": rdt, "sac_dtype": sdt}
            sps = loop(preset, iters, **over)
            rows.append({"preset": preset, "alt_sharing": over.get("alt_sharing", "per-transition"),
                         "num_alt_skills": over.get("num_alt_skills", 100), "reward_dtype": rdt,
                         "sac_dtype": sdt, "env_steps_per_s": round(sps, 1),
                         "raw_ant_steps_per_s": round(raw), "ratio_to_raw": round(sps / raw, 3),
                         "profile_one_iteration": profile(preset, raw, roof, **over)})  # fmt: skip
            print(json.dumps(rows[-1]), flush=True)
    save("loop_throughput", {"f32_matmul_roofline_gflops": round(roof / 1e9, 1), "rows": rows})
