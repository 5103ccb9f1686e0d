"""Safe checkpoints: arrays in an ``.npz`` (never pickled) plus JSON metadata with a format
version, the config and a checksum; written atomically (temporary file, fsync, rename)."""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import jax
import numpy as np

from dads.errors import CheckpointError, CheckpointMismatch

__all__ = ["CheckpointError", "CheckpointMismatch", "atomic_write_bytes", "load", "save"]

FORMAT_VERSION = 1
META_KEY = "__meta__"


def _flatten(tree: Any) -> dict[str, np.ndarray]:
    leaves, _ = jax.tree_util.tree_flatten_with_path(tree)
    return {jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves}


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k]).tobytes())
    return h.hexdigest()


def atomic_write_bytes(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file, fsync it, and rename it to ``path``."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def save(path: Path, tree: Any, meta: dict[str, Any], extra: dict[str, np.ndarray] | None = None):
    """Write the pytree ``tree`` (and optional extra named arrays) with ``meta`` to ``path``."""
    arrays = _flatten(tree)
    for k, v in (extra or {}).items():
        arrays[f"extra/{k}"] = np.asarray(v)
    full_meta = {"format_version": FORMAT_VERSION, "sha256": _digest(arrays), **meta}
    blob = np.frombuffer(json.dumps(full_meta).encode(), np.uint8)
    atomic_write_bytes(Path(path), lambda f: np.savez(f, **arrays, **{META_KEY: blob}))


def load(path: Path, template: Any) -> tuple[Any, dict[str, Any], dict[str, np.ndarray]]:
    """Read a checkpoint into the structure of ``template``; returns (tree, meta, extra).

    Raises CheckpointError if the file is unreadable, fails its checksum, or was written for a
    different architecture (a missing, extra or differently shaped array)."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except Exception as e:  # a torn or foreign file: zipfile, OSError, ValueError, ...
        raise CheckpointError(f"cannot read checkpoint {path}: {type(e).__name__}: {e}") from None
    if META_KEY not in arrays:
        raise CheckpointError(f"{path} is not a dads checkpoint (no metadata)")
    meta = json.loads(arrays.pop(META_KEY).tobytes().decode())
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has format version {meta.get('format_version')}, expected {FORMAT_VERSION}"
        )
    if meta.get("sha256") != _digest(arrays):
        raise CheckpointError(f"{path} is corrupt (checksum mismatch)")
    extra = {k[len("extra/"):]: v for k, v in arrays.items() if k.startswith("extra/")}
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    restored = []
    for p, leaf in leaves:
        name = jax.tree_util.keystr(p)
        if name not in arrays:
            raise CheckpointMismatch(f"{path} does not fit this model: no array {name}")
        value = arrays[name]
        if value.shape != np.shape(leaf):
            raise CheckpointMismatch(
                f"{path} does not fit this model: {name} has shape {value.shape}, "
                f"the model needs {np.shape(leaf)}"
            )
        restored.append(value)
    expected = {jax.tree_util.keystr(p) for p, _ in leaves} | {f"extra/{k}" for k in extra}
    unexpected = sorted(set(arrays) - expected)
    if unexpected:
        raise CheckpointMismatch(f"{path} does not fit this model: unexpected array {unexpected[0]}")
    return jax.tree_util.tree_unflatten(treedef, restored), meta, extra
