"""Safe checkpoints: arrays in an ``.npz`` (never pickled) plus JSON metadata with a format
version, the config and a checksum; written atomically (temporary file, fsync, rename)."""

from __future__ import annotations

import hashlib
import json
import os
import re
import zipfile
from pathlib import Path
from typing import Any

import jax
import numpy as np

from dads import safe_io
from dads.errors import DISK_FULL_ERRNOS, CheckpointError, CheckpointMismatch, DiskFullError, disk_full

__all__ = ["CheckpointError", "CheckpointMismatch", "DiskFullError", "atomic_write_bytes", "load",
           "open_nofollow", "save"]  # fmt: skip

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


open_nofollow = safe_io.open_nofollow
_create_exclusive = safe_io.create_exclusive


def atomic_write_bytes(path: Path, write) -> None:
    """Call ``write(fileobj)`` on a temporary file, fsync it, and rename it to ``path``.

    The temporary file (``.NAME.tmp`` beside ``path``) is created exclusively and never through a
    symlink; the rename replaces whatever is at ``path`` (a symlink there is replaced, its target
    left alone). On any failure the temporary file is removed and ``path`` is unchanged; running
    out of space (ENOSPC, EDQUOT) raises ``DiskFullError`` with one line naming ``path`` and the
    run's last good checkpoint."""
    path = Path(path)
    try:
        safe_io.atomic_write(path, write)
    except OSError as e:
        if e.errno in DISK_FULL_ERRNOS and not isinstance(e, DiskFullError):
            raise disk_full(path) from None
        raise


def save(path: Path, tree: Any, meta: dict[str, Any], extra: dict[str, np.ndarray] | None = None):
    """Write the pytree ``tree`` (and optional extra named arrays) with ``meta`` to ``path``."""
    arrays = _flatten(tree)
    for k, v in (extra or {}).items():
        arrays[f"extra/{k}"] = np.asarray(v)
    full_meta = {"format_version": FORMAT_VERSION, "sha256": _digest(arrays), **meta}
    blob = np.frombuffer(json.dumps(full_meta).encode(), np.uint8)
    atomic_write_bytes(Path(path), lambda f: np.savez(f, **arrays, **{META_KEY: blob}))


TRAINING_META = ("iteration", "env_steps", "episodes", "rng")
"""What a rotating or kept training checkpoint (``ckpt_<N>.npz``) must hold to be resumed from."""
_CKPT_NAME = re.compile(r"ckpt_\d+\.npz")


def _meta_error(path: Path, why: str) -> CheckpointError:
    return CheckpointError(f"{path} has unreadable metadata: {why}")


def _read_meta(path: Path, raw: np.ndarray) -> dict[str, Any]:
    """The metadata dict of a checkpoint; CheckpointError for anything that is not a JSON object
    in UTF-8 (a file from elsewhere, or bytes changed on disk)."""
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise _meta_error(path, f"an array of {raw.dtype} with shape {raw.shape}, not bytes")
    try:
        meta = json.loads(raw.tobytes().decode("utf-8"))
    except UnicodeDecodeError:
        raise _meta_error(path, "not UTF-8") from None
    except RecursionError:
        raise _meta_error(path, "JSON nested too deeply") from None
    except ValueError as e:  # JSONDecodeError, or an int too long to convert
        raise _meta_error(path, f"not valid JSON ({str(e).splitlines()[0][:80]})") from None
    if not isinstance(meta, dict):
        raise _meta_error(path, f"a JSON {type(meta).__name__}, not an object")
    return meta


MAX_META_BYTES = 1 << 20
"""A checkpoint's metadata (config, counters, generator states) is a few KB."""
MAX_ENTRIES = 10_000
"""A checkpoint holds a few dozen arrays; a zip directory of more is no checkpoint."""


def _entry_shapes(path: Path, f, disk_size: int) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """The (shape, dtype) each array entry of the npz ``f`` declares, read from the zip directory
    and each entry's .npy header before any array is inflated. ``save`` stores entries
    uncompressed, so no entry of a checkpoint inflates to more than the file's ``disk_size``; an
    entry that would (a zip bomb), an entry whose declared shape does not fill exactly its
    inflated size, an object array, or metadata over ``MAX_META_BYTES`` is a CheckpointError:
    reading a hostile file takes no more memory than its size on disk."""
    with zipfile.ZipFile(f) as zf:
        infos = zf.infolist()
        if len(infos) > MAX_ENTRIES:
            raise CheckpointError(f"{path} is not a dads checkpoint ({len(infos)} entries)")
        shapes = {}
        for info in infos:
            name = info.filename.removesuffix(".npy")
            bound = MAX_META_BYTES if name == META_KEY else disk_size
            if info.file_size > bound:
                raise CheckpointError(f"{path}: entry {name[:80]} inflates to {info.file_size} bytes, more "
                                      f"than {bound} (a checkpoint is stored uncompressed)")  # fmt: skip
            with zf.open(info) as entry:
                version = np.lib.format.read_magic(entry)
                if version == (1, 0):
                    shape, _, dtype = np.lib.format.read_array_header_1_0(entry)
                elif version == (2, 0):
                    shape, _, dtype = np.lib.format.read_array_header_2_0(entry)
                else:
                    raise ValueError(f"npy format version {version}")
                header = entry.tell()
            if dtype.hasobject:
                raise CheckpointError(f"{path}: entry {name[:80]} is an array of Python objects")
            if header + int(np.prod(shape, dtype=object)) * dtype.itemsize != info.file_size:
                raise CheckpointError(f"{path}: entry {name[:80]} declares shape {shape} of {dtype}, which "
                                      f"does not fit its {info.file_size} bytes")  # fmt: skip
            shapes[name] = (tuple(shape), dtype)
    return shapes


