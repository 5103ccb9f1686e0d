"""``dads analyze``: the paper's figures about the skills themselves. Each figure is a PNG with
its data in a CSV of the same name, in ``RUN/analysis/``:

- ``traces``: x-y traces of a grid of skills (paper fig. 5 left/centre);
- ``orientation``: for 2-D continuous skills, the heading of the final displacement as a
  function of z (fig. 5 right);
- ``skill_ends_polar``: next to it, where the skills of a fine z grid end (20 x 20 for 2-D
  continuous skills, every discrete skill): the direction and distance of each end from its
  start, the 16 heading sectors and the 5 m circle of ``eval_coverage``, so a direction no skill
  reaches shows as a hole; the JSON reports ``coverage_16_sectors`` (``sector_coverage`` of that
  grid) and ``median_speed`` (``skill_speed``, m per step);
- ``x_velocity``: for an env with one x-y dim (HalfCheetah: running forward and backward), the
  mean x-velocity of each skill of a z grid (15 x 15 for 2-D continuous skills, a heatmap; else
  the prior's grid) over one episode, in m/s (m/step when the env gives no time step); the JSON
  reports its range and median and ``running_forward``/``running_backward``, the fractions of
  those skills at least ``RUNNING_SPEED`` forward or backward; for a body that can flip or fall
  (``dads.envs.UPRIGHT``: HalfCheetah, Humanoid) also each skill's fraction of steps upright
  (``upright.png``, the CSV's ``upright``) and ``running_forward_upright``/
  ``running_backward_upright``, the skills that run so while upright ``UPRIGHT_FRACTION`` of the
  time; with two x-y dims (the Humanoid) ``upright.csv``: per skill of the traces' grid the steps
  before the body first falls, how far it got by then and its heading, and the JSON's
  ``steps_upright_median``, ``skills_upright_whole_episode``, ``upright_distance_median_m``;
- ``skill_variance``: std of the x-y position over repeated rollouts of the same skill against
  time, normalised by the position norm (fig. 6): the median over skills with its interquartile
  band (a skill whose mean position is still near the origin makes the ratio spike), on the
  protocol of ``compare`` (``VARIANCE_SKILLS`` skills x ``VARIANCE_REPEATS`` rollouts), so that
  ``final_normalised_std`` (the mean over skills at the last step) is the same number in both;
- ``interpolation``: traces of skills on the segment between two skills (appendix);
- ``prediction_error``: open-loop skill-dynamics rollout against the real trajectory, error
  normalised by the norm of the actual position, against the horizon (appendix): the median over
  16 skills with its interquartile band (near the start the true displacement is near zero and
  the ratio of norms spikes; the CSV keeps the mean and std too);
- ``coverage``: distinct 1x1 x-y cells visited by 48 rollouts of skills drawn from the prior
  (48 skills when continuous; D discrete skills, each several times).

``skills_video`` (``dads analyze --run RUN --video-skills "Z;Z;..."``): an MP4 of one episode
per given skill, one after another, the camera following the agent, each frame labelled with its
skill and how far it has gone.

``compare`` (``dads analyze --compare RUN ...``) puts several runs side by side (paper fig. 6:
DADS against DIAYN): the skill variance of each, on the same skills, how far those skills
travel, and their x-y traces; ``dads analyze --compare ... --at ENV_STEPS`` measures each run at
its checkpoint kept at those env steps (``dads.runs.kept_at``).

``hierarchical_figure`` (``dads analyze --figure hierarchical --compare RUN ...``, paper fig. 8
left): Delta against meta-training environment steps of meta-controller runs, with zero-shot
MPPI on the DADS skills runs they use, on the same goals and episode length, for reference.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dads.config import ConfigError, TrainConfig
from dads.envs import UPRIGHT, env_dt
from dads.evaluation import (
    COVERAGE_RADIUS,
    COVERAGE_SECTORS,
    sector_coverage,
    sector_of,
    skill_speeds,
)
from dads.jsonio import dumps
from dads.method import method_for
from dads.metrics import read_metrics_text
from dads.plots import (
    plot_bands,
    plot_heatmap,
    plot_points,
    plot_skill_ends_polar,
    plot_traces,
    plot_traces_side_by_side,
)
from dads.run_files import load_config_file
from dads.runs import LoadedRun, load_run
from dads.safe_io import write_text
from dads.skill_planner import dynamics_predictor
from dads.tasks import parse_goal
from dads.zero_shot import navigate, rollout_run


def rollout_skills(run: LoadedRun, skills: np.ndarray, steps: int, seed: int = 0,
                   deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """One episode of ``steps`` per skill, all in lockstep: obs (steps+1, n, D), alive mask
    (``dads.zero_shot.rollout_run``)."""
    return rollout_run(run, skills, steps, seed, deterministic)


VARIANCE_SKILLS = 20
VARIANCE_REPEATS = 10
"""The skill-variance protocol of ``analyze`` and ``compare`` (the paper's fig. 6): skills from
``variance_skills``, each rolled out this many times."""


def variance_skills(prior, seed: int, n: int = VARIANCE_SKILLS) -> np.ndarray:
    """The skills whose variance is measured: every discrete skill, or ``n`` seeded draws."""
    return prior.grid(n) if prior.discrete else prior.sample_np(np.random.default_rng(seed), n)


def _write_csv(path: Path, header: list[str], rows) -> None:
    """A CSV file, atomically and never through a symlink (``safe_io.write_text``)."""
    text = io.StringIO()
    w = csv.writer(text, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    write_text(path, text.getvalue())


def _trace_header(dim: int, xy: list[int]) -> list[str]:
    return ["skill", *[f"z{j}" for j in range(dim)], "t", *["x", "y"][: len(xy)]]


def _trace_rows(traj, skills, xy):
    return [[i, *np.round(skills[i], 4), t, *traj[t, i, xy]]
            for i in range(traj.shape[1]) for t in range(traj.shape[0])]  # fmt: skip


TRACES_GRID = 25
"""Skills of ``analyze``'s traces (``prior.grid``), whose rollouts ``upright.csv`` measures too."""


def skill_traces(run: LoadedRun, out_dir: Path, steps: int | None = None, seed: int = 0,
                 grid: int = TRACES_GRID) -> dict:  # fmt: skip
    """``analyze``'s first figure on its own: one rollout of each skill of ``prior.grid(grid)``,
    their x-y traces (``traces.png``, ``traces.csv``) and, for a body that can fall with two x-y
    dims (the Humanoid), ``upright.csv`` (``upright_steps``).

    Args:
        run: a loaded run (``dads.runs.load_run``).
        out_dir: where the files go (made if missing).
        steps: the episode length (default: the run's).
        seed: the rollouts' seed.
        grid: how many skills ``prior.grid`` gives.

    Returns:
        ``upright_steps``'s medians where ``upright.csv`` was written, else an empty dict.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg, prior = run.models.cfg, run.models.prior
    xy = list(run.models.spec.xy_dims)
    skills = prior.grid(grid)
    traj, alive = rollout_skills(run, skills, steps or cfg.episode_length, seed)
    plot_traces(traj, alive, xy, skills, out / "traces.png", f"{cfg.env}: skill traces")
    _write_csv(out / "traces.csv", _trace_header(prior.dim, xy), _trace_rows(traj, skills, xy))
    # how long each skill keeps the body up (a body that can fall: the Humanoid), where it goes
    if len(xy) >= 2 and cfg.env in UPRIGHT:
        return upright_steps(traj, alive, skills, xy[:2], UPRIGHT[cfg.env], out)
    return {}


def analyze(run: LoadedRun, out_dir: Path, steps: int | None = None, seed: int = 0,
            grid: int = TRACES_GRID, heatmap_side: int = 15, repeats: int = VARIANCE_REPEATS,
            coverage_skills: int = 48, polar_grid: int = 400) -> dict:  # fmt: skip
    """Write every figure of the module docstring; returns a dict of the scalar results."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cfg, spec, prior = run.models.cfg, run.models.spec, run.models.prior
    steps = steps or cfg.episode_length
    xy = list(spec.xy_dims)
    # x-y traces of a grid of skills, and how long each keeps a body that can fall up
    results: dict = skill_traces(run, out, steps, seed, grid)

    # orientation heatmap (2-D continuous skills)
    if not prior.discrete and prior.dim == 2 and len(xy) >= 2:
        zz = heatmap_skills(heatmap_side)
        tr, _ = rollout_skills(run, zz, steps, seed)
        disp = tr[-1][:, xy[:2]] - tr[0][:, xy[:2]]
        angle = np.degrees(np.arctan2(disp[:, 1], disp[:, 0]))
        plot_heatmap(angle.reshape(heatmap_side, heatmap_side), (-1, 1, -1, 1),
                     out / "orientation.png", "z0", "z1", "heading of displacement (deg)",
                     "trajectory orientation vs skill")  # fmt: skip
        _write_csv(out / "orientation.csv", ["z0", "z1", "angle_deg", "distance"],
                   [[*zz[i], angle[i], np.linalg.norm(disp[i])] for i in range(len(zz))])  # fmt: skip

    # forward speed per skill (one x dim: HalfCheetah runs forward and backward)
    if len(xy) == 1:
        results.update(_x_velocity(run, out, steps, seed, xy[0], heatmap_side))

    # where the skills of a fine z grid end, seen from their start (polar plot)
    if len(xy) >= 2:
        results.update(_skill_ends(run, out, steps, seed, xy[:2], polar_grid))

    # skill variance over time (repeated stochastic rollouts of the same skills), compare's protocol
    base = variance_skills(prior, seed)
    per_skill, spread, travelled = _skill_variance(run, base, repeats, steps, seed + 1)  # (T+1, skills)
    normalised = per_skill.mean(1)
    med, q25, q75 = np.percentile(per_skill, [50, 25, 75], axis=1)
    t = np.arange(steps + 1)
    plot_bands(t[1:], {f"median over {len(base)} skills (band: interquartile)": (med[1:], q25[1:], q75[1:])},
               out / "skill_variance.png", "time step", "std of x-y / ||mean x-y||",
               f"skill variance: {len(base)} skills x {repeats} rollouts")  # fmt: skip
    _write_csv(out / "skill_variance.csv", ["t", "normalised_std", "raw_std", "median", "q25", "q75"],
               zip(t, normalised, spread.mean(1), med, q25, q75, strict=True))  # fmt: skip
    results["final_normalised_std"] = float(normalised[-1])
    results["skill_variance_protocol"] = f"{len(base)} skills x {repeats} rollouts"
    results["variance_skills_travelled_m"] = _travelled(travelled)

    # interpolation between two skills
    if prior.discrete:  # mixtures of the one-hot vectors of skills 0 and 1
        za, zb = np.eye(prior.dim, dtype=np.float32)[[0, min(1, prior.dim - 1)]]
    else:  # (-0.8, -0.8, ...) to (0.8, -0.8, ...)
        za = np.full(prior.dim, -0.8, np.float32)
        zb = za.copy()
        zb[0] = 0.8
    alphas = np.linspace(0, 1, 7, dtype=np.float32)
    zi = (1 - alphas)[:, None] * za + alphas[:, None] * zb
    tr, al = rollout_skills(run, zi, steps, seed)
    plot_traces(tr, al, xy, zi, out / "interpolation.png", "interpolation between two skills")
    _write_csv(out / "interpolation.csv", _trace_header(prior.dim, xy), _trace_rows(tr, zi, xy))

    # prediction error vs horizon: open-loop dynamics vs the real trajectory (DADS runs only:
    # DIAYN learns no dynamics)
    if run.models.has_dynamics:
        results.update(_prediction_error(run, out, steps, seed, xy))

    # coverage: distinct 1x1 cells over 48 skills from the prior
    zc = prior.sample_np(np.random.default_rng(seed + 3), coverage_skills)
    tr, al = rollout_skills(run, zc, steps, seed + 3)
    cells = np.unique(np.floor(tr[:, :, xy][al]).astype(int), axis=0)
    distinct = len(np.unique(zc, axis=0))
    results["coverage_cells"] = int(len(cells))
    results["coverage_skills"], results["coverage_rollouts"] = int(distinct), int(coverage_skills)
    title = f"coverage: {len(cells)} distinct 1x1 cells, {coverage_title(distinct, coverage_skills)}"
    plot_traces(tr, al, xy, zc, out / "coverage.png", title)
    _write_csv(out / "coverage.csv", [f"cell_{c}" for c in ["x", "y"][: len(xy)]], cells.tolist())
    write_text(out / "analysis.json", dumps(results, indent=2))
    return results


def heatmap_skills(side: int) -> np.ndarray:
    """The 2-D skills of a ``side`` x ``side`` heatmap over [-1, 1]^2, row-major over (z1 = y,
    z0 = x): ``values.reshape(side, side)`` is the image ``plot_heatmap`` draws."""
    g = np.linspace(-1, 1, side, dtype=np.float32)
    return np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)


