"""``dads sweep``: a grid of configs x seeds as Ray Tune trials, and ``dads sweep --report``.

Each trial is an ordinary run directory ``DIR/<name>/`` written by our trainer (config, metrics,
TensorBoard, checkpoints), so ``dads plan/evaluate/analyze`` work on it. Ray Tune schedules the
trials (this machine by default, a Ray cluster with ``--address``), receives every metrics row as
it is written (``trainer.train(on_row=...)``), and retries a trial whose worker dies
(``FailureConfig``); the retried trial continues from its newest checkpoint
(``trainer.train_to_budget``), not from zero. Running the same command again on DIR trains only
the trials that are not finished; when every trial is, Ray is not even started.

A trial's config is the ``--preset`` with the ``--set`` values, the trial's grid point and its
seed. ``--set algorithm=gcrl|mbrl|hierarchical`` trains that baseline with its own defaults (as
``dads gcrl|mbrl|hierarchical`` would; the preset then gives only the env).

The core package never imports Ray (the ``sweep`` extra): it is imported here only when trials
run, and ``--report`` needs none. ``DIR/sweep.json`` records the sweep; ``DIR/.tune/`` is Ray
Tune's own bookkeeping of the latest invocation (replaced each time; our run directories are the
record).
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import json
import math
import os
import re
import shutil
import signal
import socket
import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dads.config import PRESETS, ConfigError, TrainConfig, preset_config
from dads.jsonio import dumps
from dads.method import get_method, method_configs
from dads.run_files import load_config_file
from dads.safe_io import write_csv, write_text
from dads.statistics import MIN_CI_SEEDS, iqm, mean_ci

SWEEP_FILE = "sweep.json"
TUNE_DIR = ".tune"
IGNORED_ON_RERUN = ("total_env_steps", "progress", "run_dir")
"""Config fields a re-run may change on an existing trial (a larger budget extends it; the sweep's
directory may have moved)."""
RESERVED = {"seed": "--seeds", "run_dir": "--run-dir"}
MISSING_RAY = "dads sweep needs Ray Tune, the 'sweep' extra: pip install -e '.[sweep]'"


# ---- the sweep's specification -----------------------------------------------------------------
def parse_seeds(text: str) -> tuple[int, ...]:
    """``"0-4"`` -> 0..4, ``"0,2,5"``, ``"3"``; ConfigError (one line) for anything else."""
    t = str(text).strip()
    try:
        if re.fullmatch(r"\d+-\d+", t):
            a, b = map(int, t.split("-"))
            seeds = tuple(range(a, b + 1))
        else:
            seeds = tuple(int(x) for x in t.split(","))
            if any(s < 0 for s in seeds):
                raise ValueError
    except ValueError:
        raise ConfigError(f"--seeds takes A-B or a comma list of integers >= 0, got {t!r}") from None
    if not seeds:
        raise ConfigError(f"--seeds {t}: the range is empty")
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds {t}: a seed is repeated")
    return seeds


def _field_types() -> dict[str, str]:
    """Every field a trial may set, flat: TrainConfig's and every method's own (``Method.config``)."""
    types: dict[str, str] = {}
    for cls in (TrainConfig, *method_configs().values()):
        types.update({f.name: str(f.type) for f in dataclasses.fields(cls) if f.init and f.name != "method"})
    return types


def _typed(name: str, text: str, flag: str) -> Any:
    typ = _field_types()[name]
    try:
        if typ == "bool":
            low = text.strip().lower()
            if low not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError
            return low in ("true", "1", "yes")
        return {"int": int, "float": float}.get(typ, str)(text)
    except ValueError:
        raise ConfigError(f"{flag} {name}: {text!r} is not a {typ}") from None


def parse_assignment(item: str, flag: str) -> tuple[str, list[Any]]:
    """``field=v`` (``--set``) or ``field=v1,v2,...`` (``--grid``) -> (field, typed values)."""
    name, sep, rhs = item.partition("=")
    name = name.strip().replace("-", "_")
    if not sep or not name:
        raise ConfigError(f"{flag} takes FIELD=VALUE{',VALUE...' if flag == '--grid' else ''}, got {item!r}")
    if name in RESERVED:
        raise ConfigError(f"{flag} {name}: use {RESERVED[name]}")
    if name not in _field_types():
        raise ConfigError(f"{flag} {item}: unknown field {name!r} (the fields are `dads train`'s flags)")
    parts = rhs.split(",") if flag == "--grid" else [rhs]
    if flag == "--grid" and not any(p.strip() for p in parts):
        raise ConfigError(f"--grid {item}: no values")
    if flag == "--grid" and any(not p.strip() for p in parts):
        raise ConfigError(f"--grid {item}: an empty value")
    values = list(dict.fromkeys(_typed(name, p.strip(), flag) for p in parts))
    return name, values


def trial_config(preset: str, values: dict[str, Any]) -> TrainConfig:
    """The validated TrainConfig of one trial: ``preset`` with ``values`` (``--set``, the grid
    point, seed, run_dir); a baseline ``algorithm`` takes its own defaults and the preset's env."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    values = dict(values)
    method = get_method(values.get("algorithm", PRESETS[preset].get("algorithm", "dads")))
    env = values.pop("env", PRESETS[preset]["env"])
    cfg = method.defaults(env, values) if method.defaults else preset_config(preset, env=env, **values)
    return cfg.validate()


