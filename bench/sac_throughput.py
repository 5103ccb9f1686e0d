"""SAC update throughput: ours (jitted, lax.scan over the iteration's updates, as the trainer
runs them) against Stable-Baselines3's SAC with equal networks and batch, in the same process.

    python bench/sac_throughput.py            # SB3 too when it is importable (.venv-bench)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from _common import save, timeit

from dads.sac import SAC, SACBatch

OBS, SKILL, ACT, BATCH, STEPS = 27, 2, 8, 256, 64  # Ant x-y: obs without x, y; 2-D skills


def ours(hidden: int) -> float:
    sac = SAC(OBS, SKILL, ACT, hidden=hidden)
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
    return STEPS / sec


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

    model = SB3SAC("MlpPolicy", Dummy(), batch_size=BATCH, buffer_size=10_000, device="cpu",
                   policy_kwargs={"net_arch": [hidden, hidden]}, learning_starts=0)  # fmt: skip
    rng = np.random.default_rng(0)
    for _ in range(2000):
        o = rng.normal(size=(1, OBS + SKILL)).astype(np.float32)
        model.replay_buffer.add(o, o, rng.uniform(-1, 1, (1, ACT)), np.zeros(1), np.zeros(1), [{}])
    model._setup_learn(total_timesteps=1)
    sec = timeit(lambda: model.train(gradient_steps=STEPS, batch_size=BATCH), repeats=3)
    return STEPS / sec


if __name__ == "__main__":
    rows = []
    for hidden in (256, 512):
        a, b = ours(hidden), sb3(hidden)
        rows.append({"hidden": hidden, "batch": BATCH, "ours_updates_per_s": round(a, 1),
                     "sb3_updates_per_s": None if b is None else round(b, 1),
                     "ratio": None if b is None else round(a / b, 2)})  # fmt: skip
    save("sac_throughput", {"rows": rows})
