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

import csv
import math
from collections.abc import Callable
from pathlib import Path

from tensorboardX import SummaryWriter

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
    """Appends rows to ``metrics.csv`` and scalars to TensorBoard events in ``run_dir/tb``; then
    hands each row to ``on_row`` when given (e.g. ``dads sweep`` reporting to Ray Tune)."""

    def __init__(self, run_dir: Path, tensorboard: bool = True, columns: list[str] = COLUMNS,
                 on_row: Callable[[dict], None] | None = None):  # fmt: skip
        self.on_row = on_row
        self.path = Path(run_dir) / "metrics.csv"
        new = not self.path.exists()
        self._file = open(self.path, "a", newline="")
        self._csv = csv.DictWriter(self._file, fieldnames=columns, extrasaction="ignore")
        if new:
            self._csv.writeheader()
        self._tb = SummaryWriter(str(Path(run_dir) / "tb")) if tensorboard else None

    def log(self, row: dict[str, float]) -> None:
        clean = {k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()}
        self._csv.writerow(clean)
        self._file.flush()
        if self._tb is not None:
            step = int(row["env_steps"])
            for k, v in row.items():
                if k not in ("iteration", "env_steps") and isinstance(v, int | float):
                    if not (isinstance(v, float) and math.isnan(v)):
                        self._tb.add_scalar(k, v, step)
        if self.on_row is not None:
            self.on_row(dict(row))

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def read_metrics(run_dir: Path) -> list[dict[str, float]]:
    """The metrics CSV as a list of rows of floats (empty cells become NaN)."""
    with open(Path(run_dir) / "metrics.csv") as f:
        return [{k: float(v) if v != "" else math.nan for k, v in r.items()} for r in csv.DictReader(f)]


def truncate_metrics(run_dir: Path, iteration: int) -> None:
    """Keep the file's header (the run's own columns: DADS, DIAYN or meta-controller) and the rows
    up to ``iteration`` (a resumed run continues after it); a row torn by a kill is dropped.
    Rewritten atomically."""
    from dads.checkpoint import atomic_write_bytes

    path = Path(run_dir) / "metrics.csv"
    if not path.exists():
        return
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0] if rows else COLUMNS
    keep = [r for r in rows[1:] if len(r) == len(header) and r[0].isdigit() and int(r[0]) <= iteration]
    lines = [",".join(header)] + [",".join(r) for r in keep]
    atomic_write_bytes(path, lambda f: f.write(("\n".join(lines) + "\n").encode()))
