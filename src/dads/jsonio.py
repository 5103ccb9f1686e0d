"""Strict JSON for every file and every stdout report the package writes: NaN and infinities
become ``null`` (standard JSON has no NaN; ``json.loads`` of other tools, ``jq`` and JavaScript
refuse it), numpy scalars and arrays become numbers and lists, and ``allow_nan=False`` makes any
non-finite number that slipped through an error instead of a bare ``NaN``. A leaf module: it
imports only ``dads.safe_io``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from dads.safe_io import write_text


def finite(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None (recursively through dicts, lists and
    tuples); numpy scalars and arrays as Python numbers and lists."""
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [finite(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return finite(obj.tolist())
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps`` of ``finite(obj)`` with ``allow_nan=False`` (``indent=2`` unless given)."""
    kwargs.setdefault("indent", 2)
    return json.dumps(finite(obj), allow_nan=False, **kwargs)


def write_json(path: str | Path, obj: Any, **kwargs: Any) -> None:
    """Write ``dumps(obj)`` to ``path``, atomically and never through a symlink
    (``safe_io.write_text``)."""
    write_text(Path(path), dumps(obj, **kwargs))


__all__ = ["dumps", "finite", "write_json"]
