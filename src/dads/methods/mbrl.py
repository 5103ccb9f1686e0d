"""Model-based RL baselines (paper section 6.2, fig. 7): a PETS-style ensemble p(s' | s, a)
(``dads.methods.ensemble``) planned with MPPI over action sequences.

- The planner (``ActionPlanner``): one decision per environment step; MPPI (``planning.
  mppi_refine``, the refinement the skill planner uses) over action sequences of
  ``plan_horizon`` (the paper: 20) actions in [-1, 1]^A, ``plan_candidates`` samples and
  ``plan_refinements`` refinements per decision, fixed sampling variance ``ACTION_SIGMA`` (PETS's
  initial CEM variance for a [-1, 1] box, ((1 - -1) / 4)^2), softmax temperature 10 as the skill
  planner's; candidates are rolled out by trajectory sampling (TS-infinity: candidate k keeps
  member k mod 3) and scored by the task reward summed over the predicted x-y (dense
  -||g - u||; sparse as the skill planner's). Receding horizon: the first action is executed and
  the plan shifted, a zero action appended; a new episode starts from zeros.
- The variants (``--mbrl-variant``), as the paper defines them: ``random`` (rMBRL: data from
  uniformly random actions), ``weak-oracle`` (WO-MBRL: data from the planner navigating to a goal
  drawn every episode from the test distribution, Uniform[-goal_range, goal_range]^2, the paper's
  [-15, 15]^2), ``strong-oracle`` (SO-MBRL: data from the planner navigating to the one ``--goal``,
  tested on it). Every variant starts with ``initial_collect_steps`` random-action steps (an
  untrained model plans nothing useful). The replay's ``skill`` field holds the goal each
  transition was collected for (NaN for random actions).
- Training (``train_mbrl``, the trainer's run directory, checkpoints, replay and resume): each
  iteration collects ``collect_steps`` transitions, refits the normaliser on all the data, then
  ``dynamics_steps`` Adam steps, each member on its own bootstrap batch of ``batch_size``.
- Metrics (``MBRL_COLUMNS``): ``model_nll`` (mean training NLL per normalised delta dimension,
  bound penalty included), ``model_error`` (one-step x-y error of the ensemble mean on the
  iteration's new transitions, measured before it trains on them: a held-out error),
  ``plan_ms`` (wall-clock ms of one planner call during collection, all envs at once; 0 for
  random actions), and every ``eval_every`` iterations ``eval_delta``/``eval_success``/
  ``eval_final_distance`` on ``eval_goals`` (strong-oracle: its goal).
- ``navigate`` runs the planner on any goals for ``dads evaluate`` / ``dads plan``, the same
  protocols and metrics as zero-shot planning on skills.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from dads import run_loop
from dads.collect import Collector
from dads.config import ConfigError, TrainConfig
from dads.envs import EnvSpec, make_env, require_xy, to_env_action
from dads.method import Method
from dads.methods.configs import MBRLConfig
from dads.methods.ensemble import Ensemble, EnsembleState, action_returns, ensemble_for
from dads.planning import MPPIConfig, mppi_refine
from dads.plots import plot_navigation
from dads.protocols import goal_set
from dads.replay import ReplayBuffer
from dads.run_dir import check_finite
from dads.run_loop import Loop, LoopState
from dads.runs import LoadedRun, Models
from dads.skills import SkillPrior
from dads.tasks import REACH_RADIUS, eval_navigation, goal_task, navigation_metrics, parse_goal
from dads.zero_shot import NavigationResult, no_random_skills, record_episodes, xy_reached

ACTION_SIGMA = 0.25
"""Fixed MPPI sampling variance of the actions (std 0.5): PETS's initial CEM variance for [-1, 1]."""
TEMPERATURE = 10.0
"""MPPI softmax temperature on the candidates' returns (the skill planner's gamma)."""
EVAL_GOALS = 4
"""Training-time evaluation goals of the random and weak-oracle variants (``eval_goals``)."""

DEFAULTS: dict[str, Any] = dict(
    algorithm="mbrl", hidden=400, ensemble_size=3, dynamics_lr=1e-3, batch_size=256, on_policy=False,
    plan_horizon=20, plan_candidates=64, plan_refinements=2, checkpoint_every=10,
)  # fmt: skip
"""From the paper's appendix: an ensemble of 3, two hidden layers of 400, planning horizon 20,
MPPI. Ours: Adam 1e-3 (PETS's), 64 candidates and 2 refinements per decision (a decision under
~100 ms on 2 cores, docs/benchmarks.md), bootstrap batches of 256."""