RUNNING_SPEED = 1.0
"""m/s: a skill whose mean x-velocity is at least this (or at most minus this) runs forward (backward)."""


UPRIGHT_FRACTION = 0.9
"""A skill that is upright (``dads.envs.UPRIGHT``) at least this fraction of its steps counts as
upright."""


def _x_velocity(run: LoadedRun, out: Path, steps: int, seed: int, x: int, side: int) -> dict:
    """The ``x_velocity`` figure, CSV and results (module docstring)."""
    prior = run.models.prior
    two_d = not prior.discrete and prior.dim == 2
    zz = heatmap_skills(side) if two_d else prior.grid(side * side)
    tr, al = rollout_skills(run, zz, steps, seed)
    dt = env_dt(run.models.cfg)
    taken = np.maximum(al[1:].sum(0), 1)
    velocity = (tr[-1][:, x] - tr[0][:, x]) / (taken * (dt or 1.0))
    unit = "m/s" if dt else "m/step"
    label, title = f"mean x-velocity ({unit})", f"x-velocity per skill, {steps} steps"
    plot = _skill_plot(zz, two_d, side)
    plot(velocity, out / "x_velocity.png", label, title, "coolwarm")
    upright = UPRIGHT.get(run.models.cfg.env)
    up = (upright[1](tr[1:]) & al[1:].astype(bool)).sum(0) / taken if upright else np.full(len(zz), np.nan)
    if upright:
        plot(up, out / "upright.png", "fraction of steps upright", f"upright per skill, {steps} steps",
             "viridis")  # fmt: skip
    zcols = [f"z{j}" for j in range(prior.dim)]
    _write_csv(out / "x_velocity.csv", [*zcols, "x_velocity", "x_start", "x_end", "steps", "dt", "upright"],
               [[*zz[i], velocity[i], tr[0][i, x], tr[-1][i, x], int(taken[i]), dt or "",
                 "" if np.isnan(up[i]) else up[i]] for i in range(len(zz))])  # fmt: skip
    results = {"x_velocity_unit": unit, "x_velocity_min": float(velocity.min()),
               "x_velocity_max": float(velocity.max()), "x_velocity_median": float(np.median(velocity)),
               "x_velocity_skills": len(zz),  # running: only in m/s (an env with a time step)
               "running_forward": float(np.mean(velocity >= RUNNING_SPEED)) if dt else None,
               "running_backward": float(np.mean(velocity <= -RUNNING_SPEED)) if dt else None}  # fmt: skip
    if upright and dt:
        stays = up >= UPRIGHT_FRACTION
        results.update({"upright_means": upright[0], "upright_median": float(np.median(up)),
                        "upright_skills": float(np.mean(stays)),
                        "running_forward_upright": float(np.mean((velocity >= RUNNING_SPEED) & stays)),
                        "running_backward_upright": float(np.mean((velocity <= -RUNNING_SPEED) & stays))})
    return results


