"""The run directory's machinery shared by every training loop (the trainer's and MBRL's own):
checking and locking the directory (a run stopped before its first checkpoint starts over), the
rotation of checkpoints, setting aside what a resume cannot use, the history of resumes, the
summary (rebuilt from metrics.csv when the process that wrote the final checkpoint died before
it), SIGINT/SIGTERM turned into a checkpoint and a clean exit, and the finite checks that stop a
diverged run. docs/reliability.md lists the guarantees."""

from __future__ import annotations

import contextlib
import csv
import datetime
import fcntl
import io
import json
import os
import shutil
import signal
import stat
import sys
import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dads import checkpoint, safe_io
from dads.config import ConfigError, TrainConfig, resume_changes
from dads.errors import DISK_FULL_ERRNOS, DiskFullError, Interrupted, NumericsError
from dads.jsonio import dumps
from dads.metrics import read_metrics, read_metrics_text, truncate_metrics
from dads.run_files import load_config_file, set_aside_corrupt
from dads.runs import CKPT_RE, MODEL_FILE, checkpoint_dir, checkpoint_path, kept_dir, list_checkpoints

KEEP_CHECKPOINTS = 3
"""Checkpoints kept by the rotation (the newest ones)."""


STARTED_FILES = ("config.json", "env_spec.json", "metrics.csv", "tb", "plots", "checkpoints",
                 ".metrics.csv.tmp", ".env_spec.json.tmp", ".config.json.tmp")  # fmt: skip
"""What a training process writes before its first checkpoint (checkpoint 0 follows the initial
collection): cleared when a run stopped before it starts over."""


class Prepared(NamedTuple):
    """The checked and locked run directory (``prepare_run_dir``)."""

    run_dir: Path
    lock: IO
    """The open lock file (the lock is released when it is closed or the process ends)."""
    resume: bool
    """Whether to load the newest checkpoint: False for a new run, and for a ``--resume`` of a
    run stopped before its first checkpoint (it starts over)."""
    changes: dict[str, Any]
    """A resume: the fields it changes from the run's config.json (``config.resume_changes``)."""


def _no_checkpoint_why(run_dir: Path) -> str | None:
    """For a directory without a rotating checkpoint: None if it holds a run stopped before its
    first checkpoint, or nothing of a run (it can start over); else what it holds instead."""
    ckpts = checkpoint_dir(run_dir)
    aside = sorted(p.name for p in ckpts.glob("*.corrupt")) if ckpts.is_dir() else []
    if aside:
        return f"only checkpoints set aside as unreadable ({aside[0]})"
    if (ckpts / "kept").is_dir() and any((ckpts / "kept").iterdir()):
        return "checkpoints/kept but no rotating checkpoint"
    if (run_dir / MODEL_FILE).is_file():
        return f"an exported run ({MODEL_FILE})"
    if (run_dir / "summary.json").is_file():
        return "summary.json (a finished run whose checkpoints are gone)"
    metrics = run_dir / "metrics.csv"
    if os.path.lexists(metrics):
        try:  # a regular file of bounded size (a FIFO is refused, never waited on)
            lines = [ln for ln in read_metrics_text(run_dir).splitlines() if ln.strip()]
            header = next(csv.reader(lines[:1]), [])[:1]
        except (OSError, UnicodeDecodeError, csv.Error):
            return "an unreadable metrics.csv"
        if lines and header != ["iteration"]:
            return "a metrics.csv of no dads run"
        if len(lines) > 1:
            return "a metrics.csv with rows"
    return None


