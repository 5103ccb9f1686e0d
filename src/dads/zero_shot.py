"""Zero-shot goal navigation with learned skills: plan in skill space with the skill dynamics,
execute with the learned policy in the real environment, measure.

``navigate`` runs one episode per goal, all goals in lockstep: every decision is one jitted call
that plans for every goal at once (MPPI vmapped over goals, K candidates each).
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import jax
import numpy as np

from dads.config import ConfigError
from dads.envs import make_env, render_frame, true_next_obs
from dads.evaluation import coverage_grid, env_policy, rollout, sector_coverage, skill_speed
from dads.method import method_for
from dads.planning import MPPIConfig
from dads.runs import LoadedRun
from dads.skill_planner import SkillPlanner, planner_defaults  # noqa: F401 - planner_defaults re-exported
from dads.skill_set import Skills
from dads.tasks import MAX_GOALS, REACH_RADIUS, navigation_metrics


def rollout_run(run: LoadedRun, skills: np.ndarray, steps: int, seed: int = 0,
                deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """One episode of ``steps`` per skill with the run's policy, all in lockstep: obs (steps+1, n,
    D) and the alive mask (``dads.evaluation.rollout``)."""
    cfg = replace(run.models.cfg, episode_length=steps)
    venv, spec = make_env(cfg, num_envs=len(skills))
    try:
        policy = env_policy(run.models.sac, run.sac_state.actor, spec, venv.single_action_space,
                            deterministic)  # fmt: skip
        return rollout(policy, venv, np.asarray(skills, np.float32), steps, jax.random.PRNGKey(seed), seed)
    finally:
        venv.close()


def skills_reach(run: LoadedRun, steps: int, seed: int = 0, deterministic: bool = False
                 ) -> dict[str, float] | None:  # fmt: skip
    """Where the run's skills go in one ``steps``-step episode of each skill of the coverage grid
    with the loaded checkpoint: ``median_speed`` (``dads.evaluation.skill_speed``, straight-line
    m per step) and, with two x-y dims, ``coverage`` (``sector_coverage``: the fraction of the 16
    heading sectors some of these skills end in at least 5 m from their start); None for a run
    with no skills (``Method.no_skills``). The speed is the one behind ``delta_floor``
    (``dads.tasks.speed_floor_delta``): measured here, not read from metrics.csv, because a kept
    or exported checkpoint has no eval_speed of its own (its iteration need not be an evaluation
    one, older runs lack the column) and a training evaluation runs the run's episode length, not
    the planning one; the cost is one episode of 25 skills."""
    if method_for(run.models.cfg).no_skills or run.sac_state is None:
        return None
    traj, alive = rollout_run(run, coverage_grid(run.models.prior), steps, seed, deterministic)
    xy = list(run.models.spec.xy_dims)
    out = {"median_speed": skill_speed(traj[0][:, xy], traj[-1][:, xy], alive[1:].sum(0))}
    if len(xy) >= 2:
        out["coverage"] = sector_coverage(traj[0][:, xy[:2]], traj[-1][:, xy[:2]])
    return out


def skills_speed(run: LoadedRun, steps: int, seed: int = 0, deterministic: bool = False) -> float | None:
    """``skills_reach``'s median speed (m per step), or None for a run with no skills."""
    reach = skills_reach(run, steps, seed, deterministic)
    return None if reach is None else reach["median_speed"]


@dataclass
class NavigationResult:
    """One episode per goal. positions (H+1, n, 2) hold u_0..u_H; skills (decisions, n, D), each
    held ``skill_steps`` steps (None: the rows are not skills, e.g. an action planner's actions);
    frames[t] shows the first goal's episode at u_t, the state its t-th action is taken from."""

    goals: np.ndarray
    positions: np.ndarray
    skills: np.ndarray
    metrics: list[dict[str, float]]
    frames: list[np.ndarray] | None = None
    skill_steps: int | None = None


def record_episodes(venv, obs: np.ndarray, start: np.ndarray, act: Callable[[int, np.ndarray], np.ndarray],
                    steps: int, positions_of: Callable[..., np.ndarray], render: bool = False,
                    goal: np.ndarray | None = None) -> tuple[np.ndarray, list[np.ndarray]]:  # fmt: skip
    """Step ``venv`` from ``obs`` for ``steps`` steps and record where each env is: the stepping
    and recording loop of every way of acting towards goals (skill planners, action planners,
    goal-conditioned policies). ``act(t, obs)`` gives the env actions of step t;
    ``positions_of(next_obs, done, info)`` the (n, 2) positions reached (an episode's true last
    one, not the reset of same-step autoreset). An episode that terminated holds its last
    position. Returns (positions (steps+1, n, 2) with ``start`` first, the first env's RGB frames
    when ``render``).

    Frame t is rendered before step t (``envs.render_frame``, following the agent, with ``goal``
    (x, y) drawn and the path so far): it shows u_t, and the frames stop with the first env's
    episode, so none shows the reset of same-step autoreset."""
    positions, frames = [start], []
    live = np.ones(len(start), bool)
    filming = render
    for t in range(steps):
        if filming:
            frames.append(render_frame(venv.envs[0], goal, np.stack(positions)[:, 0]))
        nxt, _, term, trunc, info = venv.step(act(t, obs))
        pos = positions_of(nxt, term | trunc, info)
        pos[~live] = positions[-1][~live]
        positions.append(pos)
        live &= ~term
        filming &= not (term[0] or trunc[0])
        obs = nxt
    return np.stack(positions), frames