def upright_steps(traj: np.ndarray, alive: np.ndarray, skills: np.ndarray, xy: list[int], upright,
                  out: Path) -> dict:  # fmt: skip
    """Per skill of the traces' grid: the steps before the body first leaves ``upright`` (or its
    episode ends), the distance from the start to where it was then, and that displacement's
    heading; ``upright.csv`` and the medians.

    Args:
        traj, alive: ``rollout_skills``'s (T + 1, n, obs) states and (T + 1, n) alive flags.
        skills: the (n, D) skills rolled out.
        xy: the two observation dims of the body's x-y position.
        upright: ``(what it means, f(states) -> bool)``, as ``dads.envs.UPRIGHT``'s values.
        out: where ``upright.csv`` goes.

    Returns:
        ``steps_upright_median``, ``skills_upright_whole_episode`` (the fraction up all T steps),
        ``upright_distance_median_m`` and ``upright_means``.
    """
    steps = traj.shape[0] - 1
    up = upright[1](traj[1:]) & alive[1:].astype(bool)  # (T, n)
    fell = ~up
    kept = np.where(fell.any(0), fell.argmax(0), steps)  # steps upright before the first fall
    end = traj[kept, np.arange(traj.shape[1])][:, xy] - traj[0][:, xy]
    distance, heading = np.linalg.norm(end, axis=1), np.degrees(np.arctan2(end[:, 1], end[:, 0]))
    zcols = [f"z{j}" for j in range(skills.shape[1])]
    _write_csv(out / "upright.csv", ["skill", *zcols, "steps_upright", "distance", "heading_deg"],
               [[i, *skills[i], int(kept[i]), distance[i], heading[i]]
                for i in range(len(skills))])  # fmt: skip
    return {"upright_means": upright[0], "steps_upright_median": float(np.median(kept)),
            "skills_upright_whole_episode": float(np.mean(kept == steps)),
            "upright_distance_median_m": float(np.median(distance))}