PER_ENV = {
    "point-mass": dict(episode_length=100, num_envs=4, collect_steps=400, initial_collect_steps=1000,
                       dynamics_steps=100, buffer_size=200_000, goal_range=6.0, eval_every=5),
    "ant": dict(episode_length=200, num_envs=5, collect_steps=1000, initial_collect_steps=5000,
                dynamics_steps=200, buffer_size=1_000_000, goal_range=15.0, eval_every=10),
}  # fmt: skip
"""Point-mass goals are 0.4 x the Ant ones (its random-goals test set at ``--scale 0.4``)."""

MBRL_VARIANTS = ("random", "weak-oracle", "strong-oracle")

MBRL_COLUMNS = [
    "iteration", "env_steps", "episodes", "model_nll", "model_error", "plan_ms", "env_steps_per_s",
    "nonfinite_resets", "eval_delta", "eval_success", "eval_final_distance",
]  # fmt: skip


def mbrl_config(env: str, variant: str, goal: str = "", **overrides: Any) -> TrainConfig:
    """The TrainConfig of an MBRL run of ``variant`` on ``env`` (``goal``: strong-oracle's)."""
    if env not in PER_ENV:
        raise ConfigError(f"dads mbrl supports --env {' or '.join(PER_ENV)}, got {env!r}")
    values = {**DEFAULTS, **PER_ENV[env], "env": env, "mbrl_variant": variant, "goal": goal, **overrides}
    return TrainConfig.from_dict(values)