def trial_name(point: dict[str, Any], seed: int) -> str:
    """``hidden=64_num_alt_skills=100_seed=0``: the grid point and seed, safe as a file name."""
    parts = [f"{k}={v}" for k, v in point.items()] + [f"seed={seed}"]
    return re.sub(r"[^A-Za-z0-9._=+-]", "-", "_".join(parts))


@dataclass(frozen=True)
class Trial:
    name: str
    point: dict[str, Any]
    seed: int
    cfg: TrainConfig


@dataclass
class Sweep:
    """Configs x seeds: every grid point (the product of ``grid``'s values) with every seed."""

    preset: str
    seeds: tuple[int, ...]
    grid: dict[str, list[Any]]
    fixed: dict[str, Any]
    run_dir: Path

    @classmethod
    def from_args(cls, preset: str, seeds: str, grid: list[str], sets: list[str], run_dir: str) -> Sweep:
        g: dict[str, list[Any]] = {}
        for item in grid:
            name, values = parse_assignment(item, "--grid")
            if name in g:
                raise ConfigError(f"--grid {name} is given twice")
            g[name] = values
        fixed: dict[str, Any] = {}
        for item in sets:
            name, (value,) = parse_assignment(item, "--set")
            if name in g:
                raise ConfigError(f"{name} is both in --grid and --set")
            fixed[name] = value
        sweep = cls(preset, parse_seeds(seeds), g, fixed, Path(run_dir))
        sweep.trials()  # every trial's config validates before anything runs
        return sweep

    def trials(self) -> list[Trial]:
        out = []
        for combo in itertools.product(*self.grid.values()):
            point = dict(zip(self.grid, combo, strict=True))
            for seed in self.seeds:
                name = trial_name(point, seed)
                values = {**self.fixed, **point, "seed": seed, "progress": False,
                          "run_dir": str((self.run_dir / name).absolute())}  # fmt: skip
                if values.get("skills_run"):  # trials run in Tune's trial directories: no relative paths
                    values["skills_run"] = str(Path(values["skills_run"]).resolve())
                try:
                    cfg = trial_config(self.preset, values)
                except ConfigError as e:
                    raise ConfigError(f"trial {name}: {e}") from None
                out.append(Trial(name, point, seed, cfg))
        if len({t.name for t in out}) != len(out):
            raise ConfigError("two grid points have the same trial name; use values that differ as text")
        return out

    def to_json(self) -> str:
        return dumps({"preset": self.preset, "seeds": list(self.seeds), "grid": self.grid,
                      "set": self.fixed, "trials": [t.name for t in self.trials()]})  # fmt: skip


def check_existing(trials: list[Trial]) -> None:
    """A trial whose run directory already holds a run with another config (other than a new
    budget) is refused: the sweep would otherwise resume a different experiment. A field its
    config.json lacks (written before the field existed) counts as its default, as on resume."""
    for t in trials:
        path = Path(t.cfg.run_dir) / "config.json"
        if not path.is_file():
            continue
        try:  # the reader of resume: fields an older file lacks take their defaults
            saved = load_config_file(path).flat()
        except ConfigError as e:
            raise ConfigError(f"{e}; move that run away") from None
        new = t.cfg.flat()
        for k in sorted(new):
            if k not in IGNORED_ON_RERUN and saved.get(k) != new[k]:
                raise ConfigError(f"{t.cfg.run_dir} holds a run with {k}={saved.get(k)!r}, this sweep asks "
                                  f"for {new[k]!r}; use another --run-dir")  # fmt: skip


