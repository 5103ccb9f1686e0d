"""The run directory's machinery shared by every training loop (the trainer's and MBRL's own):
checking and locking the directory, the rotation of checkpoints, setting aside what a resume
cannot use, and the finite checks that stop a diverged run."""

from __future__ import annotations

import fcntl
import os
import sys
from pathlib import Path
from typing import IO

import jax
import jax.numpy as jnp
import numpy as np

from dads import checkpoint
from dads.config import ConfigError, TrainConfig
from dads.errors import NumericsError
from dads.jsonio import dumps
from dads.metrics import truncate_metrics
from dads.run_files import set_aside_corrupt
from dads.runs import CKPT_RE, checkpoint_path, list_checkpoints

KEEP_CHECKPOINTS = 3
"""Checkpoints kept by the rotation (the newest ones)."""


def prepare_run_dir(cfg: TrainConfig, resume: bool) -> tuple[Path, IO]:
    """Check the run directory, create it, and lock it against a second process. Returns the
    directory and the open lock file (the lock is released when it is closed or the process ends)."""
    run_dir = Path(cfg.run_dir)
    if resume:
        if not (run_dir / "config.json").is_file():
            raise ConfigError(f"--resume {run_dir}: not a dads run directory (no config.json)")
        if not list_checkpoints(run_dir):
            raise ConfigError(f"--resume {run_dir}: the run has no checkpoints to resume from")
    elif (run_dir / "metrics.csv").exists() or list_checkpoints(run_dir):
        raise ConfigError(f"run directory {run_dir} already holds a run; choose a new --run-dir "
                          "or --resume it")  # fmt: skip
    try:
        for sub in ("checkpoints", "plots"):
            (run_dir / sub).mkdir(parents=True, exist_ok=True)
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
    lock.seek(0)
    lock.truncate()
    lock.write(f"{os.getpid()}\n")  # who holds it (the lock itself is the flock, not this text)
    lock.flush()
    return run_dir, lock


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
    """Write the checkpoint of ``iteration`` and keep the newest ``KEEP_CHECKPOINTS``."""
    checkpoint.save(checkpoint_path(run_dir, iteration), tree, meta, extra)
    for old in list_checkpoints(run_dir)[KEEP_CHECKPOINTS:]:
        old.unlink(missing_ok=True)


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
