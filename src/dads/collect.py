"""Experience collection: ``num_envs`` environments in lockstep, one jitted policy call per step,
a skill held per episode (optionally re-sampled inside it)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from dads.envs import EnvSpec, to_env_action, true_next_obs
from dads.errors import NumericsError, env_call
from dads.replay import FIELDS
from dads.skills import SkillPrior


@dataclass
class Trajectories:
    """What a collection call returns; arrays have a leading (time * env) axis."""

    obs: np.ndarray
    skill: np.ndarray
    action: np.ndarray
    logp: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    reward: np.ndarray
    episodes: int = 0
    nonfinite_resets: int = 0

    def as_dict(self) -> dict[str, np.ndarray]:
        """The transition fields, as ReplayBuffer.add takes them."""
        return {k: getattr(self, k) for k in FIELDS}


MAX_NONFINITE_STEPS = 100
"""An environment whose transitions are non-finite on this many consecutive steps (reset after
each) is broken, not unlucky: collection stops with a NumericsError (``dads train``: one line, exit
3, the checkpoints before kept). A simulator that blows up now and then is reset and goes on."""


@dataclass
class Collector:
    """Steps a vector env with the current actor. ``act(params, local_obs, skill, key)`` must
    return (action in [-1, 1], log-prob); it is jitted once. ``policy``, when set, replaces it:
    a host-side ``policy(params, full_obs, skill, key) -> (action, logp)`` (the MBRL planner,
    which sees the x-y position and keeps a plan per env: its ``episodes_done(mask)``, if any, is
    called when episodes end). The skill field may carry any per-episode conditioning drawn by
    ``prior.sample_np`` (the MBRL goals)."""

    venv: object
    spec: EnvSpec
    prior: SkillPrior
    act: Callable
    seed: int = 0
    resample_prob: float = 0.0
    resample_min_steps: int = 0
    fixed_skills: np.ndarray | None = None
    policy: Callable | None = None
    max_nonfinite_steps: int = MAX_NONFINITE_STEPS
    rng: np.random.Generator = field(init=False)

    def __post_init__(self):
        self.rng = np.random.default_rng(self.seed)
        self.n = self.venv.num_envs
        self.nonfinite_streak = np.zeros(self.n, int)  # consecutive non-finite steps of each env
        local = jnp.asarray(self.spec.local_dims, int)
        self._policy = jax.jit(lambda p, o, z, k: self.act(p, o[:, local], z, k))
        self.reset()

    def reset(self) -> None:
        seed = int(self.rng.integers(2**31))
        self.obs, _ = env_call("reset", lambda: self.venv.reset(seed=seed), (self.n, self.spec.obs_dim))
        self.skill = self._new_skills(self.n)
        self.skill_steps = np.zeros(self.n, int)
        self._episodes_done(np.ones(self.n, bool))

    def _episodes_done(self, done: np.ndarray) -> None:
        hook = getattr(self.policy, "episodes_done", None)
        if hook is not None:
            hook(done)

    def _new_skills(self, n: int) -> np.ndarray:
        if self.fixed_skills is not None:
            return self.fixed_skills.copy()
        return self.prior.sample_np(self.rng, n)

    def collect(self, params, steps: int, key: jax.Array) -> Trajectories:
        """Run ``steps`` lockstep steps (so steps * num_envs transitions)."""
        out = {k: [] for k in FIELDS}
        episodes = nonfinite = 0
        keys = jax.random.split(key, steps)
        for t in range(steps):
            if self.policy is not None:
                a, logp = self.policy(params, self.obs, self.skill, keys[t])
            else:
                a, logp = self._policy(params, self.obs, self.skill, keys[t])
            a, logp = np.asarray(a), np.asarray(logp)
            env_action = to_env_action(a, self.venv.single_action_space)
            next_obs, reward, term, trunc, info = env_call("step", lambda a=env_action: self.venv.step(a),
                                                           (self.n, self.spec.obs_dim))  # fmt: skip
            done = term | trunc
            true_next = true_next_obs(next_obs, done, info)
            ok = np.isfinite(true_next).all(-1) & np.isfinite(self.obs).all(-1)
            self.nonfinite_streak = np.where(ok, 0, self.nonfinite_streak + 1)
            if self.nonfinite_streak.max() >= self.max_nonfinite_steps:
                i = int(self.nonfinite_streak.argmax())
                raise NumericsError(f"the environment returned non-finite observations on "
                                    f"{self.max_nonfinite_steps} consecutive steps (env {i} of {self.n}, "
                                    "reset after each): it is broken")  # fmt: skip
            for name, v in (("obs", self.obs), ("skill", self.skill), ("action", a),
                            ("logp", logp), ("next_obs", true_next), ("terminated", term),
                            ("reward", reward)):  # fmt: skip
                out[name].append(np.asarray(v, np.float32)[ok])
            if not ok.all():  # a broken simulator state: reset that env, never store it
                nonfinite += int((~ok).sum())
                for i in np.flatnonzero(~ok):
                    next_obs[i], _ = env_call("reset", self.venv.envs[i].reset, (self.spec.obs_dim,))
                done = done | ~ok
            episodes += int(done.sum())
            if done.any():
                self._episodes_done(done)
            self.obs = next_obs
            self.skill_steps += 1
            change = done.copy()
            if self.resample_prob > 0:
                change |= (self.skill_steps >= self.resample_min_steps) & (
                    self.rng.random(self.n) < self.resample_prob
                )
            if change.any():
                fresh = self._new_skills(self.n)
                self.skill[change] = fresh[change]
                self.skill_steps[change] = 0
        arrays = {k: np.concatenate(v) for k, v in out.items()}
        return Trajectories(**arrays, episodes=episodes, nonfinite_resets=nonfinite)
