"""Whole training-loop throughput (env steps/s) of ant-xy-onpolicy and ant-xy-offpolicy, exact
(float32) and with the opt-in bf16 rewards (and bf16 SAC), against raw gymnasium Ant-v5 stepping with
random actions measured in the same process; plus where an iteration's time goes, the FLOPs of
its update phases (XLA's cost model) and the ceiling those FLOPs put on the loop at the measured
matmul roofline.

    python bench/loop_throughput.py
"""

from __future__ import annotations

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
    """Seconds of each part of one iteration, timed separately with the trainer's own pieces; the
    GFLOP of each update phase and the env steps/s an iteration could reach if its updates ran at
    the matmul roofline `roof` (FLOP/s) and its collection at the raw stepping rate `raw`."""
    import jax

    from dads.collect import Collector
    from dads.envs import make_env
    from dads.replay import ReplayBuffer
    from dads.runs import Models
    from dads.trainer import make_phases

    cfg = preset_config(preset, **overrides)
    venv, spec = make_env(cfg)
    models = Models.build(cfg, spec)
    state = models.init(jax.random.PRNGKey(0))
    dynamics_phase, agent_phase = make_phases(models)
    col = Collector(venv, spec, models.prior, models.sac.act)
    per_iter = -(-cfg.collect_steps // cfg.num_envs)
    buf = ReplayBuffer(10_000, spec.obs_dim, cfg.skill_dim, spec.act_dim)
    key = jax.random.PRNGKey(1)
    col.collect(state["sac"].actor, per_iter, key)  # compile the policy and the key split
    t = time.perf_counter()
    buf.add(**col.collect(state["sac"].actor, per_iter, key).as_dict())
    t_collect = time.perf_counter() - t
    rng = np.random.default_rng(0)
    dyn_b = buf.sample(rng, cfg.dynamics_steps, cfg.batch_size)
    ag_b = buf.sample(rng, cfg.agent_steps, cfg.batch_size)
    run_dyn = lambda: jax.block_until_ready(dynamics_phase(state["dynamics"], state["sac"].actor, dyn_b))  # noqa: E731
    run_ag = lambda: jax.block_until_ready(agent_phase(state["sac"], state["dynamics"], ag_b, key))  # noqa: E731
    # FLOPs: XLA counts a loop body once, so count one step, with the reward in one block (the
    # same arithmetic as the blocked lax.map the trainer runs on a CPU)
    first = lambda b: {k: v[:1] for k, v in b.items()}  # noqa: E731
    _, count_ag = make_phases(models, reward_block_rows=0)
    flops_dyn = cfg.dynamics_steps * xla_flops(
        dynamics_phase, state["dynamics"], state["sac"].actor, first(dyn_b)
    )
    flops_ag = cfg.agent_steps * xla_flops(count_ag, state["sac"], state["dynamics"], first(ag_b), key)
    out = {"collect_s": t_collect, "dynamics_phase_s": timeit(run_dyn, 3), "agent_phase_s": timeit(run_ag, 3)}
    venv.close()
    out = {k: round(v, 3) for k, v in out.items()}
    steps = per_iter * cfg.num_envs
    return {
        **out,
        "dynamics_phase_gflop": round(flops_dyn / 1e9, 1),
        "agent_phase_gflop": round(flops_ag / 1e9, 1),
        "agent_phase_gflops": round(flops_ag / out["agent_phase_s"] / 1e9, 1),
        "ceiling_env_steps_per_s": round(steps / ((flops_dyn + flops_ag) / roof + steps / raw), 1),
    }


if __name__ == "__main__":
    raw = raw_ant()
    roof = matmul_roofline(512)  # the reward's dominant product, hidden 512
    rows = []
    for preset, iters in (("ant-xy-onpolicy", 3), ("ant-xy-offpolicy", 5)):
        for rdt, sdt in (("float32", "float32"), ("bfloat16", "float32"), ("bfloat16", "bfloat16")):
            dtypes = {"reward_dtype": rdt, "sac_dtype": sdt}
            sps = loop(preset, iters, **dtypes)
            rows.append({"preset": preset, "reward_dtype": rdt, "sac_dtype": sdt,
                         "env_steps_per_s": round(sps, 1), "raw_ant_steps_per_s": round(raw),
                         "ratio_to_raw": round(sps / raw, 3),
                         "profile_one_iteration": profile(preset, raw, roof, **dtypes)})  # fmt: skip
    save("loop_throughput", {"f32_matmul_roofline_gflops": round(roof / 1e9, 1), "rows": rows})
