"""Zero-shot planning in skill space, one environment step at a time, in your own loop.

``SkillPlanner`` is the paper's planner (spec section 6; ``dads.planning``): every H_Z steps it
refines a plan of H_P skills with MPPI on the skill dynamics' predictions (discrete skills: the
enumeration planner), executes the plan's first skill with the skill policy for H_Z steps, then
shifts the plan (receding horizon). ``act(obs)`` returns one environment action per call::

    skills = dads.load("ant-xy")
    env = skills.make_env()
    planner = dads.SkillPlanner(skills, goal=(10, 10))
    obs, _ = env.reset(seed=0)
    planner.reset(obs)
    for _ in range(200):
        obs, reward, terminated, truncated, info = env.step(planner.act(obs))

It plans for several goals in lockstep when ``reset`` gets a batch of observations (n, obs_dim)
and ``goal`` is (n, 2): one jitted call plans for all of them (``dads plan`` and ``dads
evaluate`` run their episodes so, through ``dads.zero_shot.navigate``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from dads.config import ConfigError
from dads.envs import require_xy
from dads.evaluation import env_policy
from dads.planning import DENSE, SPARSE, MPPIConfig, enumerate_plan, mppi, shift_plan
from dads.skill_set import Skills
from dads.tasks import goal_task


def planner_defaults(sparse: bool) -> MPPIConfig:
    """The paper's planner settings for dense (H_P 1, H_Z 10, K 50, R 10) or sparse rewards (H_P 4,
    H_Z 25, K 200, R 10, smoothing 0.9)."""
    return SPARSE if sparse else DENSE


def dynamics_predictor(run) -> Callable[[jax.Array, jax.Array], jax.Array]:
    """predict(obs, z) -> next obs for a loaded run (``dads.runs.LoadedRun``): the deterministic
    skill-dynamics step on the dynamics target dims; other dims are held (under the faithful x-y
    prior nothing else is needed)."""
    dyn, state = run.models.dynamics, run.skill_state
    target = jnp.asarray(dyn.target_dims, int)

    def predict(obs, z):
        return obs.at[..., target].set(dyn.predict(state, obs, z))

    return predict


class SkillPlanner:
    """MPPI in skill space towards a goal or for a reward (module docstring)."""

    def __init__(self, skills: Skills, goal: Any = None,
                 reward: Callable[[jax.Array], jax.Array] | None = None,
                 sparse: bool = False, seed: int = 0, deterministic: bool = False,
                 sparse_reward: str = "released", random_skills: bool = False,
                 planner: MPPIConfig | None = None, action_space: gym.spaces.Box | None = None,
                 make_task: Callable[[jax.Array], Callable] | None = None,
                 **mppi_options: Any):  # fmt: skip
        """
        Args:
            skills: the skills to plan with (``dads.load``); they need skill dynamics (DADS).
            goal: the goal (x, y), or one per environment (n, 2) to plan for a batch.
            reward: instead of a goal, ``reward(obs (..., obs_dim)) -> (...)``, a JAX-traceable
                reward of predicted observations (e.g. ``lambda o: o[..., 0]`` to run along +x).
            sparse: plan for the sparse goal reward with the paper's sparse planner settings.
            seed: the planner's and the policy's randomness (the same seed, the same episode).
            deterministic: act with the policy's mean instead of sampling (``dads plan``'s default
                samples, as the released code evaluates).
            sparse_reward: the sparse reward: 'released' 5 * 1[d < 2] or 'unit' 1[d <= 1.5].
            random_skills: the baseline: a skill drawn from the prior at each decision.
            planner: the MPPI settings (default: the paper's for ``sparse``).
            action_space: the env's action box (default: that of ``skills.make_env()``).
            make_task: ``make_task(goal) -> reward``, a task per goal (overrides goal rewards).
            **mppi_options: fields of ``dads.planning.MPPIConfig`` over ``planner``, e.g.
                ``candidates=100``, ``horizon_slots=2``.
        """
        if goal is None and reward is None and make_task is None:
            raise ConfigError("SkillPlanner needs a goal=(x, y) or a reward=callable")
        if goal is not None and reward is not None:
            raise ConfigError("SkillPlanner takes a goal or a reward, not both")
        self.skills = skills
        spec, self.prior = skills.spec, skills.prior
        skills.dynamics  # noqa: B018 - skills with no skill dynamics fail here, in one line
        cfg = planner or planner_defaults(sparse)
        unknown = set(mppi_options) - set(MPPIConfig.__dataclass_fields__)
        if unknown:
            raise ConfigError(f"unknown planner option(s) {sorted(unknown)}; they are "
                              f"{', '.join(MPPIConfig.__dataclass_fields__)}")  # fmt: skip
        self.config = replace(cfg, **mppi_options).validate()
        if reward is not None:
            def make_task(g):
                return reward
        elif make_task is None:
            require_xy(spec, spec.name)

            def make_task(g):
                return goal_task(g, spec.xy_dims, sparse, sparse_reward)
        goal_arr = np.zeros(2, np.float32) if goal is None else np.asarray(goal, np.float32)
        if goal_arr.shape[-1:] != (2,) or goal_arr.ndim > 2 or not np.isfinite(goal_arr).all():
            raise ConfigError(f"goal must be finite (x, y) or (n, 2), got shape {goal_arr.shape}")
        self._goals, self.seed, self.random_skills = goal_arr, int(seed), bool(random_skills)
        self._decide = self._decider(make_task)
        bounds = action_space if action_space is not None else gym.spaces.Box(*skills._action_bounds)
        run = skills.run
        self._policy = env_policy(run.models.sac, run.sac_state.actor, spec, bounds, deterministic)
        self._t, self._batched, self._chosen = 0, False, None
        self._mean = self._key = None
        self._step_keys: jax.Array | None = None

    def _decider(self, make_task):
        cfg, prior, dyn = self.config, self.prior, self.skills.dynamics
        predict = dynamics_predictor(self.skills.run)
        state_free = len(dyn.input_dims) == 0  # the faithful x-y prior: q(delta | z)
        if self.random_skills:
            def decide(key, mean, obs, goal):
                return prior.sample(key, mean.shape[:1])
        elif prior.discrete:
            def decide(key, mean, obs, goal):
                return enumerate_plan(prior.all_skills(), obs, predict, make_task(goal), cfg, state_free)
        else:
            def decide(key, mean, obs, goal):
                return mppi(key, mean, obs, predict, make_task(goal), cfg, state_free)[0]

        return jax.jit(jax.vmap(decide))

    # ---- the loop ----------------------------------------------------------------------------
    def reset(self, obs: Any) -> None:
        """Start an episode from observation ``obs`` (obs_dim,), or a batch (n, obs_dim) with one
        goal per row (``goal`` (n, 2), or one goal for all). The plan starts random (Uniform(-1, 1)),
        the keys from ``seed``: the same seed gives the same episode."""
        obs = np.asarray(obs, np.float32)
        if obs.shape[-1:] != (self.skills.spec.obs_dim,) or obs.ndim > 2:
            raise ConfigError(self.skills._shape_error(obs.shape[-1] if obs.ndim else 0))
        self._batched = obs.ndim == 2
        n = len(obs) if self._batched else 1
        goals = self._goals.reshape(-1, 2)
        if len(goals) not in (1, n):
            raise ConfigError(f"{len(goals)} goals for {n} observations")
        self._goal_rows = jnp.asarray(np.broadcast_to(goals, (n, 2)))
        self._n = n
        key = jax.random.PRNGKey(self.seed)
        self._key, k0 = jax.random.split(key)
        shape = (n, self.config.horizon_slots, self.prior.dim)
        self._mean = jax.random.uniform(k0, shape, minval=-1, maxval=1)
        self._t, self._chosen, self._plan = 0, None, None

    def act(self, obs: Any) -> np.ndarray:
        """One environment action for ``obs`` (a batch: one per row). Every H_Z calls it plans
        anew; in between it holds the current skill.

        Args:
            obs: the current observation, as given to ``reset`` (then one per call).
        Returns:
            The action in the env's units, (act_dim,) or (n, act_dim).
        """
        if self._mean is None:
            raise ConfigError("call SkillPlanner.reset(obs) before act(obs)")
        obs_b = np.asarray(obs, np.float32)
        obs_b = obs_b if self._batched else obs_b[None]
        steps = self.config.skill_steps
        if self._t % steps == 0:  # a decision: plan for every row, hold its first skill
            self._key, k_plan, k_shift, k_act = jax.random.split(self._key, 4)
            keys = jax.random.split(k_plan, self._n)
            plan = self._decide(keys, self._mean, jnp.asarray(obs_b), self._goal_rows)
            self._plan = np.asarray(plan)
            self._chosen = np.asarray(plan[:, 0])
            self._mean = jax.vmap(shift_plan)(plan, jax.random.split(k_shift, self._n))
            self._step_keys = jax.random.split(k_act, steps)
        action = np.asarray(self._policy(obs_b, self._chosen, self._step_keys[self._t % steps]))
        self._t += 1
        return action if self._batched else action[0]

    # ---- read-only state ---------------------------------------------------------------------
    @property
    def skill(self) -> np.ndarray | None:
        """The skill being executed, (D,) or (n, D); None before the first ``act``."""
        if self._chosen is None:
            return None
        return self._chosen.copy() if self._batched else self._chosen[0].copy()

    @property
    def plan(self) -> np.ndarray | None:
        """The plan of the last decision, (H_P, D) or (n, H_P, D): its first skill is ``skill``."""
        if self._plan is None:
            return None
        return self._plan.copy() if self._batched else self._plan[0].copy()

    @property
    def steps(self) -> int:
        """Environment steps taken since ``reset``."""
        return self._t
