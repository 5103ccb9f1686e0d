"""Skills as the action space of any RL library's agent.

``SkillEnv(env, skills, hold=10)`` is a gymnasium environment whose action is a skill: Box(-1, 1,
(D,)) for continuous skills, Discrete(D) for discrete ones. A step runs the frozen skill policy
for ``hold`` (H_Z) steps of ``env`` and returns the task's own reward summed over them (or
``reward(positions)``, a function of the x-y positions reached), the env's termination and
truncation, and ``info`` with ``positions`` (hold, 2), ``skill`` and ``env_steps``::

    skills = dads.load("point-mass-dads")
    env = dads.SkillEnv(skills.make_env(episode_length=100), skills, hold=10)
    from stable_baselines3 import PPO
    PPO("MlpPolicy", env).learn(10_000)

``GoalReward`` is the goal task on top (the observation without global coordinates plus g - u,
reward -sum ||g - u_t||): the hierarchical meta-controller of the paper (``dads hierarchical``)
is SAC on ``GoalReward(SkillEnv(...))``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import jax
import numpy as np

from dads.config import ConfigError
from dads.envs import to_env_action
from dads.skill_set import Skills

Policy = Callable[[np.ndarray, np.ndarray, int, int], np.ndarray]
"""``act(obs, z, seed, count) -> action in [-1, 1]``: the low-level policy of one observation,
its sampling key ``fold_in(PRNGKey(seed), count)`` (an episode is reproducible from its seed)."""


def skills_policy(skills: Skills, deterministic: bool = False) -> Policy:
    """The skills' policy as a ``Policy`` (one observation, key from (seed, count))."""
    act, actor = skills._act, skills.run.sac_state.actor

    def policy(obs, z, seed, count):
        key = jax.random.fold_in(jax.random.PRNGKey(seed), count)
        return np.asarray(act(actor, np.asarray(obs, np.float32)[None], np.asarray(z)[None], key,
                              deterministic))[0]  # fmt: skip

    return policy


class SkillEnv(gym.Env):
    """An environment whose action is a skill, held for ``hold`` steps (module docstring)."""

    metadata = {"render_modes": []}

    def __init__(self, env: gym.Env, skills: Skills, hold: int = 10,
                 reward: Callable[[np.ndarray], float] | None = None, deterministic: bool = False,
                 discrete_as_box: bool = False):  # fmt: skip
        """
        Args:
            env: an instance of the skills' environment (``skills.make_env()``; checked with
                ``skills.check_env``).
            skills: the frozen skills (``dads.load``).
            hold: H_Z, environment steps each chosen skill is held (the paper: 10).
            reward: ``reward(positions (k, 2)) -> float`` of the x-y positions after each of the
                k steps taken, instead of the env's own reward summed.
            deterministic: the policy's mean action instead of a sample.
            discrete_as_box: for discrete skills, a Box(-1, 1, (D,)) action read as its argmax
                (for agents with continuous actions, e.g. SAC) instead of Discrete(D).
        """
        skills.check_env(env)
        self._setup(env, skills_policy(skills, deterministic), skills.skill_dim, skills.discrete,
                    skills.spec.xy_dims, hold, reward, discrete_as_box)  # fmt: skip
        self.skills = skills

    @classmethod
    def from_policy(cls, env: gym.Env, policy: Policy, skill_dim: int, discrete: bool, xy_dims,
                    hold: int = 10,
                    reward: Callable[[np.ndarray], float] | None = None,
                    discrete_as_box: bool = False) -> SkillEnv:  # fmt: skip
        """A SkillEnv over any low-level ``policy`` (``Policy``): e.g. a scripted one in a test."""
        self = cls.__new__(cls)
        self._setup(env, policy, skill_dim, discrete, xy_dims, hold, reward, discrete_as_box)
        self.skills = None
        return self

    def _setup(self, env, policy, skill_dim, discrete, xy_dims, hold, reward, discrete_as_box):
        if int(hold) < 1:
            raise ConfigError(f"hold must be >= 1, got {hold}")
        if len(xy_dims) < 1:
            raise ConfigError("SkillEnv needs the x-y (or x) dims of the environment's observation")
        self.env, self.policy = env, policy
        self.hold, self.skill_dim, self.discrete = int(hold), int(skill_dim), bool(discrete)
        self.xy = np.asarray(xy_dims[:2], int)
        self.reward_fn = reward
        self.observation_space = env.observation_space
        if self.discrete and not discrete_as_box:
            self.action_space = gym.spaces.Discrete(self.skill_dim)
        else:
            self.action_space = gym.spaces.Box(-1.0, 1.0, (self.skill_dim,), np.float32)
        self._obs = None
        self._seed, self._count = 0, 0

    def skill_of(self, action: Any) -> np.ndarray:
        """The skill an action selects: continuous, itself clipped to [-1, 1]; discrete, the
        one-hot of its index (Discrete) or of its argmax (``discrete_as_box``)."""
        if self.discrete:
            index = int(action) if np.ndim(action) == 0 else int(np.argmax(np.asarray(action, np.float32)))
            return np.eye(self.skill_dim, dtype=np.float32)[index]
        return np.clip(np.asarray(action, np.float32), -1.0, 1.0)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.env.reset(seed=None if seed is None else int(seed), options=options)
        self._obs = np.asarray(obs, np.float32)
        self._seed, self._count = int(self.np_random.integers(2**31)), 0
        return obs, info

    def step(self, action):
        if self._obs is None:
            raise ConfigError("call reset() before step()")
        z = self.skill_of(action)
        total, positions, taken = 0.0, [], 0
        term = trunc = False
        obs = self._obs
        for _ in range(self.hold):
            a = self.policy(self._obs, z, self._seed, self._count)
            self._count += 1
            obs, r, term, trunc, _ = self.env.step(to_env_action(a, self.env.action_space))
            self._obs = np.asarray(obs, np.float32)
            positions.append(self._obs[self.xy])
            total += float(r)
            taken += 1
            if term or trunc:
                break
        taken_positions = np.stack(positions)
        if self.reward_fn is not None:
            total = float(self.reward_fn(taken_positions))
        positions += [positions[-1]] * (self.hold - len(positions))
        info = {"positions": np.stack(positions), "skill": z, "env_steps": taken}
        return obs, float(total), bool(term), bool(trunc), info

    def render(self):
        return self.env.render()

    def close(self):
        self.env.close()


class GoalReward(gym.Wrapper):
    """The goal task over a ``SkillEnv``: the observation is the env's without its global
    coordinates, then g - u (u the x-y position); the reward of a step is -sum_t ||g - u_t|| over
    the environment steps it took. The goal is ``goal`` (set it, or ``reset(options={"goal":
    (x, y)})``)."""

    def __init__(self, env: SkillEnv, goal, local_dims):
        super().__init__(env)
        self.goal = np.asarray(goal, np.float32)
        self.local = np.asarray(local_dims, int)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (len(self.local) + 2,), np.float32)

    def observe(self, obs: np.ndarray) -> np.ndarray:
        """The meta-observation: the state without global coordinates, then g - u."""
        obs = np.asarray(obs, np.float32)
        return np.concatenate([obs[self.local], self.goal - obs[self.env.xy]]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if options and "goal" in options:
            self.goal = np.asarray(options["goal"], np.float32)
        obs, info = self.env.reset(seed=seed)
        return self.observe(obs), info

    def step(self, action):
        obs, _, term, trunc, info = self.env.step(action)
        total = 0.0
        for u in info["positions"][: info["env_steps"]]:
            total += -float(np.linalg.norm(self.goal - u))
        return self.observe(obs), total, term, trunc, info