# ---- running it on Ray Tune ---------------------------------------------------------------------
def _trainable(config: dict) -> None:
    """One trial, on a Ray worker: the run brought to its budget, every metrics row reported."""
    from ray import tune

    from dads.jax_cache import enable
    from dads.trainer import train_to_budget

    enable()  # the CLI's compilation cache on this worker too: a retried trial loads, not compiles

    def report(row: dict) -> None:
        tune.report({k: float(v) for k, v in row.items() if isinstance(v, int | float)})

    train_to_budget(TrainConfig.from_dict(config["trial"]["cfg"]), on_row=report)


def _connect(ray, address: str | None) -> None:
    """``ray.init``: a local instance when ``address`` is None, else the cluster at ``address``
    (``auto`` or HOST:PORT); ConfigError (one line) when it cannot be reached."""
    kw = dict(include_dashboard=False, log_to_driver=False, logging_level="ERROR")
    if address is None:
        ray.init(**kw)
        return
    hint = "start one with `ray start --head` or leave --address out to run on this machine"
    if address != "auto":
        host, sep, port = address.rpartition(":")
        if not sep or not host or not port.isdigit():
            raise ConfigError(f"--address takes auto or HOST:PORT, got {address!r}")
        try:
            socket.create_connection((host, int(port)), timeout=5).close()
        except OSError as e:
            reason = e.strerror or str(e)
            raise ConfigError(f"--address {address}: no Ray cluster reachable ({reason}); {hint}") from None
    try:
        ray.init(address=address, **kw)
    except (ConnectionError, RuntimeError, ValueError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(f"--address {address}: no Ray cluster reachable ({first}); {hint}") from None


def run_sweep(sweep: Sweep, address: str | None = None, cpus_per_trial: float = 1.0,
              gpus_per_trial: float = 0.0, max_concurrent: int | None = None, max_failures: int = 3,
              log: Callable[[str], None] = print) -> dict[str, Any]:  # fmt: skip
    """Run every trial of ``sweep`` that is not finished as a Ray Tune trial; returns
    {"trials", "finished_before", "trained", "retries", "failed"} (names)."""
    from dads.trainer import run_state

    if cpus_per_trial <= 0 or gpus_per_trial < 0:
        raise ConfigError("--cpus-per-trial must be > 0 and --gpus-per-trial >= 0")
    if max_concurrent is not None and max_concurrent < 1:
        raise ConfigError(f"--max-concurrent must be >= 1, got {max_concurrent}")
    if max_failures < 0:
        raise ConfigError(f"--max-failures must be >= 0, got {max_failures}")
    trials = sweep.trials()
    check_existing(trials)
    todo = [t for t in trials if run_state(t.cfg) != "finished"]
    result: dict[str, Any] = {"trials": [t.name for t in trials],
                              "finished_before": [t.name for t in trials if t not in todo],
                              "trained": [], "retries": {}, "failed": {}}  # fmt: skip

    def write_spec() -> None:
        try:
            sweep.run_dir.mkdir(parents=True, exist_ok=True)
            write_text(sweep.run_dir / SWEEP_FILE, sweep.to_json())
        except OSError as e:
            raise ConfigError(f"cannot write --run-dir {sweep.run_dir}: {e.strerror}") from None

    if not todo:
        write_spec()
        log(f"every one of the {len(trials)} trials is finished: nothing to train")
        return result
    try:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"  # ours (_stop_on_signals): exit 130, Ray shut down
        import ray
        from ray import tune
    except ImportError:
        raise ConfigError(MISSING_RAY) from None

    reaper = _start_reaper()  # before ray.init: whatever Ray starts here dies with this process
    # stdout is the caller's (the CLI's JSON result): what Ray prints there while connected (Tune's
    # messages, and from a thread at any moment the errors published to every driver, such as a
    # lost node's "Raylet is terminated") goes to stderr until ray.shutdown has joined that thread
    quiet = contextlib.redirect_stdout(sys.stderr)
    quiet.__enter__()
    try:
        _connect(ray, address)
    except BaseException:
        quiet.__exit__(None, None, None)
        _stop_reaper(reaper)
        raise
    previous, stopped = _stop_on_signals(sweep.run_dir)  # after ray.init, which sets its own SIGTERM handler
    try:
        have = ray.cluster_resources()
        for kind, want in (("CPU", cpus_per_trial), ("GPU", gpus_per_trial)):
            if want > have.get(kind, 0):
                raise ConfigError(f"--{kind.lower()}s-per-trial {want:g}: the Ray cluster has "
                                  f"{have.get(kind, 0):g} {kind}s")  # fmt: skip
        write_spec()
        by_name = {t.name: t for t in todo}

        class Signalled(tune.Stopper):  # every trial ends at its next step once a signal came
            def __call__(self, trial_id, result):
                return "signum" in stopped

            def stop_all(self):
                return "signum" in stopped

        class Progress(tune.Callback):
            def on_trial_start(self, iteration, trials, trial, **info):
                log(f"start  {trial.config['trial']['name']}")

            def on_trial_recover(self, iteration, trials, trial, **info):
                name = trial.config["trial"]["name"]
                result["retries"][name] = result["retries"].get(name, 0) + 1
                log(f"retry  {name}: its worker died; it continues from its newest checkpoint")

            def on_trial_complete(self, iteration, trials, trial, **info):
                log(f"done   {trial.config['trial']['name']}")

        shutil.rmtree(sweep.run_dir / TUNE_DIR, ignore_errors=True)
        params = [{"name": t.name, "cfg": dataclasses.asdict(t.cfg)} for t in todo]
        tuner = tune.Tuner(
            tune.with_resources(_trainable, {"cpu": cpus_per_trial, "gpu": gpus_per_trial}),
            param_space={"trial": tune.grid_search(params)},
            tune_config=tune.TuneConfig(max_concurrent_trials=max_concurrent,
                                        trial_name_creator=lambda tr: tr.config["trial"]["name"],
                                        trial_dirname_creator=lambda tr: tr.config["trial"]["name"]),
            run_config=tune.RunConfig(name=TUNE_DIR, storage_path=str(sweep.run_dir.absolute()), verbose=0,
                                      failure_config=tune.FailureConfig(max_failures=max_failures),
                                      callbacks=[Progress()], stop=Signalled()),
        )  # fmt: skip
        results = tuner.fit()
        check_stopped(stopped, sweep.run_dir)
        for r in results:
            name = r.config["trial"]["name"]
            if r.error is not None or run_state(by_name[name].cfg) != "finished":
                lines = str(r.error or "did not reach its budget").strip().splitlines()
                where = sweep.run_dir / TUNE_DIR / name / "error.txt"
                result["failed"][name] = (lines[-1] if lines else type(r.error).__name__) + (
                    f" (traceback: {where})" if where.is_file() else "")  # fmt: skip
            else:
                result["trained"].append(name)
    finally:
        ray.shutdown()  # every Ray process this sweep started (raylet, GCS, agents, workers) ends here
        quiet.__exit__(None, None, None)
        _stop_reaper(reaper)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    return result


_REAPER = r"""
import os, select, signal, sys
driver, me, seen = os.getppid(), os.getpid(), {}
def start(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[19]
    except OSError:
        return None
def scan():
    parent = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    parent[int(name)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                pass
    for pid in parent:
        p, hops = pid, 0
        while p in parent and p != driver and hops < 64:
            p, hops = parent[p], hops + 1
        if p == driver and pid not in (driver, me) and pid not in seen:
            seen[pid] = start(pid)
while True:
    if select.select([sys.stdin], [], [], 0.5)[0] and not os.read(sys.stdin.fileno(), 1):
        break  # the driver closed its end: it ended, normally or killed
    scan()
for pid, t in seen.items():
    if t is not None and start(pid) == t:  # still the same process (no pid reused)
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
"""
"""The reaper's program (``_start_reaper``): every 0.5 s it records the descendants of the sweep's
process (the Ray processes ``ray.init`` starts: raylet, GCS, DashboardAgent, RuntimeEnvAgent,
workers); when that process ends, however (its end of a pipe closes, even on SIGKILL), it
SIGKILLs each of them still alive. Linux (/proc); elsewhere it does nothing."""


def _start_reaper():
    """The reaper process of this sweep (``_REAPER``), or None where there is no /proc."""
    import subprocess

    if not os.path.isdir("/proc/self"):
        return None
    return subprocess.Popen([sys.executable, "-S", "-c", _REAPER], stdin=subprocess.PIPE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)


def _stop_reaper(reaper) -> None:
    """Close the reaper's pipe (it kills what Ray left, then exits) and wait for it."""
    if reaper is None:
        return
    with contextlib.suppress(OSError):
        reaper.stdin.close()
    with contextlib.suppress(Exception):
        reaper.wait(timeout=10)


def _stop_on_signals(run_dir: Path) -> tuple[dict, dict]:
    """SIGINT and SIGTERM stop the sweep: the handler only records the signal (raising inside Ray's
    C calls would tear them: a SystemError); Tune's stopper (``Signalled`` in ``run_sweep``) then
    ends every trial at its next step, ``fit`` returns, and ``check_stopped`` raises ``Interrupted``
    (exit 130 / 143, one line) before ``run_sweep``'s ``finally`` shuts Ray down, so no Ray process
    stays. Tune's own SIGINT handler (a graceful stop reported as failed trials, exit 1) is turned
    off (``TUNE_DISABLE_SIGINT_HANDLER``). Each trial keeps its checkpoints: the same command again
    continues them. A second signal takes the default action (the process ends at once). Returns
    (the handlers replaced: none outside the main thread, the record {"signum": N})."""
    got: dict = {}
    if threading.current_thread() is not threading.main_thread():
        return {}, got

    def stop(signum, frame):
        got.setdefault("signum", signum)
        for s in (signal.SIGINT, signal.SIGTERM):  # a second signal: at once
            signal.signal(s, signal.SIG_DFL if s == signal.SIGTERM else signal.default_int_handler)

    return {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}, got


def check_stopped(got: dict, run_dir: Path) -> None:
    """``Interrupted`` when ``_stop_on_signals`` recorded a signal."""
    from dads.errors import Interrupted

    if "signum" in got:
        signum = got["signum"]
        raise Interrupted(f"interrupted ({signal.Signals(signum).name}): the sweep stopped and Ray was shut "
                          f"down; each trial keeps its checkpoints: run the same dads sweep command again "
                          f"to continue ({run_dir})", {signal.SIGINT: 130}.get(signum, 143))  # fmt: skip


# ---- the report -------------------------------------------------------------------------------
def _runs(run_dir: Path) -> list[Path]:
    if not run_dir.is_dir():
        raise ConfigError(f"--report {run_dir}: no such directory")
    runs = sorted(p for p in run_dir.iterdir()
                  if (p / "config.json").is_file() and (p / "metrics.csv").is_file())  # fmt: skip
    if not runs:
        raise ConfigError(f"--report {run_dir}: no run directories (config.json + metrics.csv) in it")
    return runs


def _curve(path: Path, metric: str) -> tuple[np.ndarray, np.ndarray]:
    """(env_steps, value) of the rows of a run where ``metric`` is finite."""
    from dads.metrics import read_metrics

    rows = read_metrics(path)
    if rows and metric not in rows[0]:
        cols = ", ".join(k for k in rows[0] if k not in ("iteration", "env_steps"))
        raise ConfigError(f"--metric {metric}: not a column of {path / 'metrics.csv'} (it has {cols})")
    pts = [(r["env_steps"], r[metric]) for r in rows if math.isfinite(r.get(metric, math.nan))]
    return np.array([p[0] for p in pts], float), np.array([p[1] for p in pts], float)


def _value_order(key: tuple) -> tuple:
    """Sort key of a grid point: each value by its type, numbers numerically (50 before 100),
    then text; None (a field a config lacks) first."""

    def one(v):
        if v is None:
            return (0, 0.0, "")
        if isinstance(v, bool | int | float):
            return (1, float(v), "")
        return (2, 0.0, str(v))

    return tuple(one(v) for v in key)


def report(run_dir: Path, metric: str = "eval_reward", by: list[str] | None = None,
           out: Path | None = None) -> dict[str, Any]:  # fmt: skip
    """One row per grid point (or per value of the ``by`` fields): the final value of ``metric``
    (its last finite entry in each run's metrics.csv) as mean, IQM and 95% bootstrap CI over the
    runs in it (no interval below ``MIN_CI_SEEDS`` seeds: ``ci_valid`` false, none in report.md or
    curves.png; ``ci_low``/``ci_high`` keep the bootstrap's point or min-max); rows sorted by their
    values, numbers numerically; learning curves with bands. Writes report.csv, report.md, report.json and
    curves.png under ``out`` (default DIR/report); returns the rows."""
    from dads.plots import plot_bands

    run_dir = Path(run_dir)
    runs = _runs(run_dir)
    if by is None:
        spec = run_dir / SWEEP_FILE
        by = list(json.loads(spec.read_text())["grid"]) if spec.is_file() else []
    known = set(_field_types())
    for f in by:
        if f.replace("-", "_") not in known:
            raise ConfigError(f"--by {f}: unknown field (TrainConfig fields)")
    by = [f.replace("-", "_") for f in by]
    groups: dict[tuple, list[tuple[str, np.ndarray, np.ndarray]]] = {}
    for p in runs:
        raw = json.loads((p / "config.json").read_text())
        cfg = {**raw, **(raw.get("method") or {})}  # flat: a method's own fields are under "method"
        x, y = _curve(p, metric)
        if len(y):
            groups.setdefault(tuple(cfg.get(f) for f in by), []).append((p.name, x, y))
    if not groups:
        raise ConfigError(f"--metric {metric}: no run under {run_dir} has a value of it yet")
    rows, curves = [], {}
    for key, members in sorted(groups.items(), key=lambda kv: _value_order(kv[0])):
        finals = np.array([y[-1] for _, _, y in members])
        mean, lo, hi = (float(v) for v in mean_ci(finals))
        label = ", ".join(f"{f}={v}" for f, v in zip(by, key, strict=True)) or "all runs"
        rows.append({**dict(zip(by, key, strict=True)), "seeds": len(members),
                     "env_steps": float(np.mean([x[-1] for _, x, _ in members])),
                     "mean": mean, "iqm": float(iqm(finals)), "ci_low": lo, "ci_high": hi,
                     "ci_valid": len(members) >= MIN_CI_SEEDS,
                     "runs": [n for n, _, _ in members]})  # fmt: skip
        common = sorted(set.intersection(*(set(x.tolist()) for _, x, _ in members)))
        if common:
            stack = np.stack([y[np.searchsorted(x, common)] for _, x, y in members])
            m, lo, hi = mean_ci(stack)
            if len(members) < MIN_CI_SEEDS:  # no band
                lo, hi = m, m
            curves[label] = (np.array(common), m, lo, hi)
    out = Path(out) if out is not None else run_dir / "report"
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ConfigError(f"cannot write output directory {out}: {e.strerror}") from None
    cols = [*by, "seeds", "env_steps", "mean", "iqm", "ci_low", "ci_high", "ci_valid"]
    write_csv(out / "report.csv", cols, ({k: f"{v:.6g}" if isinstance(v, float) else v for k, v in r.items()}
                                         for r in rows), extrasaction="ignore")  # fmt: skip
    md = [f"# Sweep report: {run_dir}", "",
          f"Final `{metric}` (last finite value of each run's metrics.csv): mean, interquartile mean and "
          "95% bootstrap confidence interval over the runs of each row (scipy.stats); rows of fewer than "
          f"{MIN_CI_SEEDS} seeds show no interval (over 1 seed it is the point, over 2 their min-max).", "",
          "| " + " | ".join(cols[:-3] + ["95% CI"]) + " |", "|" + "---|" * (len(cols) - 2)]  # fmt: skip
    for r in rows:
        ci = f"[{r['ci_low']:.4g}, {r['ci_high']:.4g}]" if r["ci_valid"] else f"none (< {MIN_CI_SEEDS} seeds)"
        cells = [str(r[c]) for c in by] + [str(r["seeds"]), f"{r['env_steps']:.0f}", f"{r['mean']:.4g}",
                                           f"{r['iqm']:.4g}", ci]  # fmt: skip
        md.append("| " + " | ".join(cells) + " |")
    md += ["", "![learning curves](curves.png)", ""]
    write_text(out / "report.md", "\n".join(md))
    write_text(out / "report.json", dumps({"metric": metric, "by": by, "rows": rows}, indent=2))
    title = f"{run_dir.name}: mean and 95% CI over seeds (no band below {MIN_CI_SEEDS} seeds)"
    plot_bands(None, curves, out / "curves.png", "env steps", metric, title)
    return {"metric": metric, "by": by, "rows": rows, "out": str(out)}


__all__ = ["Sweep", "parse_seeds", "report", "run_sweep", "trial_config"]