def xy_reached(xy_dims) -> Callable[..., np.ndarray]:
    """``positions_of`` for ``record_episodes`` on plain envs: the x-y of the observation reached."""
    xy = list(xy_dims[:2])
    return lambda nxt, done, info: true_next_obs(nxt, done, info)[:, xy]


def navigate(run: LoadedRun, goals: np.ndarray, sparse: bool = False, planner: MPPIConfig | None = None,
             steps: int = 200, seed: int = 0, deterministic: bool = False,
             make_task: Callable[[jax.Array], Callable] | None = None, render: bool = False,
             random_skills: bool = False, sparse_reward: str = "released") -> NavigationResult:  # fmt: skip
    """One episode of ``steps`` environment steps towards each goal, as the run's method acts.

    The run's method decides how (``Method.navigator``): for skills, ``navigate_skills``; an MBRL
    run plans with its action planner, a GCRL run acts with its goal-conditioned policy
    (``sparse`` is then moot: the policy was trained for its own reward). A method that cannot
    act towards goals is refused in one line.

    Args:
        run: a loaded run (``load_run``, ``dads.load``).
        goals: the goals, (n, 2) x-y positions; one episode each, run side by side.
        sparse: plan for the sparse reward instead of the dense one.
        planner: the MPPI settings; default: ``planner_defaults(sparse)``.
        steps: environment steps per episode.
        seed: the planning seed.
        deterministic: act with the policy's mean action instead of sampling it.
        make_task: ``make_task(goal) -> reward``, another task to plan for (default:
            GoalNavigation, dense or sparse).
        render: record RGB frames of the first goal's episode.
        random_skills: skills drawn from the prior at each decision instead of planned ones (the
            baseline that planning must beat).
        sparse_reward: the sparse planning reward: ``"released"`` 5 * 1[d < 2] or ``"unit"``
            1[d <= 1.5].

    Returns:
        One episode per goal: positions, skills, metrics (``navigation_metrics``) and frames.
    """
    nav = method_for(run.models.cfg).navigator
    if isinstance(nav, str):
        raise ConfigError(f"this is {nav}")
    if np.size(goals) > 2 * MAX_GOALS:  # one environment per goal, all at once
        raise ConfigError(f"at most {MAX_GOALS:,} goals at once, got {np.size(goals) // 2:,}")
    return nav(run, goals, sparse=sparse, planner=planner, steps=steps, seed=seed,
               deterministic=deterministic, make_task=make_task, render=render,
               random_skills=random_skills, sparse_reward=sparse_reward)


def no_random_skills(run: LoadedRun, random_skills: bool) -> None:
    """The refusal of the random-skills baseline for a run with no skills."""
    if random_skills:
        raise ConfigError(f"random skills are the baseline of a skills run; this is a "
                          f"{run.models.cfg.algorithm} run")  # fmt: skip


def navigate_skills(
    run: LoadedRun,
    goals: np.ndarray,
    sparse: bool = False,
    planner: MPPIConfig | None = None,
    steps: int = 200,
    seed: int = 0,
    deterministic: bool = False,
    make_task: Callable[[jax.Array], Callable] | None = None,
    render: bool = False,
    random_skills: bool = False,
    sparse_reward: str = "released",
) -> NavigationResult:
    """Plan in skill space with the skill dynamics and execute with the skill policy, towards each
    goal (n, 2) for ``steps`` environment steps.

    ``make_task(goal) -> reward`` plugs in another task (default: GoalNavigation, dense or
    sparse; ``sparse_reward`` names the sparse planning reward: 'released' 5 * 1[d < 2] or
    'unit' 1[d <= 1.5]). ``render`` records RGB frames of the first goal's episode.
    ``random_skills`` replaces the planner by skills drawn from the prior at each decision (the
    baseline that planning must beat)."""
    cfg, spec = run.models.cfg, run.models.spec
    goals = np.asarray(goals, np.float32).reshape(-1, 2)
    n = len(goals)
    env_cfg = replace(cfg, episode_length=steps)
    venv, _ = make_env(env_cfg, num_envs=n, render_mode="rgb_array" if render else None)
    try:
        agent = SkillPlanner(Skills(run), goal=goals, sparse=sparse, seed=seed, deterministic=deterministic,
                             sparse_reward=sparse_reward, random_skills=random_skills, planner=planner,
                             action_space=venv.single_action_space, make_task=make_task)  # fmt: skip
    except ConfigError:
        venv.close()
        raise
    obs, _ = venv.reset(seed=seed)
    xy = list(spec.xy_dims[:2])
    agent.reset(obs)
    chosen: list[np.ndarray] = []

    def act(t, obs):
        action = agent.act(obs)
        if t % agent.config.skill_steps == 0:
            chosen.append(agent.skill)
        return action

    try:
        positions_arr, frames = record_episodes(venv, obs, obs[:, xy].copy(), act, steps,
                                                xy_reached(spec.xy_dims), render, goals[0])  # fmt: skip
    finally:
        venv.close()
    metrics = [navigation_metrics(positions_arr[1:, i], goals[i], REACH_RADIUS) for i in range(n)]
    return NavigationResult(goals, positions_arr, np.stack(chosen), metrics, frames or None,
                            agent.config.skill_steps)  # fmt: skip


