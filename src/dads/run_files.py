"""Reading and keeping the files of a run directory safely: ``config.json`` and ``env_spec.json``
checked field by field (one ConfigError line for anything damaged or hand-edited wrongly, never a
traceback), and ``*.corrupt`` checkpoints set aside with only the newest few kept.

A leaf module: it imports only ``dads.config``, ``dads.errors``, ``dads.method`` and ``dads.safe_io``
(every file is read with ``safe_io.read_bytes``: a regular file of bounded size).
"""

from __future__ import annotations

import dataclasses
import errno
import json
import math
import os
import time
import typing
from pathlib import Path
from typing import Any

from dads.config import MAX_FLOAT, MAX_INT, TrainConfig, field_owners
from dads.errors import ConfigError
from dads.method import config_class
from dads.safe_io import UnsafeFile, read_bytes

__all__ = ["ENV_SPEC_KEYS", "MAX_FILE_BYTES", "load_config_file", "load_env_spec_file", "set_aside_corrupt"]

MAX_FILE_BYTES = 1 << 20
"""A run's JSON files are a few KB; anything over 1 MiB is not one of them."""
# MAX_INT, MAX_FLOAT: config's, the bounds ``TrainConfig.validate`` checks too, so that every config a
# run starts with is read back (its size flags are bounded far below them: ``config.UPPER_BOUNDS``)
ENV_SPEC_KEYS = ("name", "obs_dim", "act_dim", "global_dims", "xy_dims")
MAX_DIM = 1 << 20


class _OutOfRange:
    """A JSON number too large to be a setting (kept as text: a 5000-digit int is never converted)."""

    def __init__(self, text: str):
        self.text = text

    def __repr__(self) -> str:
        return self.text if len(self.text) <= 24 else f"{self.text[:12]}...({len(self.text)} characters)"


def _parse_int(text: str) -> int | _OutOfRange:
    return int(text) if len(text.lstrip("-")) <= 18 and abs(int(text)) <= MAX_INT else _OutOfRange(text)


def _parse_float(text: str) -> float | _OutOfRange:
    if len(text) > 64:
        return _OutOfRange(text)
    v = float(text)
    return v if abs(v) <= MAX_FLOAT else _OutOfRange(text)  # 1e309 is inf here: out of range too


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ConfigError(f"field {k!r:.60} appears twice")
        out[k] = v
    return out


def _read_json_object(path: Path, what: str) -> dict[str, Any]:
    """The JSON object in ``path``; ConfigError "PATH: ..." (one line) for anything else."""
    path = Path(path)
    try:  # a regular file (a FIFO is refused, never waited on; a symlink never followed), bounded
        data = read_bytes(path, MAX_FILE_BYTES)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file (a run directory has its {what})") from None
    except UnsafeFile as e:
        if e.errno == errno.EFBIG:
            raise ConfigError(f"{path}: over {MAX_FILE_BYTES} bytes, not a {what}") from None
        raise ConfigError(f"{path}: cannot read the {what}: it {e.strerror}") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read the {what}: {e.strerror}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from None
    try:
        value = json.loads(text, parse_int=_parse_int, parse_float=_parse_float,
                           object_pairs_hook=_no_duplicates)  # fmt: skip
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    except RecursionError:
        raise ConfigError(f"{path}: JSON nested too deeply") from None
    except ValueError as e:
        raise ConfigError(f"{path}: not valid JSON ({str(e).splitlines()[0][:100]})") from None
    if not isinstance(value, dict):
        raise ConfigError(f"{path}: a JSON {type(value).__name__}, not a JSON object (the {what})")
    return value


def _describe(v: Any) -> str:
    return f"{v!r:.60}"


def _check_field(name: str, kind: type, v: Any) -> Any:
    """``v`` as a value of ``kind`` (an int for a float is widened), or ConfigError."""
    if isinstance(v, _OutOfRange):
        raise ConfigError(f"field {name!r} is out of range, got {v!r}")
    if kind is bool:
        if not isinstance(v, bool):
            raise ConfigError(f"field {name!r} must be true or false, got {_describe(v)}")
        return v
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"field {name!r} must be an integer, got {_describe(v)}")
        return v
    if kind is float:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ConfigError(f"field {name!r} must be a number, got {_describe(v)}")
        if not math.isfinite(v):
            raise ConfigError(f"field {name!r} must be a finite number, got {v}")
        return float(v)
    if kind is str:
        if not isinstance(v, str):
            raise ConfigError(f"field {name!r} must be a string, got {_describe(v)}")
        return v
    raise ConfigError(f"field {name!r} has a type this reader does not know ({kind})")