def _skill_plot(zz: np.ndarray, two_d: bool, side: int):
    """``plot(values, png, label, title, cmap)``: one value per skill, a heatmap over 2-D skills,
    else points against the skill's index."""

    def plot(values, png, label, title, cmap):
        if two_d:
            plot_heatmap(values.reshape(side, side), (-1, 1, -1, 1), png, "z0", "z1", label, title, cmap=cmap)
        else:
            plot_points(np.arange(len(zz)), {"skills": (values, np.zeros_like(values))}, png, "skill",
                        label, title)  # fmt: skip

    return plot


def parse_skills(text: str, prior) -> np.ndarray:
    """'0.9,0.9;-0.9,-0.9' -> (n, D) skills of ``prior``: continuous ones in [-1, 1]^D, discrete
    ones by index ('3;7'). ConfigError (one line) otherwise."""
    parts = [p.strip() for p in text.split(";")]
    try:
        if prior.discrete:
            idx = [int(p) for p in parts]
            if any(not 0 <= i < prior.dim for i in idx):
                raise ValueError
            return np.eye(prior.dim, dtype=np.float32)[idx]
        zs = np.array([[float(v) for v in p.split(",")] for p in parts], np.float64)
    except ValueError:
        zs = None
    if prior.discrete:
        raise ConfigError(f"--video-skills: discrete skills are indices 0..{prior.dim - 1} separated by ';', "
                          f"got {text!r}")  # fmt: skip
    shaped = zs is not None and zs.ndim == 2 and zs.shape[1] == prior.dim
    if not shaped or not np.isfinite(zs).all() or np.abs(zs).max() > 1:
        raise ConfigError(f"--video-skills: skills of {prior.dim} numbers in [-1, 1], each 'z0,z1,...', "
                          f"separated by ';', got {text!r}")  # fmt: skip
    return zs.astype(np.float32)


