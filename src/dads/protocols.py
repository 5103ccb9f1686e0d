"""The paper's navigation evaluation protocols (spec section 7), run on a trained run.

- ``paper-goals``: the released code's six Ant goals (10,10), (-10,10), (-10,-10), (10,-10),
  (0,-10), (5,10);
- ``random-goals``: a seeded set in [-15, 15]^2 (the same set for every run);
- ``distance-sweep``: goals at 5, 10, ..., 30 m in evenly spaced directions.

Each protocol runs with dense and/or sparse rewards over several seeds. Outputs, in
``OUT = RUN/eval/<protocol>/``: ``episodes.csv`` (one row per goal, seed and reward),
``summary.json`` (mean and std over goals and seeds), ``trajectories_<reward>.png`` and
``delta_vs_distance.png`` (with its data in ``delta_vs_distance.csv``).

For a run with skills, every episode row and every result also has ``delta_floor``: the Delta of
a straight run to the goal at the skills' median speed (``dads.tasks.speed_floor_delta``; the
speed measured once per evaluation with the checkpoint evaluated, ``dads.zero_shot.skills_reach``,
and reported as ``median_speed``), what these skills could do at best; the same rollout gives the
summary's ``coverage`` (the fraction of 16 heading sectors the coverage grid's skills reach).

``evaluate_along`` (``dads evaluate --along``) runs a protocol on every checkpoint kept along a
run (``--keep-every``) and the newest one, and writes the curve in ``RUN/eval/along-<protocol>/``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import uuid
import warnings
from collections.abc import Callable
from pathlib import Path

import numpy as np

from dads.errors import CheckpointError, ConfigError, Interrupted
from dads.jsonio import dumps
from dads.method import method_for
from dads.metrics import MAX_METRICS_BYTES
from dads.plots import plot_along_curve, plot_navigation, plot_points
from dads.runs import CKPT_RE, LoadedRun, checkpoint_dir, list_checkpoints, list_kept, load_run
from dads.safe_io import read_text, write_csv, write_text
from dads.statistics import MIN_CI_SEEDS, mean_ci
from dads.tasks import REACH_RADIUS, speed_floor_delta
from dads.zero_shot import navigate, skills_reach

PAPER_GOALS = np.array([[10, 10], [-10, 10], [-10, -10], [10, -10], [0, -10], [5, 10]], float)
PROTOCOLS = ("paper-goals", "random-goals", "distance-sweep")
METRICS = ("delta", "steps_to_goal", "final_distance", "reached", "final_success")
"""Summarised per reward and mode (``dads.tasks.navigation_metrics``): ``reached`` 1 when the goal
was within 1.5 m at some step (the paper's "success"); ``final_success`` 1 when the episode ended
within 1.5 m."""


def goal_set(protocol: str, num_random: int = 20, directions: int = 8,
             distances: tuple[float, ...] = (5, 10, 15, 20, 25, 30),
             min_distance: float = 0.0) -> np.ndarray:  # fmt: skip
    """The (n, 2) goals of a protocol (before any scaling). ``min_distance``: random-goals keeps
    the first ``num_random`` draws at least that far from the origin (Delta divides by ||g||, so a
    goal next to the start is ill-posed; 0 keeps the plain seeded draws)."""
    if protocol == "paper-goals":
        return PAPER_GOALS.copy()
    if protocol == "random-goals":
        draws = np.random.default_rng(2020).uniform(-15, 15, (num_random + 1000, 2))
        return draws[np.linalg.norm(draws, axis=-1) >= min_distance][:num_random]
    if protocol == "distance-sweep":
        angles = 2 * np.pi * np.arange(directions) / directions
        unit = np.stack([np.cos(angles), np.sin(angles)], -1)
        return np.concatenate([d * unit for d in distances])
    raise ValueError(f"unknown protocol {protocol!r}; choose one of {', '.join(PROTOCOLS)}")


def aggregate(rows: list[dict]) -> dict[str, dict[str, float]]:
    """Per metric over rows (steps_to_goal over the episodes that reached): the mean and std over
    episodes, and the evaluation's own spread: the mean of each planning seed's episodes
    (``seed_means``) and the 95% bootstrap interval of their mean over seeds (``ci95``,
    ``dads.statistics.mean_ci``; ``half_width``, half its width). Two evaluations of the same
    weights whose intervals overlap differ by no more than their planning seeds explain."""
    out = {}
    for m in METRICS:
        v = np.array([r[m] for r in rows], float)
        v = v[np.isfinite(v)]
        out[m] = {"mean": float(v.mean()) if len(v) else float("nan"),
                  "std": float(v.std()) if len(v) else float("nan"), "n": int(len(v))}  # fmt: skip
        seeds = sorted({r["seed"] for r in rows if "seed" in r})
        per_seed = [np.array([r[m] for r in rows if r.get("seed") == s], float) for s in seeds]
        means = np.array([x[np.isfinite(x)].mean() for x in per_seed if np.isfinite(x).any()])
        if len(means):
            _, lo, hi = mean_ci(means, MIN_CI_SEEDS)
            out[m].update(seed_means=[float(x) for x in means], ci95=[float(lo), float(hi)],
                          half_width=float((hi - lo) / 2))  # NaN (JSON null) below MIN_CI_SEEDS seeds
    return out


def evaluate_protocol(run: LoadedRun, protocol: str, out_dir: Path,
                      rewards: tuple[str, ...] = ("dense", "sparse"), seeds: tuple[int, ...] = (0, 1, 2),
                      steps: int = 200, scale: float = 1.0, random_baseline: bool = False,
                      num_random: int = 20, min_distance: float = 0.0) -> dict:  # fmt: skip
    """Run a protocol; writes the outputs listed in the module docstring and returns the summary.
    They are written together (``_staged``): a failure (a full disk, a kill) leaves the previous
    evaluation's outputs in ``out_dir`` whole, never new ones beside old ones."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with _staged(out_dir) as stage:
        return _evaluate_protocol(run, protocol, stage, rewards, seeds, steps, scale, random_baseline,
                                  num_random, min_distance)  # fmt: skip


@contextlib.contextmanager
def _staged(out_dir: Path):
    """A new staging directory in ``out_dir`` for one evaluation's outputs, each written there
    atomically; on success they are renamed into ``out_dir`` (summary.json last: renames take no
    space, so a full disk stops an evaluation before any of its outputs is moved in) and the stage
    is removed; on any failure the stage is removed and ``out_dir`` keeps what it had."""
    stage = out_dir / f".evaluate.{uuid.uuid4().hex[:12]}.tmp"
    stage.mkdir()
    try:
        yield stage
        names = sorted((p.name for p in stage.iterdir()), key=lambda n: n == "summary.json")
        for name in names:
            os.replace(stage / name, out_dir / name)  # a link at the destination is replaced
    except OSError as e:  # name the output, not its staged copy (the disk-full line)
        staged = getattr(e, "path", None) or e.filename
        if isinstance(staged, str) and Path(staged).parent == stage:
            if hasattr(e, "path"):
                e.path = str(out_dir / Path(staged).name)
            else:
                e.filename = str(out_dir / Path(staged).name)
        raise
    finally:
        shutil.rmtree(stage, ignore_errors=True)


def _evaluate_protocol(run: LoadedRun, protocol: str, stage: Path, rewards, seeds, steps, scale,
                       random_baseline, num_random, min_distance) -> dict:  # fmt: skip
    goals = goal_set(protocol, num_random=num_random, min_distance=min_distance) * scale
    cfg = run.models.cfg
    method = method_for(cfg)
    if method.own_reward is not None:  # a policy trained for one reward: evaluated with it
        rewards = (method.own_reward(cfg),)
    if random_baseline and method.no_skills and not isinstance(method.navigator, str):
        raise ConfigError(f"--random-baseline (random skills) needs a skills run; this is a "
                          f"{cfg.algorithm} run")  # fmt: skip
    modes = [method.acts_by]
    modes += ["random-skills"] if random_baseline else []
    arena = cfg.arena_size if cfg.env == "point-mass" else None
    rows: list[dict] = []
    for reward in rewards:
        for mode in modes:
            for seed in seeds:
                res = navigate(run, goals, sparse=reward != "dense", steps=steps, seed=seed,
                               random_skills=mode == "random-skills",
                               sparse_reward="unit" if reward == "sparse-unit" else "released")  # fmt: skip
                for g, m in zip(goals, res.metrics, strict=True):
                    rows.append({"protocol": protocol, "reward": reward, "mode": mode, "seed": seed,
                                 "goal_x": g[0], "goal_y": g[1],
                                 "goal_distance": float(np.linalg.norm(g)), **m})  # fmt: skip
                if seed == seeds[0]:
                    plot_navigation(res.positions, goals, stage / f"trajectories_{reward}_{mode}.png",
                                    f"{protocol}, {reward} reward, {mode} (seed {seed})",
                                    REACH_RADIUS, arena=arena)  # fmt: skip
    reach = skills_reach(run, steps, seed=seeds[0])  # None: a run with no skills
    speed = None if reach is None else reach["median_speed"]
    if speed is not None:
        for r in rows:
            r["delta_floor"] = speed_floor_delta(r["goal_distance"], speed, steps)
    write_csv(stage / "episodes.csv", list(rows[0]), rows)
    summary = {"protocol": protocol, "steps": steps, "scale": scale, "seeds": list(seeds),
               "goals": goals.tolist(), "results": {}}  # fmt: skip
    if reach is not None:
        summary.update(reach)  # median_speed, coverage
    for reward in rewards:
        for mode in modes:
            sel = [r for r in rows if r["reward"] == reward and r["mode"] == mode]
            summary["results"][f"{reward}/{mode}"] = aggregate(sel)
            if speed is not None:
                summary["results"][f"{reward}/{mode}"]["delta_floor"] = float(np.mean([r["delta_floor"]
                                                                                       for r in sel]))
    _delta_vs_distance(rows, stage)
    write_text(stage / "summary.json", dumps(summary, indent=2))
    return summary


def _delta_vs_distance(rows: list[dict], out_dir: Path) -> None:
    """Delta's mean and std per goal distance: points with error bars, joined by lines only for
    the distance sweep (made for it; elsewhere a distance may hold a single goal)."""
    dist = np.array([round(r["goal_distance"], 1) for r in rows])
    xs = np.unique(dist)
    curves, table = {}, []
    for key in sorted({(r["reward"], r["mode"]) for r in rows}):
        sel = np.array([(r["reward"], r["mode"]) == key for r in rows])
        deltas = np.array([r["delta"] for r in rows])
        mean = np.array([deltas[sel & (dist == x)].mean() for x in xs])
        std = np.array([deltas[sel & (dist == x)].std() for x in xs])
        curves["/".join(key)] = (mean, std)
        n = [len({(r["goal_x"], r["goal_y"]) for r, d in zip(rows, dist, strict=True) if d == x}) for x in xs]
        table += [{"reward": key[0], "mode": key[1], "goal_distance": x, "delta_mean": m, "delta_std": s,
                   "goals": k} for x, m, s, k in zip(xs, mean, std, n, strict=True)]  # fmt: skip
    sweep = rows[0]["protocol"] == "distance-sweep"
    plot_points(xs, curves, out_dir / "delta_vs_distance.png", "goal distance (m)", "Delta (lower is better)",
                "Delta per goal distance (mean +- std over goals and seeds)", joined=sweep)  # fmt: skip
    write_csv(out_dir / "delta_vs_distance.csv", list(table[0]), table)


def along_checkpoints(run_dir: Path) -> list[Path]:
    """What ``evaluate_along`` evaluates: the kept checkpoints of the run (``--keep-every``), oldest
    first, then its newest rotating checkpoint unless a kept one has its iteration. ConfigError
    (one line) when the run kept none."""
    kept = list_kept(run_dir)
    if not kept:
        raise ConfigError(f"--along: {run_dir} has no kept checkpoints in checkpoints/kept/ (train it "
                          "with --keep-every STEPS)")  # fmt: skip
    newest = list_checkpoints(run_dir)[:1]
    iterations = {int(CKPT_RE.search(p.name).group(1)) for p in kept}
    return kept + [p for p in newest if int(CKPT_RE.search(p.name).group(1)) not in iterations]


def training_seconds(run_dir: Path) -> tuple[np.ndarray, np.ndarray] | None:
    """(env_steps, estimated training seconds up to that row) of the rows of a run's metrics.csv,
    or None without one (or without ``env_steps_per_s``). The loop does not log its per-iteration
    time; each row's is estimated as the env steps it collected (its env_steps less the previous
    row's; the first row: the second row's difference) over its ``env_steps_per_s``, so the
    estimate counts collection and updates, not evaluation, checkpoints or the initial
    collection; a row slower than 5x the median (a paused or suspended process) counts as the
    median. Rows are read by column name, so a run resumed across a change of columns reads too."""
    path = Path(run_dir) / "metrics.csv"
    try:  # a regular file of bounded size (a FIFO, a link, binary bytes or a huge line: no estimate)
        text = read_text(path, MAX_METRICS_BYTES)
        rows = [(r.get("env_steps"), r.get("env_steps_per_s"))  # by name: a row longer than an older
                for r in csv.DictReader(io.StringIO(text, newline=""))]  # header still reads
    except (OSError, UnicodeDecodeError, csv.Error):
        return None
    try:
        pairs = np.array([(float(a), float(b) if b else np.nan) for a, b in rows if a], float)
    except (TypeError, ValueError):
        return None
    if len(pairs) < 2:
        return None
    steps, rate = pairs[:, 0], pairs[:, 1]
    collected = np.diff(steps, prepend=steps[0] - (steps[1] - steps[0]))
    dt = np.where(np.isfinite(rate) & (rate > 0), collected / np.where(rate > 0, rate, 1.0), 0.0)
    med = float(np.median(dt))
    return steps, np.cumsum(np.minimum(dt, 5 * med))


def _hours_at(seconds: tuple[np.ndarray, np.ndarray] | None, env_steps: int) -> float | None:
    if seconds is None:
        return None
    steps, cum = seconds
    upto = np.flatnonzero(steps <= env_steps)
    return round(float(cum[upto[-1]]) / 3600, 7) if len(upto) else 0.0  # 0.4 ms: a tiny run is > 0


def evaluate_along(run_dir: Path, protocol: str, out_dir: Path | None = None,
                   rewards: tuple[str, ...] = ("dense", "sparse"), seeds: tuple[int, ...] = (0, 1, 2),
                   steps: int = 200, scale: float = 1.0, random_baseline: bool = False,
                   num_random: int = 20, checkpoints: list[Path] | None = None,
                   log: Callable[[str], None] | None = None) -> dict:  # fmt: skip
    """``evaluate_protocol`` on every checkpoint along a run (``along_checkpoints``, or the given
    ``checkpoints`` files of that run), and the curve: in ``OUT = RUN/eval/along-<protocol>/``,

    - ``curve.csv``: one row per checkpoint and result (reward/mode): iteration, env_steps,
      train_hours, delta_mean, delta_std, reached (fraction of episodes), delta_floor, episodes,
      and the checkpoint's median_speed and coverage (``dads.zero_shot.skills_reach``);
    - ``curve.json``: the same per checkpoint, with its cache key and the protocol options;
    - ``curve.png``: Delta (with the speed floor) and reached against env steps, and against
      training hours when metrics.csv gives them (``training_seconds``: an estimate from its
      ``env_steps_per_s``, collection and updates only);
    - ``<checkpoint>/``: each checkpoint's own protocol outputs (``evaluate_protocol``).

    A checkpoint already in curve.json with the same key (its path in the run's checkpoints/,
    its mtime and the protocol options) is not evaluated again; checkpoints no longer there drop
    out of the curve. Returns the curve with ``evaluated`` (checkpoints evaluated by this call) and
    ``reused``.

    Beside a run still training: a checkpoint that vanished before or while it was read (the
    rotation deleted it) is skipped with a line on ``log``; a rotating one is replaced by the
    run's newest rotating checkpoint then (up to ``RELIST`` times). Each evaluated checkpoint is
    saved to curve.json at once (atomically), so a killed evaluation loses only the checkpoint it
    was evaluating and the next call reuses the others; a torn or damaged curve.json is
    recomputed (one warning). SIGINT and SIGTERM stop it after the checkpoint being evaluated
    (``Interrupted``: exit 130 / 143, its rows saved)."""
    from dads.run_dir import INTERRUPT_EXIT, stop_on_signals

    run_dir = Path(run_dir)
    paths = list(checkpoints) if checkpoints is not None else along_checkpoints(run_dir)
    out = Path(out_dir) if out_dir is not None else run_dir / "eval" / f"along-{protocol}"
    out.mkdir(parents=True, exist_ok=True)
    options = {"protocol": protocol, "rewards": list(rewards), "seeds": list(seeds), "steps": steps,
               "scale": scale, "random_baseline": random_baseline, "num_random": num_random}  # fmt: skip
    cache_path = out / "curve.json"
    by_key = {c["key"]: c for c in _read_cache(cache_path)}
    seconds = training_seconds(run_dir)
    entries, evaluated, seen = [], 0, set()
    say = log or (lambda m: None)
    with stop_on_signals() as stop:
        queue = [Path(p) for p in paths]
        kept_iterations = {int(CKPT_RE.search(p.name).group(1)) for p in queue if p.parent.name == "kept"}
        relisted = 0
        while queue:
            path = queue.pop(0)
            name, sub = _along_name(run_dir, out, path)
            if name in seen:
                continue
            entry = None
            try:
                key = f"{name}@{path.stat().st_mtime_ns}|{json.dumps(options, sort_keys=True)}"
                entry = by_key.get(key)
                if entry is None:
                    entry = _evaluate_one(run_dir, path, key, name, sub, protocol, rewards, seeds, steps,
                                          scale, random_baseline, num_random)  # fmt: skip
                    evaluated += 1
                    say(f"{name}: {entry['env_steps']} env steps, " + ", ".join(
                        f"{k} Delta {v['delta_mean']:.3f}" for k, v in entry["results"].items()))  # fmt: skip
                    by_key[key] = entry
                    _write_cache(cache_path, run_dir, options, list(by_key.values()))  # saved as it goes
            except (FileNotFoundError, CheckpointError):
                if path.exists():
                    raise
                say(f"{name}: the checkpoint vanished (rotated away by the run training): skipped")
                newest = [p for p in list_checkpoints(run_dir)[:1]
                          if int(CKPT_RE.search(p.name).group(1)) not in kept_iterations]
                if path.parent == checkpoint_dir(run_dir) and newest and relisted < RELIST:
                    relisted += 1
                    queue.insert(0, newest[0])
            if entry is not None:
                seen.add(name)
                entries.append({**entry, "train_hours": _hours_at(seconds, entry["env_steps"])})
            if stop.signum is not None and queue:
                raise Interrupted(f"interrupted: {len(entries)} checkpoint evaluations saved in "
                                  f"{cache_path}; the same command goes on from there",
                                  INTERRUPT_EXIT[stop.signum])  # fmt: skip
    entries.sort(key=lambda e: (e["env_steps"], e["iteration"]))
    table = [{"checkpoint": e["checkpoint"], "iteration": e["iteration"], "env_steps": e["env_steps"],
              "train_hours": e["train_hours"], "result": k, **v, "median_speed": e.get("median_speed"),
              "coverage": e.get("coverage")}
             for e in entries for k, v in e["results"].items()]  # fmt: skip
    columns = ["checkpoint", "iteration", "env_steps", "train_hours", "result", "delta_mean", "delta_std",
               "reached", "delta_floor", "episodes", "median_speed", "coverage"]  # fmt: skip
    write_csv(out / "curve.csv", columns, table, lineterminator="\r\n")
    curve = _write_cache(cache_path, run_dir, options, entries, evaluated=evaluated,
                         reused=len(entries) - evaluated)  # fmt: skip
    _plot_along(entries, out / "curve.png", f"{protocol} along {run_dir.name}")
    return curve


RELIST = 5
"""How many times ``evaluate_along`` takes the run's newest rotating checkpoint in place of one
that vanished."""
MAX_CACHE_BYTES = 64 << 20
"""curve.json holds a few KB per checkpoint."""


def _along_name(run_dir: Path, out: Path, path: Path) -> tuple[str, Path]:
    """A checkpoint's name in the curve and its output directory: kept/ckpt_000010.npz,
    ckpt_000012.npz; a file elsewhere: its absolute path."""
    try:
        name = path.resolve().relative_to(checkpoint_dir(run_dir).resolve()).as_posix()
        return name, out / name.replace("/", "_").removesuffix(".npz")
    except ValueError:
        return str(path.resolve()), out / f"{path.parent.name}_{path.stem}"


def _evaluate_one(run_dir: Path, path: Path, key: str, name: str, sub: Path, protocol: str, rewards, seeds,
                  steps, scale, random_baseline, num_random) -> dict:  # fmt: skip
    run = load_run(run_dir, checkpoint=path)
    summary = evaluate_protocol(run, protocol, sub, rewards, seeds, steps, scale, random_baseline, num_random)
    results = {k: {"delta_mean": v["delta"]["mean"], "delta_std": v["delta"]["std"],
                   "reached": v["reached"]["mean"], "episodes": v["reached"]["n"],
                   "delta_floor": v.get("delta_floor")}
               for k, v in summary["results"].items()}  # fmt: skip
    return {"key": key, "checkpoint": name, "iteration": int(run.meta["iteration"]),
            "env_steps": int(run.meta["env_steps"]), "median_speed": summary.get("median_speed"),
            "coverage": summary.get("coverage"), "results": results}  # fmt: skip


_ENTRY_FIELDS = {"key": str, "checkpoint": str, "iteration": int, "env_steps": int, "results": dict}


def _read_cache(path: Path) -> list[dict]:
    """The entries of a curve.json; a torn, damaged or foreign one (or a FIFO, a link) warns and
    counts as none (everything is recomputed); entries without their fields are dropped."""
    if not os.path.lexists(path):
        return []
    try:
        data = json.loads(read_text(path, MAX_CACHE_BYTES))
        entries = data.get("checkpoints", []) if isinstance(data, dict) else None
        if not isinstance(entries, list):
            raise ValueError("no list of checkpoints")
    except (OSError, ValueError, RecursionError) as e:  # JSONDecodeError, UnicodeDecodeError: ValueErrors
        warnings.warn(f"{path} is damaged ({type(e).__name__}: {str(e)[:80]}): every checkpoint is "
                      "evaluated again", stacklevel=3)  # fmt: skip
        return []
    return [e for e in entries if isinstance(e, dict) and all(
        isinstance(e.get(k), t) and not isinstance(e.get(k), bool) for k, t in _ENTRY_FIELDS.items())]


def _write_cache(path: Path, run_dir: Path, options: dict, entries: list[dict], **counts: int) -> dict:
    """curve.json, atomically: its ``entries`` (those of a call so far while it runs, then the
    curve's), with the counts of the finished call."""
    curve = {"run": str(run_dir), "options": options, "checkpoints": entries, **counts}
    write_text(path, dumps(curve, indent=2))
    return curve


def _plot_along(entries: list[dict], path: Path, title: str) -> None:
    xs = {"env steps (M)": np.array([e["env_steps"] for e in entries], float) / 1e6}
    if entries and all(e["train_hours"] is not None for e in entries):
        xs["training hours (estimated)"] = np.array([e["train_hours"] for e in entries], float)
    labels = list(dict.fromkeys(k for e in entries for k in e["results"]))

    def series(label, field):
        return np.array([e["results"].get(label, {}).get(field, np.nan) for e in entries], float)

    curves = {k: (series(k, "delta_mean"), series(k, "reached")) for k in labels}
    floors = [series(k, "delta_floor") for k in labels]
    floor = next((f for f in floors if np.isfinite(f).any()), None)
    plot_along_curve(xs, curves, floor, path, title)
