"""JAX's persistent compilation cache for the command line: a second ``dads plan`` loads the
programs the first one compiled instead of compiling them again.

The directory is ``$XDG_CACHE_HOME/dads/jax`` (``~/.cache/dads/jax``), moved by
``DADS_JAX_CACHE=DIR`` and turned off by ``DADS_JAX_CACHE=off``. An already-set
``JAX_COMPILATION_CACHE_DIR`` (JAX's own variable, the test suite's per-worker cache) is left as
it is.

Torn entries. JAX writes an entry in place (``Path.write_bytes``), so a process killed while
writing one (SIGKILL, power loss, a full disk) leaves a truncated file. JAX 0.10.2 then warns
("Error reading persistent compilation cache entry ...: incomplete or truncated stream") and
recompiles, but never replaces the entry (``LRUCache.put`` keeps an existing file): every later
start warns and recompiles that program again. So before enabling the cache, every entry
written since the last check is decompressed (the compressed stream carries a checksum, so a
truncated or partly written entry fails) and a failing one is deleted; JAX then writes it afresh.
The check reads only the entries newer than the stamp file ``.dads-checked``, so a warm start
pays a directory listing, not a read of the whole cache.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

ENV = "DADS_JAX_CACHE"
STAMP = ".dads-checked"
MIN_COMPILE_TIME_S = 0.0
"""Every program is written, however fast it compiled (JAX's default, 1 s, leaves out most of the
planner's programs, which compile in 0.05-0.9 s each; a warm ``dads plan`` on the Ant loads about
20 entries, 1.4 MB)."""


def cache_dir(environ=os.environ) -> Path | None:
    """The CLI's cache directory, or None: off, or JAX_COMPILATION_CACHE_DIR already names one."""
    if environ.get("JAX_COMPILATION_CACHE_DIR"):
        return None
    value = environ.get(ENV, "").strip()
    if value.lower() == "off":
        return None
    if value:
        return Path(value).expanduser()
    return Path(environ.get("XDG_CACHE_HOME") or "~/.cache").expanduser() / "dads" / "jax"


MEMO = ".dads-memo.json"
"""Small results kept beside the compiled programs (``memo``), e.g. a checkpoint's skill speed."""


def memo(key: dict[str, Any], compute: Callable[[], Any], environ=os.environ) -> Any:
    """``compute()``, remembered under ``key`` (JSON values) in the cache directory's ``MEMO``
    file, so that a repeated command skips the work (e.g. ``dads plan``'s 25-skill rollout behind
    ``delta_floor``: 2.4 s of a 6.3 s warm plan on the Ant). With the cache off (or the test
    suite's own JAX cache) it computes every time. An unreadable memo file is treated as empty;
    it is replaced atomically."""
    directory = cache_dir(environ)
    if directory is None:
        return compute()
    path = directory / MEMO
    name = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
    try:
        table = json.loads(path.read_text()) if path.is_file() else {}
    except (OSError, ValueError):
        table = {}
    table = table if isinstance(table, dict) else {}
    if name in table:
        return table[name]
    table[name] = value = compute()
    try:
        directory.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{MEMO}.{os.getpid()}.tmp")
        tmp.write_text(json.dumps(table))
        os.replace(tmp, path)
    except OSError:
        pass  # a read-only or full cache: the value is just not remembered
    return value


def drop_torn_entries(directory: Path) -> list[Path]:
    """Delete the cache entries written since the last check that do not decompress (torn by a
    killed writer); returns them. Stamps the directory with the time the check began, so entries
    written meanwhile are checked next time."""
    try:  # JAX's own reader (zstandard when installed, else zlib)
        from jax._src.compilation_cache import decompress_executable
    except ImportError:  # another JAX: its entries are zlib streams unless zstandard is installed
        decompress_executable = zlib.decompress

    began = time.time()
    stamp = directory / STAMP
    try:
        since = stamp.stat().st_mtime
    except OSError:
        since = float("-inf")
    dropped = []
    with os.scandir(directory) as entries:
        for entry in entries:
            if not entry.name.endswith("-cache") or not entry.is_file(follow_symlinks=False):
                continue
            try:
                if entry.stat(follow_symlinks=False).st_mtime < since:
                    continue
                with open(entry.path, "rb") as f:
                    decompress_executable(f.read())
            except FileNotFoundError:
                continue
            except Exception:  # noqa: BLE001 - zlib.error, zstd errors, a short read: torn
                try:
                    os.unlink(entry.path)
                    dropped.append(Path(entry.path))
                except OSError:
                    pass
    stamp.touch()
    os.utime(stamp, (began, began))
    return dropped


def enable(environ=os.environ) -> Path | None:
    """Turn on the persistent compilation cache (before anything compiles) in the directory of
    ``cache_dir``; returns it, or None when off, already set, or not writable (then nothing is
    cached and nothing fails)."""
    import jax

    directory = cache_dir(environ)
    if directory is None or jax.config.jax_compilation_cache_dir:
        return None
    try:
        directory.mkdir(parents=True, exist_ok=True)
        drop_torn_entries(directory)
    except OSError:
        return None
    jax.config.update("jax_compilation_cache_dir", str(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_TIME_S)
    return directory