def skills_video(run: LoadedRun, skills: np.ndarray, steps: int, path: Path, seed: int = 0) -> Path:
    """``path`` (MP4): one ``steps``-step episode per skill with the run's (stochastic) policy, one
    after another (``zero_shot.record_episodes``), the camera following the agent
    (``envs.render_frame``: from the side for a planar body), each frame labelled with its skill and
    the distance along x (and y) from the episode's start."""
    from dataclasses import replace

    from dads.envs import make_env
    from dads.evaluation import env_policy
    from dads.video import labelled, skill_label, write_mp4
    from dads.zero_shot import record_episodes, xy_reached

    cfg = replace(run.models.cfg, episode_length=steps)
    xy = list(run.models.spec.xy_dims[:2])
    frames = []
    for i, z in enumerate(np.asarray(skills, np.float32)):
        venv, spec = make_env(cfg, num_envs=1, render_mode="rgb_array")
        try:
            policy = env_policy(run.models.sac, run.sac_state.actor, spec, venv.single_action_space)
            keys = jax.random.split(jax.random.PRNGKey(seed + i), steps)
            obs, _ = venv.reset(seed=seed + i)
            act = lambda t, o, p=policy, k=keys, z=z: np.asarray(p(o, z[None], k[t]))  # noqa: E731
            positions, shot = record_episodes(venv, obs, obs[:, xy].copy(), act, steps,
                                              xy_reached(spec.xy_dims), render=True)  # fmt: skip
        finally:
            venv.close()
        for frame, u in zip(shot, positions, strict=False):  # frame t shows u_t
            moved = ", ".join(f"{'xy'[j]} {v:+.1f} m" for j, v in enumerate(u[0] - positions[0, 0]))
            frames.append(labelled(frame, f"{skill_label(z)}: {moved}"))
    return write_mp4(frames, path)


def coverage_title(skills: int, rollouts: int) -> str:
    """'48 skills', or for repeated (discrete) skills '8 skills x 48 rollouts'."""
    return f"{skills} skills" if skills == rollouts else f"{skills} skills, {rollouts} rollouts"