def prepare_run_dir(cfg: TrainConfig, resume: bool) -> Prepared:
    """Check the run directory, create it, and lock it against a second process.

    A new run refuses a directory that holds a run (a checkpoint: ``--resume`` it). A directory
    whose run was stopped before its first checkpoint (killed during the initial collection:
    config.json and a metrics header, nothing to resume from) is not a run: a new run and a
    ``--resume`` both start it over (its files cleared, under the lock, with one warning). Any
    other directory without a checkpoint but with run files (an exported run, a summary, metrics
    rows, set-aside checkpoints) is refused by both, with the same line. A resume that changes a
    field a resume may not change (``config.resume_changes``) is refused before anything is
    written."""
    run_dir = Path(cfg.run_dir)
    changes: dict[str, Any] = {}
    if resume:
        if not (run_dir / "config.json").is_file():
            raise ConfigError(f"--resume {run_dir}: not a dads run directory (no config.json)")
        changes = resume_changes(load_config_file(run_dir / "config.json"), cfg, f"--resume {run_dir}")
    has_run = bool(list_checkpoints(run_dir))
    if has_run and not resume:
        raise ConfigError(f"run directory {run_dir} already holds a run; choose a new --run-dir "
                          "or --resume it")  # fmt: skip
    why = None if has_run else _no_checkpoint_why(run_dir)
    if why is not None:
        raise ConfigError(f"run directory {run_dir} already holds a run ({why}) with no checkpoints to "
                          "resume from; choose a new --run-dir")  # fmt: skip
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        lock = checkpoint.open_nofollow(run_dir / ".lock", "a+")  # held for the whole run; no symlink
    except OSError as e:
        raise ConfigError(f"cannot write run directory {run_dir}: {e.strerror}") from None
    try:  # released by the OS when the process ends, however it ends
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        lock.seek(0)
        holder = lock.read().strip()
        lock.close()
        raise ConfigError(f"run directory {run_dir} is in use by another dads process"
                          + (f" (pid {holder})" if holder.isdigit() else "")) from None  # fmt: skip
    try:
        lock.seek(0)
        lock.truncate()
        lock.write(f"{os.getpid()}\n")  # who holds it (the lock itself is the flock, not this text)
        lock.flush()
        if not list_checkpoints(run_dir):  # looked at again under the lock: nobody writes it now
            started = [name for name in STARTED_FILES if os.path.lexists(run_dir / name)]
            if "config.json" not in started and "metrics.csv" not in started:
                started = []  # no run was started here: other files are left alone
            if resume or "metrics.csv" in started:
                warnings.warn(f"{run_dir} was stopped before its first checkpoint: starting it over",
                              stacklevel=2)  # fmt: skip
            for name in started:
                path = run_dir / name
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                elif name != "config.json":  # rewritten by the new run (a resume reads it first)
                    path.unlink()
            resume = False
        if not resume:  # at once: a new run killed from here on has its config.json (a resume reads it)
            checkpoint.atomic_write_bytes(run_dir / "config.json", lambda f: f.write(cfg.to_json().encode()))
        for sub in ("checkpoints", "plots"):
            (run_dir / sub).mkdir(parents=True, exist_ok=True)
    except DiskFullError:
        lock.close()
        raise
    except OSError as e:
        lock.close()
        raise ConfigError(f"cannot write run directory {run_dir}: {e.strerror}") from None
    except BaseException:
        lock.close()
        raise
    return Prepared(run_dir, lock, resume, changes if resume else {})


RESUMES_FILE = "resumes.jsonl"


def record_resume(run_dir: Path, iteration: int, env_steps: int, changes: dict[str, Any]) -> None:
    """Append one line to ``RUN/resumes.jsonl``: when, from which checkpoint, and the fields this
    resume changed (``Prepared.changes``: new values, with the values they replace under
    ``before``). config.json holds the run's config as it trains now; its first values of those
    fields are the ``before`` of their first change."""
    # the fields as the run had them: a config.json written before a field existed holds its default
    saved = load_config_file(Path(run_dir) / "config.json").flat() if changes else {}
    line = {"time": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "from_iteration": iteration, "env_steps": env_steps, "overrides": changes,
            "before": {k: saved.get(k) for k in changes}}  # fmt: skip
    path = Path(run_dir) / RESUMES_FILE
    if os.path.lexists(path) and not stat.S_ISREG(os.lstat(path).st_mode):  # a link or FIFO planted
        warnings.warn(f"{path} is not a regular file (a link or a FIFO): replaced by a new history",
                      stacklevel=2)  # fmt: skip
        os.unlink(path)  # the entry itself, never a link's target
    try:
        with checkpoint.open_nofollow(path, "a") as f:
            f.write(dumps(line, indent=None) + "\n")
            f.flush()
            os.fsync(f.fileno())
    except OSError as e:
        if e.errno in DISK_FULL_ERRNOS:
            raise
        raise ConfigError(f"cannot write {path}: {e.strerror}") from None


def notice(message: str) -> None:
    """One line on stderr, where the progress bar is (what a resume did, or why it did nothing)."""
    print(message, file=sys.stderr, flush=True)


def resume_at(run_dir: Path, iteration: int, columns: list[str] | None = None, env_steps: int | None = None
              ) -> None:  # fmt: skip
    """After loading the checkpoint of ``iteration``: metrics cut back to its rows 1..iteration
    (with the run's ``columns`` if the file lost its header), and the unreadable checkpoints newer
    than it set aside (``.corrupt``, the newest few kept). Says where it resumed from."""
    if env_steps is not None:
        notice(f"resumed {run_dir} from checkpoint {iteration} (env step {env_steps})")
    truncate_metrics(run_dir, iteration, columns=columns)
    for newer in list_checkpoints(run_dir):
        if int(CKPT_RE.search(newer.name).group(1)) > iteration:
            set_aside_corrupt(newer)


def write_json(path: Path, data: dict) -> None:
    """A run file (env_spec.json, summary.json) as strict JSON (NaN as null), written atomically
    and never through a symlink."""
    checkpoint.atomic_write_bytes(Path(path), lambda f: f.write(dumps(data, indent=2).encode()))


