"""Goal-conditioned RL (paper section 6.4, fig. 8 right): our SAC on the task, told the goal.

- The environment (``GoalConditionedEnv``): at the start of every episode a goal g is drawn from
  Uniform[-goal_range, goal_range]^2 (the paper: [-10, 10]^2); the observation is the state
  without its global coordinates followed by the position delta u - g; the reward after a step
  is dense -||g - u|| or sparse 1[||u - g|| <= 1.5] (``--goal-reward``). An episode lasts
  ``episode_length`` steps (reaching the goal does not end it). Evaluation fixes the goals
  (``goals=``), one per environment.
- Training (``dads.trainer``, ``--algorithm gcrl``): a task-reward method like the
  meta-controller, so no skill model is fitted and SAC learns from the stored environment
  rewards; the skill input of the policy is empty (the goal is in the observation).
- Evaluation (every ``eval_every`` iterations and at the end): one episode to each of the paper's
  six goals scaled into the training box (x ``goal_range / 10``) with the policy's mean action:
  ``eval_delta``, ``eval_success``, ``eval_final_distance``. ``dads evaluate --run GCRL_RUN
  --protocol distance-sweep`` measures it as every other method (``navigate``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from dads.config import ConfigError, TrainConfig
from dads.envs import EnvSpec, env_factory, env_spec, require_xy, to_env_action
from dads.method import Method
from dads.methods.configs import GCRLConfig
from dads.metrics import HIERARCHICAL_COLUMNS
from dads.plots import plot_navigation
from dads.protocols import PAPER_GOALS
from dads.runs import LoadedRun, Models
from dads.sac import act, sac_for
from dads.skills import SkillPrior
from dads.tasks import REACH_RADIUS, eval_navigation, navigation_metrics
from dads.zero_shot import NavigationResult, no_random_skills, record_episodes

DEFAULTS: dict[str, Any] = dict(
    algorithm="gcrl", actor_lr=3e-4, critic_lr=3e-4, alpha_lr=3e-4, gamma=0.99, tau=0.005,
    reward_scale=1.0, target_entropy_scale=0.5, on_policy=False, batch_size=256, goal_range=10.0,
    checkpoint_every=50, eval_every=10,
)  # fmt: skip
"""GCRL's SAC settings: the paper gives SAC and nothing else, so learning rates, tau and target
entropy are DADS's; reward scale 1 (the task reward as it is); off-policy with a replay holding
the whole run."""

PER_ENV = {
    # env: hidden, episode_length, num_envs, collect_steps, initial_collect_steps, agent_steps, buffer
    "point-mass": dict(hidden=128, episode_length=100, num_envs=4, collect_steps=400,
                       initial_collect_steps=2000, agent_steps=64, buffer_size=200_000),
    "ant": dict(hidden=512, episode_length=200, num_envs=5, collect_steps=1000,
                initial_collect_steps=10_000, agent_steps=128, buffer_size=1_000_000),
}  # fmt: skip


def gcrl_config(env: str, reward: str = "dense", **overrides: Any) -> TrainConfig:
    """The TrainConfig of a goal-conditioned SAC run on ``env`` with ``reward`` dense|sparse."""
    if env not in PER_ENV:
        raise ConfigError(f"dads gcrl supports --env {' or '.join(PER_ENV)}, got {env!r}")
    values = {**DEFAULTS, **PER_ENV[env], "env": env, "goal_reward": reward, **overrides}
    return TrainConfig.from_dict(values)


class GoalConditionedEnv(gym.Wrapper):
    """A low-level env with a goal per episode, observation [s_local, u - g] and the task reward
    (module docstring). ``goal`` fixes the goal of every episode; else it is drawn from the
    wrapper's generator (seeded by ``reset(seed=...)``). ``info['goal']`` and ``info['xy']``
    hold the episode's goal and the position after the step."""

    def __init__(self, env: gym.Env, local_dims, xy_dims, goal_range: float, sparse: bool,
                 goal: np.ndarray | None = None):  # fmt: skip
        super().__init__(env)
        self.local, self.xy = np.asarray(local_dims, int), np.asarray(xy_dims[:2], int)
        self.goal_range, self.sparse = float(goal_range), bool(sparse)
        self.fixed = None if goal is None else np.asarray(goal, np.float32)
        self.goal = np.zeros(2, np.float32)
        n_obs = len(self.local) + 2
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n_obs,), np.float32)
        self._rng = np.random.default_rng()

    def observe(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        return np.concatenate([obs[self.local], obs[self.xy] - self.goal]).astype(np.float32)

    def reward(self, u: np.ndarray) -> float:
        d = float(np.linalg.norm(self.goal - u))
        return float(d <= REACH_RADIUS) if self.sparse else -d

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed + 7919)
        obs, info = self.env.reset(seed=seed, options=options)
        r = self.goal_range
        self.goal = self.fixed if self.fixed is not None else self._rng.uniform(-r, r, 2).astype(np.float32)
        obs = np.asarray(obs, np.float32)
        return self.observe(obs), {**info, "goal": self.goal.copy(), "xy": obs[self.xy]}

    def step(self, action):
        obs, _, term, trunc, info = self.env.step(action)
        obs = np.asarray(obs, np.float32)
        u = obs[self.xy]
        info = {**info, "goal": self.goal.copy(), "xy": u}
        return self.observe(obs), np.float32(self.reward(u)), term, trunc, info