def _read_file(path: Path, meta_only: bool = False, template_shapes: dict[str, tuple] | None = None
               ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:  # fmt: skip
    """(metadata, the other arrays by name) of a checkpoint file, no array but the metadata read
    when ``meta_only``; CheckpointError for a file that cannot be read or holds no metadata. The
    file must be a regular file (``safe_io.open_regular``: a FIFO or a symlink there is refused,
    never waited on or followed); its entries are checked before inflating (``_entry_shapes``),
    and those named in ``template_shapes`` (name: shape) must have that shape
    (CheckpointMismatch, before any array is read)."""
    try:
        with safe_io.open_regular(path) as f:
            shapes = _entry_shapes(path, f, os.fstat(f.fileno()).st_size)
            for name, want in (template_shapes or {}).items():
                if name in shapes and shapes[name][0] != tuple(want):
                    raise CheckpointMismatch(f"{path} does not fit this model: {name} has shape "
                                             f"{shapes[name][0]}, the model needs {tuple(want)}")  # fmt: skip
            f.seek(0)
            with np.load(f, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files if not meta_only or k == META_KEY}
    except CheckpointError:
        raise
    except Exception as e:  # a torn or foreign file: zipfile, OSError, ValueError, ...
        raise CheckpointError(f"cannot read checkpoint {path}: {type(e).__name__}: {e}") from None
    if META_KEY not in arrays:
        raise CheckpointError(f"{path} is not a dads checkpoint (no metadata)")
    return _read_meta(path, arrays.pop(META_KEY)), arrays


def read_meta(path: Path) -> dict[str, Any]:
    """The metadata of a checkpoint (``env_steps``, ``iteration``, ...) without reading its arrays
    or checking its checksum (``load`` does both): what a choice among checkpoints reads."""
    path = Path(path)
    meta, _ = _read_file(path, meta_only=True)
    _check_meta(path, meta, ())
    return meta


def _check_meta(path: Path, meta: dict[str, Any], require: tuple[str, ...]) -> None:
    """The fields a resume reads, each of the right type when present; those in ``require``
    present."""
    for key in require:
        if key not in meta:
            raise _meta_error(path, f"no {key!r}")
    for key in ("iteration", "env_steps", "episodes"):
        v = meta.get(key, 0)
        if isinstance(v, bool) or not isinstance(v, int) or v < 0:
            raise _meta_error(path, f"{key!r} must be a non-negative integer, got {v!r:.40}")
    for key in ("config", "env_spec"):
        if key in meta and not isinstance(meta[key], dict):
            raise _meta_error(path, f"{key!r} must be an object")
    if "rng" in meta:
        rng = meta["rng"]
        if not isinstance(rng, dict):
            raise _meta_error(path, "'rng' must be an object")
        for name in ("collector", "sample") if "rng" in require else ():
            if name not in rng:
                raise _meta_error(path, f"'rng' has no {name!r}")
        for name, state in rng.items():
            try:  # what the trainer does with it on resume, on a throwaway generator
                np.random.default_rng(0).bit_generator.state = state
            except Exception:
                raise _meta_error(path, f"'rng' {name!r} is not a generator state") from None


def load(path: Path, template: Any, require: tuple[str, ...] | None = None
         ) -> tuple[Any, dict[str, Any], dict[str, np.ndarray]]:  # fmt: skip
    """Read a checkpoint into the structure of ``template``; returns (tree, meta, extra).

    Raises CheckpointError if the file is unreadable, its metadata is not a JSON object with the
    fields a resume reads (``require``; by default ``TRAINING_META`` for a training checkpoint
    ``ckpt_<N>.npz`` and none for other files, e.g. an exported ``model.npz``), it fails its
    checksum, or was written for a different architecture (a missing, extra or differently shaped
    array: CheckpointMismatch)."""
    path = Path(path)
    if require is None:
        require = TRAINING_META if _CKPT_NAME.fullmatch(path.name) else ()
    leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    meta, arrays = _read_file(path, template_shapes={jax.tree_util.keystr(p): np.shape(v) for p, v in leaves})
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has format version {meta.get('format_version')!r:.40}, expected {FORMAT_VERSION}"
        )
    if meta.get("sha256") != _digest(arrays):
        raise CheckpointError(f"{path} is corrupt (checksum mismatch)")
    _check_meta(path, meta, require)
    extra = {k[len("extra/"):]: v for k, v in arrays.items() if k.startswith("extra/")}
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
