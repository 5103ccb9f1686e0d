"""The errors the command line turns into one line on stderr and a non-zero exit status."""

from __future__ import annotations

import errno
from pathlib import Path


class ConfigError(ValueError):
    """A configuration or command-line value is not allowed. One line naming the value (exit 2)."""


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt or does not fit the model it is loaded into (exit 2)."""


class NumericsError(RuntimeError):
    """Training produced a non-finite loss or parameter; the run stops and its last good
    checkpoint stays (exit 3)."""


class EnvironmentFault(NumericsError):
    """The environment raised in ``reset`` or ``step``, or returned an observation of the wrong
    shape, while a run trained: the run stops with one line naming the call and the exception,
    and its last good checkpoint stays (exit 3, as for non-finite numbers: ``--resume`` once the
    environment is fixed). See ``env_call``."""


def env_call(what: str, call, shape: tuple[int, ...] | None = None):
    """``call()``, an environment's ``reset`` or ``step`` (``what`` names it), whose result's first
    item is the observation: an exception it raises, or an observation whose shape is not
    ``shape``, becomes an ``EnvironmentFault`` (one line; the exception's own traceback is not
    shown, it is the environment's)."""
    try:
        out = call()
    except NumericsError:
        raise
    except Exception as e:
        text = str(e).strip().splitlines()
        why = f"{type(e).__name__}: {text[0][:200]}" if text else type(e).__name__
        raise EnvironmentFault(f"the environment's {what} raised {why}") from None
    obs = out[0] if isinstance(out, tuple) else out
    got = getattr(obs, "shape", None)
    if shape is not None and (got is None or tuple(got) != tuple(shape)):
        raise EnvironmentFault(f"the environment's {what} returned an observation of shape "
                               f"{tuple(got) if got is not None else type(obs).__name__}, "
                               f"expected {tuple(shape)}")  # fmt: skip
    return out


class Interrupted(Exception):
    """SIGINT or SIGTERM stopped a training run at the end of an iteration, after writing its
    checkpoint (``dads.run_dir.stop_on_signals``). One line; ``exit_code`` 130 (SIGINT) or 143
    (SIGTERM)."""

    def __init__(self, message: str, exit_code: int):
        super().__init__(message)
        self.exit_code = exit_code


class CheckpointMismatch(CheckpointError):
    """A readable checkpoint written for a different architecture (never skipped silently)."""


class DiskFullError(OSError):
    """No space left on the device (or the quota is spent) while writing a run file. The write
    left no temporary file behind and the last complete checkpoint stays (exit 4). Its message is
    one line: what was being written, the last good checkpoint, and what to do."""

    def __init__(self, message: str):
        super().__init__(message)
        self.errno = errno.ENOSPC
        self.path: str | None = None  # the file being written, when known


DISK_FULL_ERRNOS = (errno.ENOSPC, errno.EDQUOT)


def _last_checkpoint(path: Path) -> Path | None:
    """The newest complete rotating checkpoint of the run that ``path`` belongs to (a run's files
    are RUN/x, RUN/checkpoints/x or RUN/checkpoints/kept/x), or None."""
    import re

    for d in list(Path(path).parents)[:3]:
        ckpts = d / "checkpoints"
        if ckpts.is_dir():
            found = [(int(m.group(1)), p) for p in ckpts.iterdir()
                     if (m := re.fullmatch(r"ckpt_(\d+)\.npz", p.name)) and p.is_file()]  # fmt: skip
            return max(found)[1] if found else None
    return None


def disk_full(path: str | Path | None, run_dir: str | Path | None = None) -> DiskFullError:
    """The DiskFullError for a write of ``path`` that ran out of space (None: a file of ``run_dir``
    not known here): "no space left on device writing PATH: the last good checkpoint is CKPT; free
    space and --resume"."""
    what = str(path) if path is not None else f"a file in {run_dir}" if run_dir else "a file"
    where = Path(run_dir) / "x" if run_dir else Path(path) if path is not None else None
    last = _last_checkpoint(where) if where is not None else None
    if last is None:
        err = DiskFullError(f"no space left on device writing {what}: the run has no checkpoint yet; "
                            "free space and start it again")  # fmt: skip
    else:
        err = DiskFullError(f"no space left on device writing {what}: the last good checkpoint is {last}; "
                            "free space and --resume")  # fmt: skip
    err.path = None if path is None else str(path)
    return err


OUTPUT_ON_DISK_FULL = {
    "evaluate": "its previous outputs are kept whole (the new ones are staged and moved in together, "
                "summary.json last)",
    "export": "an export into a new or empty --out leaves it empty (written aside, renamed in at the end)",
}  # fmt: skip
"""What a command that writes outputs (not a training run) leaves when the disk fills, by command."""


def disk_full_output(command: str, path: str | Path | None) -> DiskFullError:
    """The DiskFullError of a command that writes outputs, not a training run (``dads plan``,
    ``evaluate``, ``analyze``, ``export``): "no space left on device writing PATH: dads COMMAND
    stopped; WHAT IT LEFT; free space and run it again". It speaks of the command, never of a run's
    checkpoint or ``--resume``."""
    what = str(path) if path is not None else "its outputs"
    left = OUTPUT_ON_DISK_FULL.get(command, "every file it wrote is whole (written atomically)")
    err = DiskFullError(f"no space left on device writing {what}: dads {command} stopped; {left}; free space "
                        f"and run dads {command} again")  # fmt: skip
    err.path = None if path is None else str(path)
    return err