def make_gcrl_env(cfg: TrainConfig, num_envs: int | None = None, render_mode: str | None = None,
                  goals: np.ndarray | None = None) -> tuple[SyncVectorEnv, EnvSpec]:  # fmt: skip
    """``make_env`` for ``--algorithm gcrl``: a lockstep vector env of goal-conditioned envs and
    its EnvSpec (no global dims: u - g takes their place). ``goals`` (n, 2): one fixed goal per
    env (evaluation); None: drawn per episode."""
    factory, gdims, xdims = env_factory(cfg, render_mode)
    n = len(goals) if goals is not None else cfg.num_envs if num_envs is None else num_envs
    low = [factory()]  # the first low env gives the dims (checked) and is the first member
    try:
        low_spec = env_spec(cfg, low[0].observation_space, low[0].action_space, gdims, xdims)
        require_xy(low_spec, cfg.env)
    except ConfigError:
        low[0].close()
        raise
    sparse = cfg.method.goal_reward == "sparse"

    def make(i):
        goal = None if goals is None else goals[i]
        return lambda: GoalConditionedEnv(low.pop() if i == 0 else factory(), low_spec.local_dims,
                                          low_spec.xy_dims, cfg.method.goal_range, sparse, goal)  # fmt: skip

    venv = SyncVectorEnv([make(i) for i in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    spec = EnvSpec(f"gcrl:{cfg.env}", len(low_spec.local_dims) + 2, low_spec.act_dim, (), ())
    return venv, spec


def eval_goals(cfg: TrainConfig) -> np.ndarray:
    """The training-time evaluation goals: the paper's six, scaled into the training box."""
    return (PAPER_GOALS * cfg.method.goal_range / 10.0).astype(np.float32)


def navigate_policy(sac, actor, cfg: TrainConfig, goals: np.ndarray, steps: int, seed: int = 0,
                    deterministic: bool = True, frames: list | None = None):  # fmt: skip
    """One episode of ``steps`` steps to each goal (n, 2) with the goal-conditioned policy
    (its mean action by default). Returns (positions (steps+1, n, 2) with u_0 first, metrics);
    ``frames``, when a list, receives the first goal's RGB frames."""
    goals = np.asarray(goals, np.float32).reshape(-1, 2)
    render = "rgb_array" if frames is not None else None
    venv, _ = make_gcrl_env(replace(cfg, episode_length=steps), render_mode=render, goals=goals)
    n = len(goals)
    keys = jax.random.split(jax.random.PRNGKey(seed), steps)

    def step_action(t, obs):
        a, _ = act(sac, actor, jnp.asarray(obs), jnp.zeros((n, 0)), keys[t], deterministic=deterministic)
        return to_env_action(np.asarray(a), venv.single_action_space)

    def positions_of(nxt, done, info):
        pos = info["xy"].copy()
        if done.any():
            pos[done] = info["final_info"]["xy"][done]
        return pos

    try:
        obs, info = venv.reset(seed=seed)
        traj, recorded = record_episodes(venv, obs, np.asarray(info["xy"], np.float32), step_action, steps,
                                         positions_of, frames is not None, goals[0])  # fmt: skip
        if frames is not None:
            frames.extend(recorded)
    finally:
        venv.close()
    return traj, [navigation_metrics(traj[1:, i], goals[i], REACH_RADIUS) for i in range(n)]


def navigate(run: LoadedRun, goals: np.ndarray, steps: int = 200, seed: int = 0, render: bool = False,
             random_skills: bool = False, **ignored) -> NavigationResult:  # fmt: skip
    """``Method.navigator`` of GCRL: its policy (mean action), told each goal; the planner's
    options (``sparse``, ``planner``, ...) do not apply to a policy trained for its own reward."""
    del ignored
    no_random_skills(run, random_skills)
    frames: list | None = [] if render else None
    goals = np.asarray(goals, np.float32).reshape(-1, 2)
    traj, metrics = navigate_policy(run.models.sac, run.sac_state.actor, run.models.cfg, goals, steps, seed,
                                    frames=frames)  # fmt: skip
    return NavigationResult(goals, traj, np.zeros((0, len(goals), 0)), metrics, frames or None)


def evaluate_policy(sac, actor, cfg: TrainConfig, seed: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """The training-time evaluation: mean ``eval_delta``/``eval_success``/``eval_final_distance``
    over ``eval_goals``, the positions and the goals."""
    goals = eval_goals(cfg)
    traj, metrics = navigate_policy(sac, actor, cfg, goals, cfg.episode_length, seed)
    return eval_navigation(metrics), traj, goals



def build_models(cfg: TrainConfig, spec: EnvSpec) -> Models:
    """SAC on the goal-conditioned observation (no skill input), no skill model."""
    why = "a goal-conditioned RL run: a policy told the goal, with no skill dynamics"
    return Models(cfg, spec, SkillPrior("continuous", 0), replace(sac_for(cfg, spec), skill_dim=0), None,
                  None, why)  # fmt: skip


def make_evaluator(models: Models, run_dir, stack):
    """One episode to each of ``eval_goals`` with the policy's mean action (envs made per call)."""
    del stack
    cfg, sac = models.cfg, models.sac

    def evaluate(name: str, sac_state, skill_state, key, env_steps: int) -> dict[str, float]:
        q, positions, goals = evaluate_policy(sac, sac_state.actor, cfg, cfg.seed + 12345)
        plot_navigation(positions, goals, run_dir / "plots" / f"navigation_{name}.png",
                        f"GCRL {cfg.method.goal_reward}, {env_steps} steps, Delta={q['eval_delta']:.2f}",
                        REACH_RADIUS)  # fmt: skip
        return q

    return evaluate


METHOD = Method(
    name="gcrl",
    defaults=lambda env, values: gcrl_config(env, values.pop("goal_reward", "dense"), **values),
    build_models=build_models,
    make_env=make_gcrl_env,
    make_evaluator=make_evaluator,
    columns=tuple(HIERARCHICAL_COLUMNS),
    navigator=navigate,
    progress=lambda row: {"r": f"{row['task_reward']:.1f}", "alpha": f"{row['alpha']:.3f}"},
    summary=lambda cfg, models, row: {"goal_reward": cfg.method.goal_reward,
                                      "goal_range": cfg.method.goal_range},
    trained_by="goal-conditioned RL is trained with `dads gcrl --reward dense|sparse`",
    no_skills="a GCRL run, with no skills to analyze; measure it with dads evaluate",
    acts_by="policy",
    own_reward=lambda cfg: cfg.method.goal_reward,
    flat_metric="eval_delta",
    command="gcrl",
    config=GCRLConfig,
)
