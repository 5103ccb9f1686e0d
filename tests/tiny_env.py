"""A user's own environment, as a user's module would define it: a tiny planar mass whose
observation is (x, y, vx, vy), registered with gymnasium as ``TinyPoint-v0`` on import, and the
same env from a module-level factory (``make_tiny``). The tests reach it the way a user does:
``--env tiny_env:TinyPoint-v0`` or ``--env tiny_env:make_tiny`` (this directory on PYTHONPATH)."""

import gymnasium as gym
import numpy as np


class TinyPoint(gym.Env):
    """x, y move by 0.2 * action each step (clipped to [-1, 1]); velocity is the last action."""

    metadata = {"render_modes": []}

    def __init__(self, speed: float = 0.2, render_mode=None):
        self.speed = float(speed)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._s = np.zeros(4, np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._s = np.zeros(4, np.float32)
        return self._s.copy(), {}

    def step(self, action):
        a = np.clip(np.asarray(action, np.float32), -1, 1)
        self._s = np.concatenate([self._s[:2] + self.speed * a, a]).astype(np.float32)
        return self._s.copy(), float(-np.linalg.norm(self._s[:2] - 3.0)), False, False, {}


def make_tiny(speed: float = 0.2, render_mode=None) -> TinyPoint:
    """The factory form of the same env."""
    return TinyPoint(speed, render_mode)


if "TinyPoint-v0" not in gym.registry:
    gym.register("TinyPoint-v0", entry_point=TinyPoint)