def _skill_ends(run: LoadedRun, out: Path, steps: int, seed: int, xy: list[int], n: int) -> dict:
    """skill_ends_polar.png|csv: the end of one episode of each skill of ``prior.grid(n)``."""
    prior = run.models.prior
    zs = prior.grid(n)
    tr, alive = rollout_skills(run, zs, steps, seed)
    start, end = tr[0][:, xy], tr[-1][:, xy]
    disp = end - start
    angle = np.arctan2(disp[:, 1], disp[:, 0])
    dist = np.linalg.norm(disp, axis=-1)
    speeds = skill_speeds(start, end, alive[1:].sum(0))
    sectors = sector_of(start, end)
    coverage = sector_coverage(start, end)
    if not prior.discrete and prior.dim >= 2:  # colour: the direction of z in its first two dims
        hue = np.mod(np.arctan2(zs[:, 1], zs[:, 0]) / (2 * np.pi), 1.0)
    else:
        hue = np.arange(len(zs)) / len(zs)
    plot_skill_ends_polar(angle, dist, hue, out / "skill_ends_polar.png",
                          f"skill ends, {len(zs)} skills, {steps} steps: {coverage * COVERAGE_SECTORS:.0f} "
                          f"of {COVERAGE_SECTORS} sectors at {COVERAGE_RADIUS:g} m",
                          COVERAGE_SECTORS, COVERAGE_RADIUS)  # fmt: skip
    zcols = [f"z{j}" for j in range(prior.dim)]
    _write_csv(out / "skill_ends_polar.csv", [*zcols, "angle_deg", "distance", "sector", "speed"],
               [[*np.round(zs[i], 4), round(float(np.degrees(angle[i])), 3), round(float(dist[i]), 4),
                 int(sectors[i]), round(float(speeds[i]), 5)] for i in range(len(zs))])  # fmt: skip
    return {"coverage_16_sectors": coverage, "median_speed": float(np.median(speeds)),
            "polar_skills": int(len(zs))}  # fmt: skip


def _prediction_error(run: LoadedRun, out: Path, steps: int, seed: int, xy: list[int]) -> dict:
    """Open-loop skill-dynamics rollouts of 16 skills against their real trajectories."""
    zp = run.models.prior.sample_np(np.random.default_rng(seed + 2), 16)
    tr, al = rollout_skills(run, zp, steps, seed + 2)
    t = np.arange(steps + 1)
    predict = dynamics_predictor(run)

    def open_loop(o, _):
        nxt = predict(o, jnp.asarray(zp))
        return nxt, nxt

    _, pred = jax.lax.scan(open_loop, jnp.asarray(tr[0]), None, length=steps)
    pred = np.asarray(pred)[:, :, xy]
    actual = tr[1:, :, xy]
    err = np.linalg.norm(pred - actual, axis=-1) / np.maximum(np.linalg.norm(actual, axis=-1), 1e-6)
    err_mean, err_std = err.mean(1), err.std(1)
    med, q25, q75 = np.percentile(err, [50, 25, 75], axis=1)
    plot_bands(t[1:], {f"median over {len(zp)} skills (band: interquartile)": (med, q25, q75)},
               out / "prediction_error.png", "horizon (steps)", "||pred - actual|| / ||actual||",
               "skill-dynamics open-loop prediction error")  # fmt: skip
    _write_csv(out / "prediction_error.csv", ["horizon", "error_mean", "error_std", "error_median",
                                              "error_q25", "error_q75"],
               zip(t[1:], err_mean, err_std, med, q25, q75, strict=True))  # fmt: skip
    return {"prediction_error_at_horizon": float(err_mean[-1]),
            "prediction_error_median_at_horizon": float(med[-1])}  # fmt: skip