def save_rotating(run_dir: Path, iteration: int, tree, meta: dict, extra: dict) -> None:
    """Write the checkpoint of ``iteration`` and keep the newest ``KEEP_CHECKPOINTS``: the old ones
    are deleted only once the new one is complete (renamed into place, fsynced), so a reader
    always finds one; ``runs.load_latest`` lists again when one vanishes under it."""
    checkpoint.save(checkpoint_path(run_dir, iteration), tree, meta, extra)
    for old in list_checkpoints(run_dir)[KEEP_CHECKPOINTS:]:
        old.unlink(missing_ok=True)


def save_kept(run_dir: Path, iteration: int, tree, meta: dict) -> None:
    """``--keep-every``: the checkpoint of ``iteration`` in checkpoints/kept/, outside the rotation and
    without the replay buffer (what evaluation and a warm restart need, not an exact resume)."""
    kept_dir(run_dir).mkdir(parents=True, exist_ok=True)
    checkpoint.save(kept_dir(run_dir) / checkpoint_path(run_dir, iteration).name, tree, meta)


def passes_keep(cfg: TrainConfig, steps_before: int, steps_now: int) -> bool:
    """Whether an iteration that took the run from ``steps_before`` to ``steps_now`` env steps
    passed a multiple of ``cfg.keep_every`` (never with keep_every 0)."""
    return bool(cfg.keep_every) and steps_now // cfg.keep_every > steps_before // cfg.keep_every


FLAT_TOLERANCE = 0.02
"""``--stop-when-flat``: an improvement of the watched metric by at most this much is none (Delta:
the spread of one evaluation on the Ant's 4-8 goals is a few hundredths)."""


def flat_for(history: list[tuple[int, float]], window: int, tolerance: float = FLAT_TOLERANCE) -> bool:
    """Whether a metric (lower is better; ``history``: (env_steps, value) per evaluation, oldest
    first) has been flat for ``window`` env steps: the evaluations span ``window`` steps or more,
    and the best value of all is within ``tolerance`` of the best among those at least ``window``
    steps before the newest (no improvement of more than ``tolerance`` since)."""
    if window <= 0 or not history:
        return False
    newest = history[-1][0]
    old = [v for s, v in history if s <= newest - window]
    return bool(old) and min(old) - min(v for _, v in history) <= tolerance


class FlatStop:
    """The early stop of ``--stop-when-flat`` in a training loop: the watched metric's history
    (read back from metrics.csv on resume, so the rule spans the run's processes), and whether it
    is flat (``flat_for``). ``metric`` is the method's ``flat_metric``."""

    def __init__(self, cfg: TrainConfig, metric: str, run_dir: Path, resumed: bool):
        self.window = cfg.stop_when_flat if metric else 0
        self.metric = metric
        self.history: list[tuple[int, float]] = []
        if self.window and resumed:  # after resume_at: the rows up to the checkpoint resumed from
            for row in read_metrics(run_dir):
                self.add(row)

    def add(self, row: dict[str, Any]) -> bool:
        """Record a metrics row (rows without the metric are skipped); returns ``self.flat``."""
        v = row.get(self.metric)
        if self.window and isinstance(v, int | float) and np.isfinite(v):
            self.history.append((int(row["env_steps"]), float(v)))
        return self.flat

    @property
    def flat(self) -> bool:
        return flat_for(self.history, self.window)


@jax.jit
def _finite(tree) -> jax.Array:
    return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree_util.tree_leaves(tree)]))


LOSSES = {"skill-dynamics loss": "dynamics_loss", "critic loss": "critic_loss", "actor loss": "actor_loss",
          "temperature loss": "alpha_loss", "discriminator loss": "discriminator_loss"}  # fmt: skip
"""The losses whose non-finite value stops a run, by the name its error gives."""


def check_finite(iteration: int, infos: dict, states: dict) -> None:
    """Raise NumericsError naming the first non-finite loss (``LOSSES``) or parameter set."""
    for name, k in LOSSES.items():
        if k in infos and not np.isfinite(infos[k]):
            raise NumericsError(f"non-finite {name} at iteration {iteration}")
    for name, tree in states.items():
        if tree is not None and not bool(_finite(tree)):
            raise NumericsError(f"non-finite {name} at iteration {iteration}")