@dataclass(frozen=True)
class GoalPrior:
    """Goals per episode for the collector (in the skill's place): Uniform[-r, r]^2."""

    goal_range: float
    dim: int = 2

    def sample_np(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return rng.uniform(-self.goal_range, self.goal_range, (n, 2)).astype(np.float32)


def planner_config(cfg: TrainConfig) -> MPPIConfig:
    """The MPPI settings of the action planner (horizon slots = actions, each held one step)."""
    own = cfg.method
    return MPPIConfig(horizon_slots=own.plan_horizon, skill_steps=1, candidates=own.plan_candidates,
                      refinements=own.plan_refinements, temperature=TEMPERATURE,
                      sigma=ACTION_SIGMA).validate()  # fmt: skip


def make_decide(ens: Ensemble, cfg: TrainConfig, xy_dims, sparse: bool = False,
                sparse_reward: str = "released"):  # fmt: skip
    """Jitted ``decide(state, keys (n,), means (n, H, A), obs (n, D), goals (n, 2)) -> plans``:
    MPPI for every env at once (vmapped); one compiled function per planner setting and process."""
    return _decide(ens, planner_config(cfg), tuple(xy_dims), sparse, sparse_reward)


@lru_cache(maxsize=16)
def _decide(ens: Ensemble, mcfg: MPPIConfig, xy_dims: tuple[int, ...], sparse: bool, sparse_reward: str):
    def one(state, key, mean, obs, goal):
        reward = goal_task(goal, xy_dims, sparse, sparse_reward)

        def score(plans, k):
            return action_returns(ens, state, plans, obs, reward, k)

        return mppi_refine(key, mean, score, mcfg)[0]

    return jax.jit(jax.vmap(one, in_axes=(None, 0, 0, 0, 0)))


class ActionPlanner:
    """The receding-horizon MPPI policy over ``n`` envs (module docstring). ``__call__(state, obs,
    goals, key) -> (actions in [-1, 1], zeros)`` plans with ensemble ``state``; the collector
    calls ``episodes_done(mask)`` so a new episode starts from a zero plan."""

    def __init__(self, ens: Ensemble, cfg: TrainConfig, xy_dims, n: int, sparse: bool = False,
                 sparse_reward: str = "released"):  # fmt: skip
        self.decide = make_decide(ens, cfg, xy_dims, sparse, sparse_reward)
        self.means = np.zeros((n, cfg.method.plan_horizon, ens.act_dim), np.float32)
        self.calls, self.seconds = 0, 0.0

    def __call__(self, state: EnsembleState, obs: np.ndarray, goals: np.ndarray, key: jax.Array):
        t0 = time.perf_counter()
        keys = jax.random.split(key, len(obs))
        plans = np.asarray(self.decide(state, keys, jnp.asarray(self.means), jnp.asarray(obs),
                                       jnp.asarray(goals)))  # fmt: skip
        self.means = np.concatenate([plans[:, 1:], np.zeros_like(plans[:, :1])], 1)
        self.calls, self.seconds = self.calls + 1, self.seconds + time.perf_counter() - t0
        return plans[:, 0], np.zeros(len(obs), np.float32)

    def episodes_done(self, done: np.ndarray) -> None:
        self.means[done] = 0.0

    def take_ms(self) -> float:
        """Mean wall-clock ms per call since the last take (0 if none)."""
        ms = 1000.0 * self.seconds / self.calls if self.calls else 0.0
        self.calls, self.seconds = 0, 0.0
        return ms


def random_actions(act_dim: int):
    """The rMBRL behaviour policy: actions uniform in [-1, 1]^A, from the collection key."""

    def policy(state, obs, goals, key):
        return np.asarray(jax.random.uniform(key, (len(obs), act_dim), minval=-1.0, maxval=1.0)), \
            np.zeros(len(obs), np.float32)

    return policy


def eval_goals(cfg: TrainConfig) -> np.ndarray:
    """Training-time evaluation goals: strong-oracle's goal; else the first ``EVAL_GOALS`` seeded
    random-goals draws at least 5 m from the start (as fig. 7's), scaled from [-15, 15]^2 to
    [-goal_range, goal_range]^2 (the test distribution)."""
    if cfg.method.mbrl_variant == "strong-oracle":
        return np.asarray([parse_goal(cfg.method.goal)], np.float32)
    goals = goal_set("random-goals", num_random=EVAL_GOALS, min_distance=5.0) * cfg.method.goal_range / 15.0
    return goals.astype(np.float32)


def _fit_phase(ens: Ensemble):
    def fit(state, obs, action, next_obs):
        def step(s, xs):
            return ens.update(s, *xs)

        state, infos = jax.lax.scan(step, state, (obs, action, next_obs))
        return state, jax.tree_util.tree_map(jnp.mean, infos)

    return jax.jit(fit)


def _model_error(ens: Ensemble, state: EnsembleState, obs, action, next_obs, xy) -> float:
    mean, _ = ens.distribution(state, jnp.asarray(obs), jnp.asarray(action))
    pred = jnp.mean(mean, 0)[:, xy]
    return float(jnp.mean(jnp.linalg.norm(pred - jnp.asarray(next_obs)[:, xy], axis=-1)))


def run_episodes(ens: Ensemble, state: EnsembleState, cfg: TrainConfig, xy_dims, goals: np.ndarray,
                 steps: int, seed: int = 0, sparse: bool = False, sparse_reward: str = "released",
                 render: bool = False):  # fmt: skip
    """One planner episode of ``steps`` steps to each goal (n, 2), all in lockstep. Returns
    (positions (steps+1, n, 2) u_0 first, actions (steps, n, A), metrics per goal, frames)."""
    goals = np.asarray(goals, np.float32).reshape(-1, 2)
    n = len(goals)
    venv, _ = make_env(replace(cfg, episode_length=steps), num_envs=n,
                       render_mode="rgb_array" if render else None)  # fmt: skip
    planner = ActionPlanner(ens, cfg, xy_dims, n, sparse, sparse_reward)
    keys = jax.random.split(jax.random.PRNGKey(seed), steps)
    actions: list[np.ndarray] = []

    def step_action(t, obs):
        a, _ = planner(state, obs, goals, keys[t])
        actions.append(a)
        return to_env_action(a, venv.single_action_space)

    try:
        obs, _ = venv.reset(seed=seed)
        traj, frames = record_episodes(venv, obs, obs[:, list(xy_dims[:2])].copy(), step_action, steps,
                                       xy_reached(xy_dims), render, goals[0])  # fmt: skip
    finally:
        venv.close()
    metrics = [navigation_metrics(traj[1:, i], goals[i], REACH_RADIUS) for i in range(n)]
    return traj, np.stack(actions), metrics, frames


def navigate(run: LoadedRun, goals: np.ndarray, sparse: bool = False, steps: int = 200, seed: int = 0,
             sparse_reward: str = "released", render: bool = False, random_skills: bool = False,
             **ignored) -> NavigationResult:  # fmt: skip
    """``Method.navigator`` of MBRL: the action planner on its model (the skill planner's
    ``planner``, ``make_task`` and ``deterministic`` do not apply)."""
    del ignored
    no_random_skills(run, random_skills)
    spec = run.models.spec
    traj, actions, metrics, frames = run_episodes(run.models.skill_model, run.skill_state, run.models.cfg,
                                                  spec.xy_dims, goals, steps, seed, sparse, sparse_reward,
                                                  render)  # fmt: skip
    goals = np.asarray(goals, np.float32).reshape(-1, 2)
    return NavigationResult(goals, traj, actions, metrics, frames or None)


class MBRLLoop:
    """One MBRL iteration (module docstring) as the run loop's ``Loop`` (``dads.run_loop``): collect
    with the variant's behaviour, refit the normaliser, fit the ensemble; the loop state is the
    explicit ``LoopState`` (tree: ``model`` and ``key``)."""

    def __init__(self, cfg: TrainConfig, venv, spec: EnvSpec, run_dir, stack):
        del stack
        self.cfg, self.spec, self.run_dir = cfg, spec, run_dir
        self.models = build_models(cfg, spec)
        self.ens: Ensemble = self.models.skill_model
        n = cfg.num_envs
        goal = np.repeat([parse_goal(cfg.method.goal or "0,0")], n, 0).astype(np.float32)
        self.fixed = {"random": np.full((n, 2), np.nan, np.float32),  # no goal behind random actions
                      "strong-oracle": goal}  # fmt: skip
        self.planner = ActionPlanner(self.ens, cfg, spec.xy_dims, n)
        self.collector = Collector(venv, spec, GoalPrior(cfg.method.goal_range), None, seed=cfg.seed,
                                   fixed_skills=self.fixed["random"], policy=random_actions(spec.act_dim))
        self.buffer = ReplayBuffer(cfg.buffer_size, spec.obs_dim, 2, spec.act_dim)
        self.sample_rng = np.random.default_rng(cfg.seed + 1)
        self.fit = _fit_phase(self.ens)
        self.goals = eval_goals(cfg)

    def loop(self) -> Loop:
        """MBRL's part of the run loop."""
        return Loop(self.models, MBRL_COLUMNS, self.iterate, self.evaluate, self.summary,
                    {"collector": self.collector.rng, "sample": self.sample_rng}, initial=self.initial,
                    started=self.started, buffer=self.buffer)  # fmt: skip

    def _collect(self, state: LoopState, per_env: int, key: jax.Array):
        traj = self.collector.collect(state.tree["model"], per_env, key)
        return state.collected(len(traj.obs), traj.episodes), traj

    def initial(self, state: LoopState) -> LoopState:
        """``initial_collect_steps`` random-action steps (an untrained model plans nothing useful)."""
        if self.cfg.initial_collect_steps <= 0:
            return state
        key, k = jax.random.split(state.tree["key"])
        state, traj = self._collect(replace(state, tree={**state.tree, "key": key}),
                                    -(-self.cfg.initial_collect_steps // self.cfg.num_envs), k)  # fmt: skip
        self.buffer.add(**traj.as_dict())
        return state

    def started(self) -> None:
        """The variant's goals and behaviour from here on."""
        variant = self.cfg.method.mbrl_variant
        self.collector.policy = random_actions(self.spec.act_dim) if variant == "random" else self.planner
        self.collector.fixed_skills = self.fixed.get(variant)
        self.collector.reset()

    def iterate(self, state: LoopState) -> tuple[LoopState, dict[str, Any], jax.Array]:
        """Collect, measure the model's error on the new transitions, refit and fit the ensemble."""
        cfg, ens, buffer = self.cfg, self.ens, self.buffer
        key, k_col, k_eval = jax.random.split(state.tree["key"], 3)
        model = state.tree["model"]
        state, traj = self._collect(state, -(-cfg.collect_steps // cfg.num_envs), k_col)
        xy = list(self.spec.xy_dims[:2])
        error = (_model_error(ens, model, traj.obs, traj.action, traj.next_obs, xy) if state.iteration > 0
                 else float("nan"))  # the model has not been fitted before the first iteration
        buffer.add(**traj.as_dict())
        data = buffer.contents()
        model = ens.fit_normaliser(model, data["obs"], data["action"], data["next_obs"])
        idx = self.sample_rng.integers(0, len(buffer), (cfg.dynamics_steps, ens.members, cfg.batch_size))
        model, info = self.fit(model, data["obs"][idx], data["action"][idx], data["next_obs"][idx])
        check_finite(state.iteration + 1, {}, {"model parameters": model.params})
        row = {**{k: float(v) for k, v in info.items()}, "model_error": error,
               "plan_ms": self.planner.take_ms(), "nonfinite_resets": traj.nonfinite_resets}  # fmt: skip
        return replace(state, iteration=state.iteration + 1, tree={"model": model, "key": key}), row, k_eval

    def evaluate(self, state: LoopState, name: str, key: jax.Array) -> dict[str, float]:
        """The planner to the evaluation goals (``eval_goals``; deterministic: ``key`` unused)."""
        del key
        return _evaluate(self.ens, state.tree["model"], self.cfg, self.spec, self.goals, self.run_dir, name,
                         state.env_steps)  # fmt: skip

    def summary(self, row: dict[str, Any]) -> dict[str, Any]:
        """MBRL's fields of summary.json."""
        return {"algorithm": "mbrl", "variant": self.cfg.method.mbrl_variant,
                **{k: row[k] for k in ("model_nll", "model_error", "eval_delta", "eval_success",
                                       "eval_final_distance") if k in row}}  # fmt: skip


def make_mbrl_env(cfg: TrainConfig, num_envs: int | None = None, render_mode: str | None = None):
    """The plain environment, refused in one line without x-y coordinates to navigate with."""
    venv, spec = make_env(cfg, num_envs=num_envs, render_mode=render_mode)
    try:
        require_xy(spec, cfg.env)
    except ConfigError:
        venv.close()
        raise
    return venv, spec


def train_mbrl(cfg: TrainConfig, resume: bool = False, on_row: Callable[[dict], None] | None = None
               ) -> dict[str, Any]:  # fmt: skip
    """Train an MBRL baseline as ``cfg`` says (module docstring); returns the summary also written
    to summary.json. ``resume=True`` continues the run in ``cfg.run_dir``; ``on_row`` as
    ``dads.trainer.train``'s."""
    cfg.validate()

    def build(venv, spec, run_dir, stack):
        return MBRLLoop(cfg, venv, spec, run_dir, stack).loop()

    return run_loop.run(cfg, resume, build, make_mbrl_env, METHOD.command, METHOD.flat_metric, on_row)


def _evaluate(ens, state, cfg, spec, goals, run_dir, name, env_steps) -> dict[str, float]:
    traj, _, metrics, _ = run_episodes(ens, state, cfg, spec.xy_dims, goals, cfg.episode_length,
                                       cfg.seed + 12345)  # fmt: skip
    out = eval_navigation(metrics)
    title = f"MBRL {cfg.method.mbrl_variant}, {env_steps} steps, Delta={out['eval_delta']:.2f}"
    plot_navigation(traj, goals, run_dir / "plots" / f"navigation_{name}.png", title, REACH_RADIUS)
    return out


def validate(cfg: TrainConfig) -> None:
    own = cfg.method
    if own.mbrl_variant not in MBRL_VARIANTS:
        raise ConfigError(f"--variant must be one of {', '.join(MBRL_VARIANTS)}, "
                          f"got {own.mbrl_variant!r}")  # fmt: skip
    if (own.mbrl_variant == "strong-oracle") != bool(own.goal):
        raise ConfigError("--goal X,Y is required by --variant strong-oracle and only by it "
                          "(the others train without a fixed goal)")  # fmt: skip
    if own.goal:
        try:
            parse_goal(own.goal)
        except ValueError as e:
            raise ConfigError(str(e)) from None
    for name in ("ensemble_size", "plan_horizon", "plan_candidates", "plan_refinements"):
        if getattr(own, name) < 1:
            raise ConfigError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(own, name)}")


def build_models(cfg: TrainConfig, spec: EnvSpec) -> Models:
    """The ensemble p(s' | s, a) in the skill model's place (checkpoint key 'model'), no SAC."""
    return Models(cfg, spec, SkillPrior("continuous", 0), None, ensemble_for(cfg, spec), "model",
                  "a model-based RL run: an action model p(s' | s, a), with no skills")  # fmt: skip


METHOD = Method(
    name="mbrl",
    defaults=lambda env, values: mbrl_config(env, values.pop("mbrl_variant", "random"),
                                             values.pop("goal", ""), **values),
    build_models=build_models,
    make_evaluator=lambda models, run_dir, stack: None,  # its own loop evaluates (``_evaluate``)
    columns=tuple(MBRL_COLUMNS),
    navigator=navigate,
    validate=validate,
    train=train_mbrl,
    trained_by="model-based RL is trained with `dads mbrl --variant VARIANT`",
    no_skills="a MBRL run, with no skills to analyze; measure it with dads evaluate",
    no_export="dads export writes a policy and its skill model; an MBRL run has no policy (its checkpoint "
              "holds the model: plan or evaluate the run directory)",
    flat_metric="eval_delta",
    command="mbrl",
    config=MBRLConfig,
)
