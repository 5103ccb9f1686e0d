"""Run outputs: a metrics CSV and TensorBoard events, one row per training iteration.

Metric names (columns):
- ``iteration``, ``env_steps``, ``episodes``: counters after the iteration;
- ``intrinsic_reward``: mean DADS reward of the SAC batches (before the reward scale);
- ``log_q_true``, ``log_q_alt``: mean log q(s'|s,z) for the true and for alternative skills;
- ``dynamics_nll``: mean -log q on the dynamics training batches (normalised delta space);
- ``is_weight``: mean importance weight of the dynamics loss (1 when off);
- ``critic_loss``, ``actor_loss``, ``alpha_loss``, ``alpha``, ``entropy``, ``q_mean``: SAC;
- ``env_steps_per_s``: training throughput of the iteration (collection and both update phases;
  evaluation and checkpoints excluded); ``nonfinite_resets``: envs reset because they produced a
  non-finite state;
- ``eval_*``: written on evaluation iterations only (see ``dads.evaluation``); ``eval_coverage``
  and ``eval_speed`` (skills methods) are the last two columns, after those of earlier runs.

DIAYN runs (``--algorithm diayn``) have ``discriminator_loss`` (-mean w log q(z | s')),
``discriminator_log_lik`` (mean log q(z | s') on its training batches) and, for discrete skills,
``discriminator_accuracy`` in place of ``dynamics_nll``, and no ``log_q_alt`` or
``eval_prediction_error``; ``intrinsic_reward`` is then the DIAYN reward log q(z | s') - log p(z).

Hierarchical runs (``--algorithm hierarchical``, a meta-controller) have ``task_reward`` (mean
stored reward of the SAC batches: the dense reward summed over H_Z steps), the SAC columns, and
on evaluation iterations ``eval_delta``, ``eval_success``, ``eval_final_distance`` (the
meta-controller's episodes to its goal, see ``dads.methods.hierarchical``); ``env_steps``
counts low-level environment steps.
"""

from __future__ import annotations

import bisect
import contextlib
import csv
import errno
import io
import math
import os
import warnings
from collections.abc import Callable
from pathlib import Path

from dads.errors import DISK_FULL_ERRNOS, ConfigError, DiskFullError, disk_full
from dads.safe_io import UnsafeFile, read_bytes

MAX_METRICS_BYTES = 256 << 20
"""A metrics.csv holds a few hundred bytes per iteration (an Ant run of 10^4 iterations: ~3 MB);
one over 256 MiB is no run's. Every reader reads it with ``safe_io.read_bytes`` under this bound:
a FIFO, a device or a symlink there is refused, never waited on or followed."""

COLUMNS = [
    "iteration", "env_steps", "episodes", "intrinsic_reward", "log_q_true", "log_q_alt",
    "dynamics_nll", "is_weight", "critic_loss", "actor_loss", "alpha_loss", "alpha", "entropy",
    "q_mean", "env_steps_per_s", "nonfinite_resets", "eval_reward", "eval_distinctness",
    "eval_prediction_error", "eval_coverage", "eval_speed",
]  # fmt: skip


DIAYN_COLUMNS = [c for c in COLUMNS if c not in ("log_q_alt", "dynamics_nll", "eval_prediction_error")]
DIAYN_COLUMNS[DIAYN_COLUMNS.index("is_weight"):DIAYN_COLUMNS.index("is_weight")] = [
    "discriminator_loss", "discriminator_log_lik", "discriminator_accuracy"]  # fmt: skip


HIERARCHICAL_COLUMNS = [
    "iteration", "env_steps", "episodes", "task_reward", "critic_loss", "actor_loss", "alpha_loss",
    "alpha", "entropy", "q_mean", "env_steps_per_s", "nonfinite_resets", "eval_delta",
    "eval_success", "eval_final_distance",
]  # fmt: skip


