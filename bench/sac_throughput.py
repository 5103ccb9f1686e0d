"""SAC update throughput: ours (jitted, lax.scan over the iteration's updates, as the trainer
runs them) against Stable-Baselines3's SAC with equal networks and batch, in the same process;
with the FLOPs of one update (XLA's cost model) and each side's achieved FLOP/s against the
matmul roofline of its own library (XLA for ours, torch for SB3), which bounds the ratio; and
ours with the opt-in bf16 matmuls (--sac-dtype bfloat16).

    python bench/sac_throughput.py            # SB3 too when it is importable (.venv-bench)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _common import matmul_roofline, save, timeit, xla_flops

from dads.sac import SAC, SACBatch

OBS, SKILL, ACT, BATCH, STEPS = 27, 2, 8, 256, 64  # Ant x-y: obs without x, y; 2-D skills


def ours(hidden: int, dtype: str = "float32") -> tuple[float, float]:
    """(updates per second, FLOPs of one update); dtype: SAC's matmul dtype (bf16 is opt-in)."""
    sac = SAC(OBS, SKILL, ACT, hidden=hidden, compute_dtype=dtype)
    state = sac.init(jax.random.PRNGKey(0))
    rng = np.random.default_rng(0)
    batches = SACBatch(*(jnp.asarray(rng.normal(size=(STEPS, BATCH, d)).astype(np.float32))
                         for d in (OBS, SKILL, ACT)), jnp.asarray(rng.normal(size=(STEPS, BATCH))),
                       jnp.asarray(rng.normal(size=(STEPS, BATCH, OBS)).astype(np.float32)),
                       jnp.ones((STEPS, BATCH)))  # fmt: skip

    @jax.jit
    def phase(state, batches, key):
        def step(s, xs):
            b, k = xs
            return sac.update(s, b, k)

        return jax.lax.scan(step, state, (batches, jax.random.split(key, STEPS)))

    key = jax.random.PRNGKey(1)
    sec = timeit(lambda: jax.block_until_ready(phase(state, batches, key)))
    one = jax.tree_util.tree_map(lambda x: x[0], batches)
    return STEPS / sec, xla_flops(sac.update, state, one, key)


def torch_device() -> str:
    """SB3 runs where ours runs: on the GPU when JAX has one and torch sees CUDA, else the CPU."""
    import torch

    return "cuda" if jax.default_backend() == "gpu" and torch.cuda.is_available() else "cpu"


def torch_roofline(hidden: int) -> float | None:
    """FLOP/s of torch's (batch * 100, h) x (h, h) matmul, 2 threads on the CPU (best of 15)."""
    try:
        import torch
    except ImportError:
        return None
    torch.set_num_threads(2)
    dev = torch_device()
    x, w = torch.ones(BATCH * 100, hidden, device=dev), torch.ones(hidden, hidden, device=dev)
    sync = torch.cuda.synchronize if dev == "cuda" else lambda: None
    best = min(timeit(lambda: (torch.mm(x, w), sync()), 3, 1) for _ in range(5))
    return 2.0 * BATCH * 100 * hidden * hidden / best


def sb3(hidden: int) -> float | None:
    try:
        import gymnasium as gym
        import torch
        from stable_baselines3 import SAC as SB3SAC
    except ImportError:
        return None
    torch.set_num_threads(2)

    class Dummy(gym.Env):
        observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS + SKILL,), np.float32)
        action_space = gym.spaces.Box(-1, 1, (ACT,), np.float32)

        def reset(self, *, seed=None, options=None):
            return np.zeros(OBS + SKILL, np.float32), {}

        def step(self, action):
            return np.zeros(OBS + SKILL, np.float32), 0.0, False, False, {}

    model = SB3SAC("MlpPolicy", Dummy(), batch_size=BATCH, buffer_size=10_000, device=torch_device(),
                   policy_kwargs={"net_arch": [hidden, hidden]}, learning_starts=0)  # fmt: skip
    rng = np.random.default_rng(0)
    for _ in range(2000):
        o = rng.normal(size=(1, OBS + SKILL)).astype(np.float32)
        model.replay_buffer.add(o, o, rng.uniform(-1, 1, (1, ACT)), np.zeros(1), np.zeros(1), [{}])
    model._setup_learn(total_timesteps=1)
    sync = torch.cuda.synchronize if torch_device() == "cuda" else lambda: None
    sec = timeit(lambda: (model.train(gradient_steps=STEPS, batch_size=BATCH), sync()), repeats=3)
    return STEPS / sec


if __name__ == "__main__":
    rows = []
    for hidden in (256, 512):
        (a, flops), (a16, _), b = ours(hidden), ours(hidden, "bfloat16"), sb3(hidden)
        roof_xla, roof_torch = matmul_roofline(hidden), torch_roofline(hidden)
        row = {"hidden": hidden, "batch": BATCH, "ours_updates_per_s": round(a, 1),
               "sb3_updates_per_s": None if b is None else round(b, 1),
               "ratio": None if b is None else round(a / b, 2),
               "ours_bf16_updates_per_s": round(a16, 1), "bf16_speedup": round(a16 / a, 2),
               "bf16_ratio": None if b is None else round(a16 / b, 2),
               "gflop_per_update": round(flops / 1e9, 3),
               "ours_gflops": round(a * flops / 1e9, 1),
               "xla_matmul_roofline_gflops": round(roof_xla / 1e9, 1),
               "ours_fraction_of_roofline": round(a * flops / roof_xla, 2)}  # fmt: skip
        if b is not None and roof_torch is not None:
            row.update({"sb3_gflops": round(b * flops / 1e9, 1),
                        "torch_matmul_roofline_gflops": round(roof_torch / 1e9, 1),
                        "sb3_fraction_of_roofline": round(b * flops / roof_torch, 2),
                        "ratio_ceiling": round(roof_xla / (b * flops), 2)})  # fmt: skip
        rows.append(row)
    save("sac_throughput", {"rows": rows})