def _skill_variance(run: LoadedRun, skills: np.ndarray, repeats: int, steps: int,
                    seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Per skill: the normalised std (below) and the raw std of x-y, (steps + 1, n) each, and
    (n,) how far the skill travels, the x-y distance from start to end averaged over its
    rollouts (what tells a low normalised std of skills that move from one of skills that
    stay: the ratio divides by the mean position's norm)."""
    xy = list(run.models.spec.xy_dims)
    tr, _ = rollout_skills(run, np.repeat(skills, repeats, 0), steps, seed)
    pos = tr[:, :, xy].reshape(steps + 1, len(skills), repeats, len(xy))
    spread = np.linalg.norm(pos.std(2), axis=-1)
    norm = np.linalg.norm(pos.mean(2), axis=-1)
    travelled = np.linalg.norm(pos[-1] - pos[0], axis=-1).mean(1)
    return np.where(norm > 1e-6, spread / np.maximum(norm, 1e-6), 0.0), spread, travelled


def _travelled(per_skill: np.ndarray) -> dict[str, float]:
    """The median and range over skills of ``_skill_variance``'s distance travelled, in m."""
    return {"median": float(np.median(per_skill)), "min": float(per_skill.min()),
            "max": float(per_skill.max())}  # fmt: skip


def skill_variance(run: LoadedRun, skills: np.ndarray, repeats: int, steps: int, seed: int) -> np.ndarray:
    """(steps + 1,) std of the x-y position over ``repeats`` stochastic rollouts of each skill,
    as a norm over x-y, divided by the norm of the mean position, averaged over the skills."""
    return _skill_variance(run, skills, repeats, steps, seed)[0].mean(1)


def compare(runs: list[LoadedRun], labels: list[str], out_dir: Path, steps: int | None = None,
            seed: int = 0, skills: int = VARIANCE_SKILLS,
            repeats: int = VARIANCE_REPEATS) -> dict:  # fmt: skip
    """Skill variance (paper fig. 6) and x-y traces of several runs on the same skills. Runs with
    the same label (e.g. seeds of one method) are one curve: mean and std over them. Runs whose
    skill priors differ (continuous against discrete skills, as fig. 6's DIAYN-d) are each
    measured on their own prior's skills (``variance_skills``: every discrete skill, or the
    seeded continuous draws; ``dads reproduce fig6-variance`` does the same).

    Writes ``skill_variance.png|csv`` (one row per run, label and step) and ``traces.png`` (a
    3 x 3 skill grid, one panel per run). Returns the final normalised std per label and, per run
    (in the order given), its label, the env steps of the checkpoint measured, its final
    normalised std and how far its variance skills travel (median and range over them of the
    start-to-end x-y distance, averaged over each skill's rollouts)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if any(r.models.spec.xy_dims != runs[0].models.spec.xy_dims for r in runs):
        raise ConfigError("--compare needs runs with the same x-y dims")
    steps = steps or runs[0].models.cfg.episode_length
    bases = [variance_skills(r.models.prior, seed, skills) for r in runs]  # the same for the same prior
    measured = [_skill_variance(r, b, repeats, steps, seed + 1) for r, b in zip(runs, bases, strict=True)]
    curves = [m[0].mean(1) for m in measured]  # skill_variance's
    t = np.arange(steps + 1)
    grouped: dict[str, tuple[np.ndarray, ...]] = {}
    for label in dict.fromkeys(labels):
        c = np.stack([v for v, lab in zip(curves, labels, strict=True) if lab == label])
        n = len(c)
        mean, std = c.mean(0)[1:], c.std(0)[1:]
        grouped[f"{label} ({n} run{'s' if n > 1 else ''})"] = (mean, mean - std, mean + std)
    plot_bands(t[1:], grouped, out / "skill_variance.png", "time step",
                "std of x-y / ||mean x-y||",
                f"skill variance: {skills} skills x {repeats} rollouts")  # fmt: skip
    _write_csv(out / "skill_variance.csv", ["run", "label", "t", "normalised_std"],
               [[i, lab, int(k), float(v[k])] for i, (v, lab) in enumerate(zip(curves, labels, strict=True))
                for k in t])  # fmt: skip
    panels = []
    for r, lab in zip(runs, labels, strict=True):
        grid = r.models.prior.grid(9)
        tr, al = rollout_skills(r, grid, steps, seed)
        panels.append((tr, al, lab, grid))
    plot_traces_side_by_side(panels, list(runs[0].models.spec.xy_dims), None, out / "traces.png")
    result = {lab: float(np.mean([v[-1] for v, x in zip(curves, labels, strict=True) if x == lab]))
              for lab in dict.fromkeys(labels)}  # fmt: skip
    protocol = "; ".join(dict.fromkeys(f"{len(b)} skills x {repeats} rollouts" for b in bases))
    per_run = [{"label": lab, "env_steps": r.meta.get("env_steps"), "final_normalised_std": float(v[-1]),
                "travelled_m": _travelled(m[2])}
               for r, lab, v, m in zip(runs, labels, curves, measured, strict=True)]  # fmt: skip
    summary = {"final_normalised_std": result, "skill_variance_protocol": protocol, "runs": per_run}
    write_text(out / "compare.json", dumps({**summary, "labels": labels}, indent=2))
    return summary


def eval_curve(run_dir: Path) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, eval_delta) of a meta-controller run's evaluation rows."""
    try:  # a regular file of bounded size, in UTF-8 and CSV
        rows = [r for r in csv.DictReader(io.StringIO(read_metrics_text(run_dir), newline=""))
                if r.get("eval_delta")]  # fmt: skip
    except FileNotFoundError:
        raise ConfigError(f"{run_dir} has no metrics.csv") from None
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise ConfigError(f"{run_dir}/metrics.csv: cannot read the metrics: {str(e)[:200]}") from None
    if not rows:
        raise ConfigError(f"{run_dir} has no evaluation rows yet (eval_delta) in metrics.csv")
    return (np.array([float(r["env_steps"]) for r in rows]),
            np.array([float(r["eval_delta"]) for r in rows]))  # fmt: skip


def hierarchical_figure(run_dirs: list[Path], out_dir: Path, labels: list[str] | None = None,
                        seeds: tuple[int, ...] = (0, 1, 2)) -> dict:  # fmt: skip
    """Paper fig. 8 (left). ``run_dirs``: meta-controller runs (any goals, seeds and skills runs);
    runs with the same label (default 'hierarchical DADS' / 'hierarchical DIAYN', from the
    skills run's algorithm) are one curve: each run's eval_delta interpolated onto the evaluation
    steps of the label's first run, averaged over the goals of each skills run, then the mean and
    std over the skills runs (seeds of the skills). References, on the DADS
    skills runs among them, each on the goals of the meta-controllers that use it, with the
    meta-controllers' episode length, over ``seeds``: zero-shot MPPI (dense) and random skills.

    Writes ``hierarchical.png``, ``hierarchical.csv`` (label, env_steps, delta mean/std over
    skills runs, the number of skills runs and of meta-controller runs)
    and ``hierarchical.json``; returns the final Delta per label and the references."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)

    def config(d) -> TrainConfig:
        path = Path(d) / "config.json"
        if not path.is_file():
            raise ConfigError(f"{d} is not a dads run directory (no config.json)")
        return load_config_file(path)

    cfgs = [config(d) for d in run_dirs]
    bad = [d for d, c in zip(run_dirs, cfgs, strict=True)
           if not getattr(c.method, "skills_run", "")]  # a meta-controller's runs only
    if bad:
        raise ConfigError(f"--figure hierarchical compares meta-controller runs; {bad[0]} is not one")
    skills = [config(c.method.skills_run) for c in cfgs]
    labels = labels or [f"hierarchical {s.algorithm.upper()}" for s in skills]
    curves_raw = [eval_curve(Path(d)) for d in run_dirs]
    curves, table, final = {}, [], {}
    for label in dict.fromkeys(labels):
        members = [(c, cfg.method.skills_run) for c, cfg, lab in zip(curves_raw, cfgs, labels, strict=True)
                   if lab == label]  # fmt: skip
        x = members[0][0][0]
        per_skills: dict[str, list] = {}
        for (cx, cy), skills_run in members:
            per_skills.setdefault(skills_run, []).append(np.interp(x, cx, cy))
        ys = np.stack([np.mean(v, 0) for v in per_skills.values()])  # (skills runs, steps)
        n, g = len(ys), len(members)
        curves[f"{label} ({n} skills run{'s' if n > 1 else ''}, {g} runs)"] = (x, ys.mean(0), ys.std(0))
        table += [[label, int(xi), float(m), float(sd), n, g]
                  for xi, m, sd in zip(x, ys.mean(0), ys.std(0), strict=True)]  # fmt: skip
        final[label] = float(ys.mean(0)[-1])
    goals_of: dict[str, list] = {}
    for c, s in zip(cfgs, skills, strict=True):
        if not isinstance(method_for(s).navigator, str) and not method_for(s).no_skills:  # plans on skills
            goals_of.setdefault(c.method.skills_run, []).append((parse_goal(c.method.goal), c.episode_length))
    references: dict[str, float] = {}
    if goals_of:
        mppi, rnd = [], []
        for skills_run, items in goals_of.items():
            run = load_run(skills_run)
            goals = np.unique(np.array([g for g, _ in items]), axis=0)
            steps = items[0][1]
            for seed in seeds:
                mppi += [m["delta"] for m in navigate(run, goals, steps=steps, seed=seed).metrics]
                rnd += [m["delta"] for m in navigate(run, goals, steps=steps, seed=seed,
                                                       random_skills=True).metrics]  # fmt: skip
        references = {"zero-shot MPPI on DADS skills": float(np.mean(mppi)),
                      "random DADS skills": float(np.mean(rnd))}  # fmt: skip
    bands = {k: (x, m, m - s, m + s) for k, (x, m, s) in curves.items()}  # mean +- std over skills runs
    plot_bands(None, bands, out / "hierarchical.png", "meta-training environment steps",
               "Delta (lower is better)", "hierarchical control on frozen skills", references)  # fmt: skip
    _write_csv(out / "hierarchical.csv",
               ["label", "env_steps", "delta_mean", "delta_std", "skills_runs", "runs"], table)  # fmt: skip
    summary = {"final_delta": final, "references": references, "runs": [str(d) for d in run_dirs],
               "labels": labels, "seeds": list(seeds)}  # fmt: skip
    write_text(out / "hierarchical.json", dumps(summary, indent=2))
    return {"final_delta": final, "references": references}
