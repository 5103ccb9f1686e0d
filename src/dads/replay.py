"""Host-side transition storage: a FIFO replay buffer (off-policy) that the on-policy trainer
clears after every iteration. Every stored transition lies inside one episode."""

from __future__ import annotations

import numpy as np

FIELDS = ("obs", "skill", "action", "logp", "next_obs", "terminated", "reward")


class ReplayBuffer:
    """Fixed-capacity FIFO of transitions (obs, skill, action, logp, next_obs, terminated, reward).

    ``obs``/``next_obs`` are full observations (global coordinates included), ``action`` is in the
    policy's [-1, 1] space, ``logp`` is the behaviour log-probability log pi_old(a | s, z) and
    ``reward`` the environment's (what task-reward methods such as the meta-controller learn
    from; DADS and DIAYN recompute theirs).
    """

    def __init__(self, capacity: int, obs_dim: int, skill_dim: int, act_dim: int):
        self.capacity = capacity
        shapes = {
            "obs": (obs_dim,), "skill": (skill_dim,), "action": (act_dim,), "logp": (),
            "next_obs": (obs_dim,), "terminated": (), "reward": (),
        }  # fmt: skip
        self.data = {k: np.zeros((capacity, *s), np.float32) for k, s in shapes.items()}
        self.size = 0
        self.pos = 0

    def __len__(self) -> int:
        return self.size

    def add(self, **batch: np.ndarray) -> None:
        """Append a batch of transitions (each field with a leading batch axis)."""
        n = len(batch["obs"])
        idx = (self.pos + np.arange(n)) % self.capacity
        for k in FIELDS:
            self.data[k][idx] = batch[k]
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def clear(self) -> None:
        self.size = 0
        self.pos = 0

    def sample_indices(self, rng: np.random.Generator, steps: int, batch_size: int) -> np.ndarray:
        """(steps, batch_size) uniform indices into ``contents()``, with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return rng.integers(0, self.size, (steps, batch_size))

    def sample(self, rng: np.random.Generator, steps: int, batch_size: int) -> dict[str, np.ndarray]:
        """``steps`` independent uniform batches, stacked: each field (steps, batch_size, ...)."""
        idx = self.sample_indices(rng, steps, batch_size)
        return {k: v[idx] for k, v in self.data.items()}

    def contents(self) -> dict[str, np.ndarray]:
        """The stored transitions (views, each field (size, ...)); order is not meaningful."""
        return {k: v[: self.size] for k, v in self.data.items()}

    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays that restore the buffer exactly (used by checkpoints)."""
        out = {k: v[: self.size].copy() for k, v in self.data.items()}
        out["pos"] = np.asarray(self.pos)
        return out

    def load_state_dict(self, state: dict[str, np.ndarray]) -> None:
        size = len(state["obs"])
        for k in FIELDS:  # checkpoints written before a field existed restore it as zeros
            self.data[k][:size] = state[k] if k in state else 0.0
        self.size, self.pos = size, int(state["pos"])