def _parse_cell(text: str) -> Any:
    """A metrics.csv cell as the number it holds (int or float), else the text."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def as_written(row: dict[str, Any]) -> dict[str, Any]:
    """``row`` as metrics.csv holds it (``MetricsLogger.log``: floats to 6 significant digits),
    read back: what a summary is made of, whether from the row in memory or from the file."""
    return {k: _parse_cell(f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in row.items()}


def metrics_row(run_dir: Path, iteration: int) -> dict[str, Any]:
    """The row of ``iteration`` in metrics.csv, read back as ``as_written`` gives it (empty cells
    left out), or {} if there is none."""
    try:
        rows = [r for r in csv.DictReader(io.StringIO(read_metrics_text(run_dir), newline=""))
                if r.get("iteration") == str(iteration)]  # fmt: skip
    except (OSError, UnicodeDecodeError, csv.Error):
        return {}
    if not rows:
        return {}
    return {k: _parse_cell(v) for k, v in rows[-1].items() if k is not None and v not in ("", None)}


def finish(run_dir: Path, iteration: int, row: dict[str, Any], summary_of: Callable[[dict], dict]) -> dict:
    """Write and return summary.json: ``summary_of(row)`` of the last row trained (``as_written``).
    A process that trained no iteration (a resume of a run whose final checkpoint was written)
    returns the summary already there, or rebuilds it from the row of ``iteration`` in metrics.csv
    (its rows are fsynced before every checkpoint): the same summary as the uninterrupted run's
    but for ``seconds``, the time of this process."""
    path = Path(run_dir) / "summary.json"
    if not row:
        done = read_summary(run_dir)
        if done is not None:
            notice(f"{run_dir} already finished ({done.get('env_steps')} env steps): nothing to do")
            return done
        row = metrics_row(run_dir, iteration)
        if not row:
            warnings.warn(f"{run_dir}/metrics.csv has no row for iteration {iteration}: the summary has "
                          "no metrics", stacklevel=2)  # fmt: skip
    summary = summary_of(as_written(row))
    write_json(path, summary)
    return summary


MAX_SUMMARY_BYTES = 1 << 20


def read_summary(run_dir: Path) -> dict | None:
    """``RUN/summary.json`` as a dict, or None when there is none. A damaged one (not a regular
    file of at most 1 MiB, not UTF-8 JSON, nested too deeply, not an object, no integer
    ``env_steps``) warns once and counts as none: a resume rebuilds it from metrics.csv."""
    path = Path(run_dir) / "summary.json"
    if not os.path.lexists(path):
        return None
    try:
        done = json.loads(safe_io.read_text(path, MAX_SUMMARY_BYTES))
        steps = done.get("env_steps") if isinstance(done, dict) else None
        if isinstance(steps, bool) or not isinstance(steps, int):
            raise ValueError("no integer env_steps")
        return done
    except (OSError, ValueError, RecursionError) as e:  # JSONDecodeError, UnicodeDecodeError: ValueErrors
        warnings.warn(f"{path} is damaged ({type(e).__name__}: {str(e)[:80]}): it is rebuilt", stacklevel=2)
        return None


INTERRUPT_EXIT = {signal.SIGINT: 130, signal.SIGTERM: 143}
"""The exit status of a run stopped by each signal (128 + its number, as the shell reports it)."""


class StopFlag:
    """Set by SIGINT or SIGTERM while a loop runs (``stop_on_signals``); the loop looks at it once
    per iteration (``check``). ``command``: the dads subcommand that resumes the run."""

    def __init__(self, command: str = "train") -> None:
        self.signum: int | None = None
        self.command = command

    def check(self, run_dir: Path, iteration: int, save: Callable[[], None] | None) -> None:
        """After an iteration: if a signal came, ``save()`` the checkpoint of ``iteration`` (None:
        it was just written) and raise ``Interrupted`` (the CLI: one line, exit 130 or 143)."""
        if self.signum is None:
            return
        if save is not None:
            save()
        code = INTERRUPT_EXIT.get(self.signum, 128 + self.signum)
        raise Interrupted(f"interrupted: checkpoint {iteration} written; resume with dads {self.command} "
                          f"--resume {run_dir}", code)  # fmt: skip


@contextlib.contextmanager
def stop_on_signals(command: str = "train") -> Iterator[StopFlag]:
    """SIGINT and SIGTERM set the flag instead of stopping the process at once; a second signal
    stops it at once (SIGINT: KeyboardInterrupt; SIGTERM: exit 143); the handlers before are
    restored on exit. Outside the main thread (a Ray worker's trainable) signals cannot be
    handled: the flag is never set; a signal ignored when the process started (SIGINT in a job a
    shell started in the background) stays ignored. ``command``: ``StopFlag``'s."""
    flag = StopFlag(command)
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return
    previous = {s: h for s in INTERRUPT_EXIT if (h := signal.getsignal(s)) is not signal.SIG_IGN}

    def restore() -> None:
        for s, h in previous.items():
            signal.signal(s, h if h is not None else signal.SIG_DFL)

    def handler(signum, frame):
        if flag.signum is None:
            flag.signum = signum
            return
        restore()
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise SystemExit(INTERRUPT_EXIT[signum])

    for s in previous:
        signal.signal(s, handler)
    try:
        yield flag
    finally:
        restore()
