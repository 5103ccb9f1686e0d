"""Hierarchical control on frozen skills (paper section 6.3, fig. 8 left): a meta-controller,
trained with our SAC by the same trainer loop as DADS, chooses which skill the frozen low-level
policy of a DADS or DIAYN run executes next.

- The meta-environment (``MetaControllerEnv``): its action is a skill z, held for H_Z
  (``hold_steps``, the paper: 10) environment steps on the frozen policy pi(a | s, z) of the
  skills run, executed stochastically as zero-shot planning executes it. Continuous skills:
  z = the meta-action in [-1, 1]^D. Discrete skills: the meta-action is a D-vector in [-1, 1]^D
  and z the one-hot of its argmax (a continuous relaxation that lets the same SAC drive it; the
  paper used PPO with a categorical policy here). Observation: the state without its global
  coordinates, followed by the goal delta g - u. Reward: the task's dense reward summed over the
  H_Z steps, sum_t -||g - u_t||. A meta-episode is one low-level episode (``episode_length``
  environment steps, ``episode_length / H_Z`` decisions); it terminates when the low-level
  environment does.
- Training (``dads.trainer``, ``--algorithm hierarchical``, ``METHOD``): a task-reward method, so no skill
  model is fitted and SAC learns from the stored environment rewards; the run's ``env_steps``
  count low-level environment steps (H_Z per stored transition). ``hierarchical_config`` holds
  the paper's settings: hidden (128, 128), learning rates 3e-4.
- Evaluation (every ``eval_every`` iterations and at the end): ``EVAL_EPISODES`` episodes to the
  goal with the meta-controller's mean action, Delta / success / final distance as
  ``dads evaluate`` measures them (``dads.tasks.navigation_metrics`` over the episode's
  environment steps), logged as ``eval_delta``, ``eval_success``, ``eval_final_distance``.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from dads.config import ConfigError, TrainConfig
from dads.envs import EnvSpec, env_factory, require_xy
from dads.method import Method
from dads.methods.configs import HierarchicalConfig
from dads.metrics import HIERARCHICAL_COLUMNS
from dads.plots import plot_navigation
from dads.run_files import load_config_file
from dads.runs import Models, load_run
from dads.sac import act, sac_for
from dads.skill_env import GoalReward, SkillEnv, skills_policy
from dads.skill_set import Skills
from dads.skills import SkillPrior
from dads.tasks import REACH_RADIUS, eval_navigation, navigation_metrics, parse_goal

EVAL_EPISODES = 3
"""Evaluation episodes per evaluation (seeds of the low-level policy's sampling and resets)."""

DEFAULTS: dict[str, Any] = dict(
    hidden=128, actor_lr=3e-4, critic_lr=3e-4, alpha_lr=3e-4, gamma=0.99, tau=0.005,
    reward_scale=1.0, target_entropy_scale=0.5, num_envs=4, on_policy=False, hold_steps=10,
    agent_steps=16, batch_size=256, buffer_size=100_000, checkpoint_every=50, eval_every=5,
)  # fmt: skip
"""The meta-controller's settings. From the paper's appendix: SAC, hidden (128, 128), learning
rate 3e-4, H_Z = 10. Ours (the paper gives none): reward scale 1 (the summed task reward as it
is), 16 SAC updates per iteration, a replay holding the whole run."""

PER_ENV = {
    # env: (collect_steps, initial_collect_steps, episode_length or None for the skills run's)
    "point-mass": (200, 1000, 100),  # 100 steps, as the demo plans: goals 6-9 m away at 0.2 m/step
    "ant": (400, 4000, None),
}


def hierarchical_config(skills_run: str | Path, goal: str, **overrides: Any) -> TrainConfig:
    """The TrainConfig of a meta-controller on the skills of ``skills_run`` for ``goal`` 'x,y':
    the environment, its episode length and skill space are the skills run's, the rest
    ``DEFAULTS`` (then ``overrides``). Raises ConfigError (one line) for an unusable run."""
    low = _skills_config(str(skills_run))
    collect, initial, length = PER_ENV.get(low.env, (400, 4000, None))
    values = {**DEFAULTS, "algorithm": "hierarchical", "skills_run": str(skills_run), "goal": goal,
              "env": low.env, "episode_length": length or low.episode_length, "global_dims": low.global_dims,
              "xy_dims": low.xy_dims, "arena_size": low.arena_size, "skill_type": low.skill_type,
              "skill_dim": low.skill_dim, "collect_steps": collect, "initial_collect_steps": initial,
              **overrides}  # fmt: skip
    return TrainConfig.from_dict(values)


def _skills_config(skills_run: str) -> TrainConfig:
    path = Path(skills_run) / "config.json"
    if not path.is_file():
        raise ConfigError(f"--skills-run {skills_run}: not a dads run directory (no config.json)")
    low = load_config_file(path)
    if low.algorithm == "hierarchical":
        raise ConfigError(f"--skills-run {skills_run} is a meta-controller run; give a DADS or DIAYN run")
    return low


@lru_cache(maxsize=8)
def _frozen_policy(skills_run: str, mtime: float):
    """(act(obs, z, seed, count) -> action in [-1, 1], the skills run) for one observation: the
    skills' policy of ``dads.skill_env.skills_policy`` (the sampling key is fold_in(PRNGKey(seed),
    count), so an episode is reproducible)."""
    del mtime  # the cache key: a run trained further is loaded again
    run = load_run(skills_run)
    return skills_policy(Skills(run, Path(skills_run))), run


def frozen_policy(skills_run: str | Path):
    """The skills run's low-level policy (see ``_frozen_policy``), loaded once per process."""
    path = Path(skills_run)
    marker = path / "model.npz" if (path / "model.npz").is_file() else path / "checkpoints"
    return _frozen_policy(str(path), marker.stat().st_mtime if marker.exists() else 0.0)


def MetaControllerEnv(low_env: gym.Env, act, local_dims, xy_dims, goal, hold: int, skill_dim: int,
                      discrete: bool) -> GoalReward:  # noqa: N802 - the meta-environment's name
    """The meta-controller's MDP over a low-level env and a frozen skill policy (module docstring):
    ``GoalReward(SkillEnv(...))``, the skills-as-actions env with the goal task on top.

    ``act(obs, z, seed, count)`` is the low-level policy's action in [-1, 1] for one
    observation; ``info['positions']`` of a step holds the (hold, 2) x-y positions after each of
    its environment steps (the last one repeated if the episode ended inside the hold). Discrete
    skills are chosen by the argmax of a Box action (SAC acts in a box)."""
    skill_env = SkillEnv.from_policy(low_env, act, skill_dim, discrete, xy_dims, hold, discrete_as_box=True)
    return GoalReward(skill_env, goal, local_dims)


def make_meta_env(cfg: TrainConfig, num_envs: int | None = None,
                  render_mode: str | None = None) -> tuple[SyncVectorEnv, EnvSpec]:  # fmt: skip
    """``make_env`` for ``--algorithm hierarchical``: a lockstep vector env of meta-environments
    on the skills run's frozen policy, and its EnvSpec (no global dims: the meta-observation
    already holds the goal delta in their place)."""
    low_cfg = _skills_config(cfg.method.skills_run)
    if low_cfg.env != cfg.env:
        raise ConfigError(f"--env {cfg.env!r} differs from the skills run's {low_cfg.env!r}")
    if (low_cfg.skill_type, low_cfg.skill_dim) != (cfg.skill_type, cfg.skill_dim):
        raise ConfigError("--skill-type/--skill-dim must be the skills run's "
                          f"({low_cfg.skill_type}, {low_cfg.skill_dim})")  # fmt: skip
    act, run = frozen_policy(cfg.method.skills_run)
    spec = run.models.spec
    require_xy(spec, spec.name)
    factory, _, _ = env_factory(replace(low_cfg, episode_length=cfg.episode_length), render_mode)
    goal = parse_goal(cfg.method.goal)

    def make():
        return MetaControllerEnv(factory(), act, spec.local_dims, spec.xy_dims, goal, cfg.method.hold_steps,
                                 cfg.skill_dim, low_cfg.skill_type == "discrete")  # fmt: skip

    n = cfg.num_envs if num_envs is None else num_envs
    venv = SyncVectorEnv([make for _ in range(n)], autoreset_mode=AutoresetMode.SAME_STEP)
    meta_spec = EnvSpec(f"meta:{spec.name}", len(spec.local_dims) + 2, cfg.skill_dim, (), ())
    return venv, meta_spec


def step_positions(info: dict, done: np.ndarray, hold: int) -> np.ndarray:
    """The (n, hold, 2) positions of a vector step of meta-environments: an env that finished
    its episode was reset in the same step, so its positions are in ``final_info``."""
    pos = np.zeros((len(done), hold, 2), np.float32)
    if "positions" in info:
        live = info["_positions"]
        pos[live] = info["positions"][live]
    if done.any():
        final = info["final_info"]
        pos[done] = final["positions"][done]
    return pos


def evaluate_controller(sac, actor, venv: SyncVectorEnv, cfg: TrainConfig, key: jax.Array,
                        seed: int = 0) -> tuple[dict[str, float], np.ndarray]:  # fmt: skip
    """One episode per env of ``venv`` (meta-environments) with the meta-controller's mean
    action. Returns the mean navigation metrics (``eval_delta``, ``eval_success``,
    ``eval_final_distance``) and the x-y positions (episode_length + 1, n, 2), u_0 first."""
    goal = np.asarray(parse_goal(cfg.method.goal), np.float32)
    obs, _ = venv.reset(seed=seed)
    n = venv.num_envs
    positions = [(goal - obs[:, -2:])[None]]  # u_0, from the observed goal delta g - u
    live = np.ones(n, bool)
    decisions = cfg.episode_length // cfg.method.hold_steps
    for k in jax.random.split(key, decisions):
        a, _ = act(sac, actor, jnp.asarray(obs), jnp.zeros((n, 0)), k, deterministic=True)
        obs, _, term, trunc, info = venv.step(np.asarray(a))
        pos = step_positions(info, term | trunc, cfg.method.hold_steps)
        pos[~live] = positions[-1][-1][~live][:, None]  # ended episodes hold their last position
        positions.append(pos.transpose(1, 0, 2))
        live &= ~(term | trunc)
    traj = np.concatenate(positions)
    metrics = [navigation_metrics(traj[1:, i], goal, REACH_RADIUS) for i in range(n)]
    return eval_navigation(metrics), traj


def validate(cfg: TrainConfig) -> None:
    own = cfg.method
    if not own.skills_run:
        raise ConfigError("a hierarchical run needs --skills-run (a DADS or DIAYN run directory)")
    if own.hold_steps < 1:
        raise ConfigError(f"--hold-steps must be >= 1, got {own.hold_steps}")
    if cfg.episode_length % own.hold_steps:
        raise ConfigError(f"--episode-length ({cfg.episode_length}) must be a multiple of "
                          f"--hold-steps ({own.hold_steps})")  # fmt: skip
    try:
        parse_goal(own.goal)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def build_models(cfg: TrainConfig, spec: EnvSpec) -> Models:
    """SAC on the meta-observation (no skill input), no skill model."""
    return Models(cfg, spec, SkillPrior("continuous", 0), replace(sac_for(cfg, spec), skill_dim=0), None,
                  None, WHY_NOT)  # fmt: skip


def make_evaluator(models: Models, run_dir: Path, stack):
    """``EVAL_EPISODES`` episodes to the goal with the meta-controller's mean action."""
    cfg, sac = models.cfg, models.sac
    venv, _ = make_meta_env(cfg, num_envs=EVAL_EPISODES)
    stack.callback(venv.close)
    goals = np.repeat([parse_goal(cfg.method.goal)], EVAL_EPISODES, 0)

    def evaluate(name: str, sac_state, skill_state, key: jax.Array, env_steps: int) -> dict[str, float]:
        q, positions = evaluate_controller(sac, sac_state.actor, venv, cfg, key, cfg.seed + 12345)
        plot_navigation(positions, goals, run_dir / "plots" / f"navigation_{name}.png",
                        f"meta-controller, {env_steps} steps, Delta={q['eval_delta']:.2f}", REACH_RADIUS)
        return q

    return evaluate


WHY_NOT = ("a hierarchical run: a meta-controller for one goal, with no skill dynamics to plan with (see "
           "its metrics.csv eval_delta, or dads analyze --figure hierarchical)")  # fmt: skip

def defaults(env: str, values: dict[str, Any]) -> TrainConfig:
    """``hierarchical_config`` from field values (the env is the skills run's)."""
    del env
    if not values.get("skills_run") or not values.get("goal"):
        raise ConfigError("a meta-controller run needs skills_run=RUN and goal=X,Y (dads sweep: --set "
                          "skills_run=RUN --set goal=X,Y)")  # fmt: skip
    return hierarchical_config(values.pop("skills_run"), values.pop("goal"), **values)


METHOD = Method(
    name="hierarchical",
    defaults=defaults,
    build_models=build_models,
    make_env=make_meta_env,
    make_evaluator=make_evaluator,
    columns=tuple(HIERARCHICAL_COLUMNS),
    navigator=WHY_NOT,
    validate=validate,
    steps_per_transition=lambda cfg: cfg.method.hold_steps,
    progress=lambda row: {"r": f"{row['task_reward']:.1f}", "alpha": f"{row['alpha']:.3f}"},
    summary=lambda cfg, models, row: {"goal": list(parse_goal(cfg.method.goal)),
                                      "skills_run": cfg.method.skills_run},
    trained_by="a meta-controller is trained with `dads hierarchical --run SKILLS_RUN --goal X,Y`",
    no_skills="a meta-controller run; analyze it with --figure hierarchical --compare RUN ...",
    flat_metric="eval_delta",
    command="hierarchical",
    config=HierarchicalConfig,
)