def load_config_file(path: str | Path) -> TrainConfig:
    """The TrainConfig of a run's ``config.json``, checked: valid UTF-8 JSON holding one object,
    known fields only, each of its field's type (no "128" for an int, no true for 1, a float
    field takes an int), numbers in range (no 5000-digit int, no 1e308), then
    ``TrainConfig.validate``. The method's own fields are under "method" (an object); a file of an
    older run is flat, every method's fields at the top: its own are read, the other methods'
    dropped. Fields missing from an older run's file take their defaults. Raises ConfigError
    "PATH: ..." (one line) otherwise."""
    path = Path(path)
    data = _read_json_object(path, "config.json")
    try:
        algorithm = data.get("algorithm", "dads")
        if not isinstance(algorithm, str):
            raise ConfigError(f"field 'algorithm' must be a string, got {_describe(algorithm)}")
        own_cls = config_class(algorithm)
        shared = _typed_fields(TrainConfig)
        own = _typed_fields(own_cls)
        nested = "method" in data
        if nested and not isinstance(data["method"], dict):
            raise ConfigError(f"field 'method' must be a JSON object, got {_describe(data['method'])}")
        top = {k: v for k, v in data.items() if k != "method"}
        if nested:  # this format: the shared fields at the top, the method's own under "method"
            unknown = sorted(set(top) - set(shared))
            unknown += sorted(f"method.{k}" for k in set(data["method"]) - set(own))
            values, method = top, dict(data["method"])
        else:  # an older run's flat file: its own fields at the top, other methods' dropped
            values = {k: v for k, v in top.items() if k in shared}
            method = {k: v for k, v in top.items() if k not in shared and k in own}
            unknown = sorted(k for k in set(top) - set(shared) - set(own) if not field_owners(k))
        if unknown:
            shown = [f"{k:.40}" for k in unknown[:5]]
            raise ConfigError(f"unknown config field(s) {shown}" + (" ..." if len(unknown) > 5 else ""))
        values = {k: _check_field(k, shared[k], v) for k, v in values.items()}
        method = {k: _check_field(k, own[k], v) for k, v in method.items()}
        return TrainConfig.from_dict({**values, "method": method}).validate()
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None


def _typed_fields(cls: type) -> dict[str, Any]:
    """{field: type} of a config dataclass (TrainConfig without "method")."""
    hints = typing.get_type_hints(cls)
    return {f.name: hints[f.name] for f in dataclasses.fields(cls) if f.init and f.name != "method"}


def load_env_spec_file(path: str | Path) -> dict[str, Any]:
    """The dict of a run's ``env_spec.json`` (``dads.runs.spec_to_json``), checked: exactly the keys
    name (non-empty string), obs_dim and act_dim (integers >= 1), global_dims and xy_dims (lists
    of distinct integers in [0, obs_dim)). Raises ConfigError "PATH: ..." (one line) otherwise."""
    path = Path(path)
    data = _read_json_object(path, "env_spec.json")
    try:
        unknown = sorted(set(data) - set(ENV_SPEC_KEYS))
        if unknown:
            raise ConfigError(f"unknown field(s) {[f'{k:.40}' for k in unknown[:5]]}")
        for key in ENV_SPEC_KEYS:
            if key not in data:
                raise ConfigError(f"no {key!r} (an env_spec.json has {', '.join(ENV_SPEC_KEYS)})")
        for v in data.values():
            if any(isinstance(x, _OutOfRange) for x in (v if isinstance(v, list) else [v])):
                raise ConfigError(f"a number is out of range, got {v!r:.60}")
        if not isinstance(data["name"], str) or not data["name"]:
            raise ConfigError(f"'name' must be a non-empty string, got {_describe(data['name'])}")
        for key in ("obs_dim", "act_dim"):
            v = data[key]
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_DIM:
                raise ConfigError(f"{key!r} must be an integer >= 1, got {_describe(v)}")
        for key in ("global_dims", "xy_dims"):
            v = data[key]
            ok = isinstance(v, list) and all(
                isinstance(d, int) and not isinstance(d, bool) and 0 <= d < data["obs_dim"] for d in v
            )
            if not ok or len(set(v)) != len(v):
                raise ConfigError(f"{key!r} must be a list of distinct integers in [0, obs_dim = "
                                  f"{data['obs_dim']}), got {_describe(v)}")  # fmt: skip
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}") from None
    return data


def set_aside_corrupt(path: str | Path, keep: int = 3) -> Path:
    """Rename an unreadable checkpoint ``path`` to ``path.corrupt`` (kept for a post-mortem, never
    loaded), then remove all but the ``keep`` newest ``*.corrupt`` files of its directory, newest
    meaning most recently set aside. Symlinks among them are removed as links (their targets are
    left alone). Returns the new path."""
    path = Path(path)
    if keep < 1:
        raise ValueError(f"keep must be >= 1, got {keep}")
    aside = path.with_name(path.name + ".corrupt")
    os.replace(path, aside)

    def stamp(p: Path) -> int:
        return p.lstat().st_mtime_ns

    others = [p for p in path.parent.glob("*.corrupt") if p != aside and (p.is_symlink() or p.is_file())]
    # set-aside order is the mtime order: this one gets the newest, strictly after the others
    # (a coarse clock could give two set-asides the same time)
    newest = max((stamp(p) for p in others), default=0)
    now = max(time.time_ns(), newest + 1)
    os.utime(aside, ns=(now, now), follow_symlinks=False)
    for old in sorted(others, key=stamp, reverse=True)[keep - 1 :]:
        old.unlink(missing_ok=True)
    return aside


def holds_run(path: str | Path) -> str:
    """What makes the directory ``path`` a run directory (a training or an exported run): its
    ``config.json`` or ``checkpoints/``; '' if neither (or no such directory). Commands that write
    a new run (``dads export --out``) never write into one."""
    path = Path(path)
    return ", ".join(name for name in ("config.json", "checkpoints/")
                     if os.path.lexists(path / name.rstrip("/")))  # fmt: skip


def stopped_before_config(path: str | Path) -> bool:
    """Whether the directory ``path`` holds only what a training process writes before its
    config.json (``RUN/.lock``, empty ``checkpoints/`` and ``plots/``): a start killed there, which
    a new ``dads train --run-dir`` starts again (nothing in it is a run's)."""
    path = Path(path)
    try:
        names = {p.name: p for p in path.iterdir()}
    except OSError:
        return False
    if ".lock" not in names or not set(names) <= {".lock", "checkpoints", "plots"}:
        return False
    return all(not p.is_symlink() and p.is_dir() and not any(p.iterdir())
               for name, p in names.items() if name != ".lock")  # fmt: skip