def new_stem(out: Path, stem: str) -> str:
    """``stem``, or when a previous plan has written any of its files in ``out`` (.json, .png,
    .mp4), the first free ``stem-2``, ``stem-3``, ... (said in one line on stderr; the report
    names the files): a plan never overwrites an earlier one."""
    def taken(s: str) -> bool:
        paths = [out / f"{s}{ext}" for ext in (".json", ".png", ".mp4")]
        return any(os.path.lexists(p) and not os.path.islink(p) for p in paths)  # a link is no plan

    if not taken(stem):
        return stem
    n = 2
    while taken(f"{stem}-{n}"):
        n += 1
    print(f"dads plan: {out / stem}.json exists (kept): this plan is {out / stem}-{n}.json", file=sys.stderr)
    return f"{stem}-{n}"


def plan(run: LoadedRun, goal, out_dir: str | Path, sparse: bool = False, sparse_reward: str = "released",
         steps: int = 200, seed: int = 0, deterministic: bool = False, video: bool = False,
         run_dir: str | Path | None = None) -> dict:  # fmt: skip
    """One episode towards ``goal`` as ``dads plan`` runs it: ``navigate``, then in ``out_dir`` the
    figure ``plan_X_Y_REWARD.png``, the report ``.json`` (the goal, the reward, the metrics of
    ``dads.tasks.navigation_metrics``, and for skills their ``median_speed`` and ``delta_floor``,
    the Delta of a straight run at that speed: a reference, not a bound) and with ``video`` an
    MP4. Earlier plans are kept (``new_stem``).

    Args:
        run: the loaded run (``dads.runs.load_run``).
        goal: (x, y).
        out_dir: where the files go (created).
        sparse, sparse_reward, steps, seed, deterministic: as ``navigate``.
        video: also write an MP4 of the episode.
        run_dir: the run's directory, whose model file keys the remembered skills' speed.
    Returns:
        The report also written as JSON.
    """
    from dads.jax_cache import memo
    from dads.plots import plot_navigation
    from dads.runs import model_file
    from dads.safe_io import write_text
    from dads.tasks import arena_refusal, speed_floor_delta

    cfg = run.models.cfg
    goal = tuple(float(v) for v in goal)
    why = arena_refusal([goal], cfg.env, cfg.arena_size)
    if why is not None:
        raise ConfigError(f"goal {goal}: {why}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    res = navigate(run, [goal], sparse=sparse, steps=steps, seed=seed, deterministic=deterministic,
                   render=video, sparse_reward=sparse_reward)  # fmt: skip
    reward = ("sparse" if sparse_reward == "released" else "sparse-unit") if sparse else "dense"
    own_reward = method_for(cfg).own_reward
    if own_reward is not None:  # a policy trained for one reward
        reward = own_reward(cfg)
    stem = new_stem(out, f"plan_{goal[0]:g}_{goal[1]:g}_{reward}")  # never over a previous plan
    arena = cfg.arena_size if cfg.env == "point-mass" else None
    plot_navigation(res.positions, res.goals, out / f"{stem}.png",
                    f"goal {goal}, {reward} reward, Delta={res.metrics[0]['delta']:.3f}",
                    REACH_RADIUS, arena=arena)  # fmt: skip
    report = {"goal": list(goal), "reward": reward, **res.metrics[0], "figure": str(out / f"{stem}.png")}
    model = model_file(run_dir) if run_dir is not None else None  # its skills' speed is remembered per file
    stat = model.stat() if model is not None else None
    key = {"skills_speed": str(model.resolve()) if model else str(run_dir), "steps": steps, "seed": seed,
           "mtime_ns": stat and stat.st_mtime_ns, "size": stat and stat.st_size,
           "deterministic": deterministic}
    compute = lambda: skills_speed(run, steps, seed=seed, deterministic=deterministic)  # noqa: E731
    speed = memo(key, compute) if model is not None else compute()  # None: no skills
    if speed is not None:  # the Delta of a straight run to the goal at the skills' median speed
        report["median_speed"] = speed
        report["delta_floor"] = speed_floor_delta(math.hypot(*goal), speed, steps)
    if video:
        from dads.video import compose, write_mp4

        frames = compose(res.frames, res.positions[:, 0], res.goals[0], res.skills[:, 0], res.skill_steps,
                         top_view=arena is None, reach=REACH_RADIUS)  # fmt: skip
        report["video"] = str(write_mp4(frames, out / f"{stem}.mp4"))
    from dads.jsonio import dumps

    write_text(out / f"{stem}.json", dumps(report, indent=2))  # atomic, never through a link
    return report
