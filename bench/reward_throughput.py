"""Intrinsic-reward throughput (transition x alternative-skill pairs per second) for the Ant x-y
prior model (no state input, hidden 512) and the full-observation Humanoid model (45-d input,
47-d output, hidden 1024), L = 100 and 500, float32 (blocked, the default on CPUs, and in one
block) and the opt-in bfloat16, against a dense matmul roofline measured in the same run; and the
bf16 reward error.

    python bench/reward_throughput.py
"""

from __future__ import annotations

from dataclasses import replace

import jax
import jax.numpy as jnp
import numpy as np
from _common import matmul_roofline, save, timeit

from dads.intrinsic_reward import skill_rewards
from dads.skill_dynamics import SkillDynamics
from dads.skills import SkillPrior

N = 256  # transitions per batch

MODELS = {
    "ant-xy-prior": SkillDynamics(input_dims=(), target_dims=(0, 1), skill_dim=2, hidden=512),
    "humanoid-full": SkillDynamics(
        input_dims=tuple(range(2, 47)), target_dims=tuple(range(47)), skill_dim=5, hidden=1024
    ),  # fmt: skip
}


def flops_per_pair(dyn: SkillDynamics) -> float:
    """Multiply-adds x 2 of one forward pass (the three dense layers dominate)."""
    d_in, h = len(dyn.input_dims) + dyn.skill_dim, dyn.hidden
    heads = dyn.num_experts * (1 + len(dyn.target_dims))
    return 2.0 * (d_in * h + h * h + h * heads)


def run(name: str, dyn: SkillDynamics, L: int, dtype: str, block_rows: int | None = None):
    """(pairs per second, rewards) of one jitted skill_rewards call; block_rows None: the default
    (CPU_BLOCK_ROWS on a CPU), 0: one block (the whole (N * L, hidden) matrix at once)."""
    model = replace(dyn, compute_dtype=dtype)
    state = dyn.init(jax.random.PRNGKey(0))
    obs_dim = 47 if "humanoid" in name else 29
    rng = np.random.default_rng(0)
    obs = jnp.asarray(rng.normal(size=(N, obs_dim)).astype(np.float32))
    nxt = obs + 0.1
    z = jnp.asarray(rng.uniform(-1, 1, (N, dyn.skill_dim)).astype(np.float32))
    prior = SkillPrior("continuous", dyn.skill_dim)
    f = jax.jit(lambda k: skill_rewards(lambda a, b, c: model.log_prob(state, a, b, c), obs, z, nxt,
                                        k, prior, L, block_rows=block_rows)[0])  # fmt: skip
    key = jax.random.PRNGKey(1)
    sec = timeit(lambda: f(key).block_until_ready())
    return N * (L + 1) / sec, f(key)


if __name__ == "__main__":
    rows = []
    for name, dyn in MODELS.items():
        roof = {d: matmul_roofline(dyn.hidden, d) for d in ("float32", "bfloat16")}
        for L in (100, 500):
            pairs32, r32 = run(name, dyn, L, "float32")
            whole32, _ = run(name, dyn, L, "float32", block_rows=0)
            pairs16, r16 = run(name, dyn, L, "bfloat16")
            fpp = flops_per_pair(dyn)
            rows.append({
                "model": name, "L": L,
                "f32_pairs_per_s": round(pairs32),
                "f32_fraction_of_roofline": round(pairs32 * fpp / roof["float32"], 2),
                "f32_one_block_pairs_per_s": round(whole32), "blocking_speedup": round(pairs32 / whole32, 2),
                "bf16_pairs_per_s": round(pairs16), "bf16_speedup": round(pairs16 / pairs32, 2),
                "bf16_fraction_of_bf16_roofline": round(pairs16 * fpp / roof["bfloat16"], 2),
                "bf16_reward_abs_error_mean": float(jnp.mean(jnp.abs(r16 - r32))),
                "bf16_reward_abs_error_max": float(jnp.max(jnp.abs(r16 - r32))),
                "roofline_f32_gflops": round(roof["float32"] / 1e9, 1),
                "roofline_bf16_gflops": round(roof["bfloat16"] / 1e9, 1),
            })  # fmt: skip
    save("reward_throughput", {"batch": N, "rows": rows})