class MetricsLogger:
    """Appends rows to ``metrics.csv`` (LF line ends) and the same columns as scalars to
    TensorBoard events in ``run_dir/tb`` (a row's keys that are not columns, e.g. the trainer's
    ``dynamics_loss``, go to neither); then hands each whole row to ``on_row`` when given (e.g.
    ``dads sweep`` reporting to Ray Tune).

    A new (or empty) file gets the header of ``columns`` at once, flushed and fsynced, so a kill
    before the first row leaves the run's column names on disk. Every row is flushed; ``sync()``
    also fsyncs them (the trainer calls it before writing a checkpoint, so the rows on disk are
    never older than the checkpoint). The file is never opened through a symlink. A full disk
    raises ``DiskFullError`` (one line)."""

    def __init__(self, run_dir: Path, tensorboard: bool = True, columns: list[str] = COLUMNS,
                 on_row: Callable[[dict], None] | None = None):  # fmt: skip
        from dads.checkpoint import open_nofollow

        self.on_row = on_row
        self.path = Path(run_dir) / "metrics.csv"
        self._full = False  # a write found the disk full (reported then, not again on close)
        columns = _file_columns(self.path, list(columns))
        self.columns = list(columns)
        self._file = open_nofollow(self.path, "a", newline="")
        self._tb = None
        try:
            # LF line ends, as truncate_metrics writes them (csv's default is CRLF: a resumed run would mix)
            self._csv = csv.DictWriter(self._file, fieldnames=columns, extrasaction="ignore",
                                       lineterminator="\n")
            if os.fstat(self._file.fileno()).st_size == 0:
                with self._disk_full_is_one_line():
                    self._csv.writeheader()
                    self.sync()
            if tensorboard:  # imported here: 0.3 s of every command's start otherwise
                from tensorboardX import SummaryWriter

                self._tb = SummaryWriter(str(Path(run_dir) / "tb"))
        except BaseException:
            self._file.close()
            raise

    @contextlib.contextmanager
    def _disk_full_is_one_line(self):
        try:
            yield
        except OSError as e:
            if e.errno in DISK_FULL_ERRNOS:
                self._full = True
                if not isinstance(e, DiskFullError):
                    raise disk_full(self.path) from None
            raise

    def log(self, row: dict[str, float]) -> None:
        clean = {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
        with self._disk_full_is_one_line():
            self._csv.writerow(clean)
            self._file.flush()
        if self._tb is not None:
            step = int(row["env_steps"])
            for k, v in row.items():  # the CSV's columns only: the same scalars in both
                if k in self.columns and k not in ("iteration", "env_steps") and isinstance(v, int | float):
                    if not (isinstance(v, float) and math.isnan(v)):
                        self._tb.add_scalar(k, v, step)
        if self.on_row is not None:
            self.on_row(dict(row))

    def sync(self) -> None:
        """Flush the rows written so far and fsync them to disk."""
        with self._disk_full_is_one_line():
            self._file.flush()
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the CSV and the TensorBoard writer. After a write found the disk full (already
        raised as DiskFullError), closing does not raise it again; failing TensorBoard writes are
        dropped: the events are a view of metrics.csv, and the error that stopped the run is the
        one to report."""
        reported = self._full
        try:
            with self._disk_full_is_one_line():
                self._file.close()
        except OSError as e:
            if not (reported and e.errno in DISK_FULL_ERRNOS):
                raise
        finally:
            if self._tb is not None:
                tb, self._tb = self._tb, None
                with contextlib.suppress(OSError):
                    tb.close()


def _file_columns(path: Path, columns: list[str]) -> list[str]:
    """The columns to append with to an existing metrics.csv: its own header, so rows never land
    under other names; a header that is a prefix of ``columns`` (a run from before columns were
    added at the end) is first extended to ``columns``, its rows left blank there."""
    try:
        text = read_bytes(path, MAX_METRICS_BYTES).decode("utf-8", "replace")
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except FileNotFoundError:
        return columns
    except csv.Error as e:  # a line over the csv field limit (a FIFO or a link: UnsafeFile, an OSError)
        raise ConfigError(f"{path}: cannot append to it: {e}") from None
    if not rows:
        return columns
    header = rows[0] if rows else []
    if header == columns or not header or header[:1] != ["iteration"]:
        return columns if not header else header
    if len(header) < len(columns) and columns[: len(header)] == header:
        from dads.checkpoint import atomic_write_bytes

        out = io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(columns)
        writer.writerows(r + [""] * (len(columns) - len(r)) if len(r) == len(header) else r for r in rows[1:])
        atomic_write_bytes(path, lambda f: f.write(out.getvalue().encode()))
        return columns
    return header


def fsync_metrics(run_dir: Path) -> None:
    """fsync ``run_dir/metrics.csv`` (rows another handle has flushed), if it exists."""
    path = Path(run_dir) / "metrics.csv"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except FileNotFoundError:
        return
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def read_metrics_text(run_dir: Path) -> str:
    """``RUN/metrics.csv`` as text: a regular file of at most ``MAX_METRICS_BYTES`` (OSError,
    ``safe_io.UnsafeFile``, otherwise), in UTF-8 (UnicodeDecodeError otherwise)."""
    return read_bytes(Path(run_dir) / "metrics.csv", MAX_METRICS_BYTES).decode("utf-8")


def read_metrics(run_dir: Path) -> list[dict[str, float]]:
    """The metrics CSV as a list of rows of floats (empty cells become NaN). A metrics.csv that is
    not a regular file of bounded size, not UTF-8, not CSV (a line over the csv field limit) or
    with a non-number cell is a ConfigError (one line)."""
    path = Path(run_dir) / "metrics.csv"
    try:
        rows = csv.DictReader(io.StringIO(read_metrics_text(run_dir), newline=""))
        return [{k: float(v) if v != "" else math.nan for k, v in r.items()} for r in rows]
    except FileNotFoundError:
        raise
    except (OSError, UnicodeDecodeError, csv.Error, ValueError, TypeError) as e:
        raise ConfigError(f"{path}: cannot read the metrics: {str(e)[:200]}") from None


def _ranges(numbers: list[int]) -> str:
    """[3, 4, 5, 9] -> '3-5, 9' (sorted input)."""
    runs: list[list[int]] = []
    for n in numbers:
        if runs and n == runs[-1][1] + 1:
            runs[-1][1] = n
        else:
            runs.append([n, n])
    return ", ".join(str(a) if a == b else f"{a}-{b}" for a, b in runs)


def _longest_increasing(values: list[int]) -> list[int]:
    """Indices of a longest strictly increasing subsequence of ``values`` (a repeated value keeps
    its first occurrence)."""
    tails: list[int] = []  # tails[k]: index of the smallest last value of an increasing run of k + 1
    tail_values: list[int] = []
    prev = [-1] * len(values)
    for i, v in enumerate(values):
        k = bisect.bisect_left(tail_values, v)
        if k < len(tails) and tail_values[k] == v:
            continue  # a duplicate: the earlier row stays
        if k == len(tails):
            tails.append(i)
            tail_values.append(v)
        else:
            tails[k], tail_values[k] = i, v
        prev[i] = tails[k - 1] if k else -1
    out, i = [], tails[-1] if tails else -1
    while i >= 0:
        out.append(i)
        i = prev[i]
    return out[::-1]


def whole_rows(run_dir: Path) -> set[int]:
    """The iterations that have a whole row in ``RUN/metrics.csv`` (a line with its line end and
    the header's number of fields, its first an iteration number); empty when the file cannot be
    read. A resume starts from the newest checkpoint whose row is whole (``runs.load_latest``)."""
    try:
        lines = read_bytes(Path(run_dir) / "metrics.csv", MAX_METRICS_BYTES).splitlines(keepends=True)
        reader = [next(csv.reader([ln.decode("utf-8", "replace")]), []) for ln in lines
                  if ln.endswith((b"\n", b"\r"))]  # fmt: skip
    except (OSError, csv.Error):
        return set()
    if not reader or reader[0][:1] != ["iteration"]:
        return set()
    width = len(reader[0])
    return {int(r[0]) for r in reader[1:] if len(r) == width and r[0].isascii() and r[0].isdigit()}


def truncate_metrics(run_dir: Path, iteration: int, columns: list[str] | None = None) -> None:
    """Repair ``metrics.csv`` for a resume from the checkpoint of ``iteration`` N: keep the file's
    header (the run's own columns: DADS, DIAYN, meta-controller, MBRL) and exactly the rows of
    iterations 1..N in order: a torn last line (no line end), malformed rows, duplicated or
    out-of-order iterations and rows past N are dropped. One warning names what was dropped and
    the iterations that have no row. A file without a header (0 bytes: killed before it reached
    the disk) gets the header of ``columns``; without ``columns`` it is left empty, for the
    resumed ``MetricsLogger`` to write its header. Rewritten atomically, and only if it changes;
    a full disk raises ``DiskFullError``."""
    from dads.checkpoint import atomic_write_bytes

    path = Path(run_dir) / "metrics.csv"
    try:  # a regular file of bounded size; a FIFO, device or symlink there is replaced, never read
        data = read_bytes(path, MAX_METRICS_BYTES)
    except FileNotFoundError:
        data = None
    except UnsafeFile as e:
        if e.errno == errno.EFBIG:
            raise ConfigError(f"{path}: {e.strerror}") from None
        warnings.warn(f"{path} {e.strerror}: replaced by the run's own rows (none)", stacklevel=2)
        data = None  # rewritten below whatever it becomes: the link or FIFO is replaced
    lines = (data or b"").splitlines(keepends=True)
    try:
        header = next(csv.reader([lines[0].decode("utf-8", "replace")]), []) if lines else []
    except csv.Error:  # a first line over the csv field limit: no header
        header = []
    if not (lines and lines[0].endswith((b"\n", b"\r")) and header[:1] == ["iteration"] and all(header)):
        header, body = (list(columns) if columns else []), lines[1:] if lines else []
    else:
        body = lines[1:]
    bad, past, torn = 0, 0, False  # rows past the checkpoint are redone by the resume: no warning
    rows: list[list[str]] = []
    for n, line in enumerate(body):
        text = line.decode("utf-8", "replace")
        if not text.strip():
            continue
        if n == len(body) - 1 and not line.endswith((b"\n", b"\r")):
            torn = True
            continue
        try:
            r = next(csv.reader([text]), [])
        except csv.Error:  # a line over the csv field limit, a NUL byte
            r = []
        if not (header and len(r) == len(header) and r[0].isascii() and r[0].isdigit()):
            bad += 1
        elif int(r[0]) > iteration:
            past += 1
        elif int(r[0]) >= 1:
            rows.append(r)
        else:
            bad += 1
    keep = [rows[i] for i in _longest_increasing([int(r[0]) for r in rows])]
    bad += len(rows) - len(keep)
    have = {int(r[0]) for r in keep}
    missing = [i for i in range(1, iteration + 1) if i not in have]
    if bad or missing:
        what = []
        if bad:
            what.append(f"dropped {bad} row{'s' * (bad != 1)} (malformed, duplicated or out of order)")
        if torn:
            what.append("dropped a torn last line")
        if missing:
            what.append(f"no row{'s' * (len(missing) != 1)} for iteration{'s' * (len(missing) != 1)} "
                        f"{_ranges(missing)}")  # fmt: skip
        warnings.warn(f"{path}: " + "; ".join(what) + f" (kept {len(keep)} of iterations 1..{iteration})",
                      stacklevel=2)  # fmt: skip
    out = io.StringIO()
    if header:
        writer = csv.writer(out, lineterminator="\n")  # LF, as MetricsLogger writes its rows
        writer.writerow(header)
        writer.writerows(keep)
    new = out.getvalue().encode()
    if data is None and not new and not os.path.lexists(path):
        return
    if new != data:
        atomic_write_bytes(path, lambda f: f.write(new))
