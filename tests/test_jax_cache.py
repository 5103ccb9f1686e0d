"""The CLI's persistent compilation cache (``dads.jax_cache``): where it is, and that a torn entry
(a writer killed mid-write) is dropped and written afresh instead of failing every later start."""

import os
import subprocess
import sys
import time
import zlib
from pathlib import Path

from dads.jax_cache import STAMP, cache_dir, drop_torn_entries

PRETRAINED = Path(__file__).parents[1] / "pretrained"


def test_cache_dir_default_moved_and_off(tmp_path):
    assert cache_dir({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "dads" / "jax"
    assert cache_dir({"HOME": "/nonexistent"}).parts[-3:] == (".cache", "dads", "jax")
    assert cache_dir({"DADS_JAX_CACHE": str(tmp_path / "c"), "XDG_CACHE_HOME": "/x"}) == tmp_path / "c"
    assert cache_dir({"DADS_JAX_CACHE": "off"}) is None
    assert cache_dir({"DADS_JAX_CACHE": "OFF"}) is None
    assert cache_dir({"JAX_COMPILATION_CACHE_DIR": str(tmp_path)}) is None  # JAX's own: left to JAX


def test_torn_entries_are_dropped_once_checked(tmp_path):
    whole = zlib.compress(b"\0" * 8 + b"executable" * 1000)
    (tmp_path / "a-cache").write_bytes(whole)
    (tmp_path / "b-cache").write_bytes(whole[: len(whole) // 2])  # a writer killed mid-write
    (tmp_path / "c-cache").write_bytes(b"")  # killed between open and write
    (tmp_path / "other").write_bytes(b"not an entry")
    assert sorted(p.name for p in drop_torn_entries(tmp_path)) == ["b-cache", "c-cache"]
    assert sorted(p.name for p in tmp_path.iterdir()) == [STAMP, "a-cache", "other"]
    # entries older than the last check are not read again (a warm start lists, it does not read)
    old = time.time() - 60
    (tmp_path / "d-cache").write_bytes(b"torn")
    os.utime(tmp_path / "d-cache", (old, old))
    assert drop_torn_entries(tmp_path) == []
    (tmp_path / "e-cache").write_bytes(b"torn")  # written after the check began: checked next time
    assert [p.name for p in drop_torn_entries(tmp_path)] == ["e-cache"]


def _plan(env, out):
    return subprocess.run([sys.executable, "-m", "dads.cli", "plan", "--run", PRETRAINED / "point-mass-dads",
                           "--goal", "3,3", "--steps", "5", "--out", out], capture_output=True, text=True,
                          env=env, timeout=300)  # fmt: skip


def test_cli_caches_in_the_user_cache_and_survives_a_torn_entry(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("JAX_COMPILATION_CACHE_DIR", "DADS_JAX_CACHE")}
    env["XDG_CACHE_HOME"] = str(tmp_path / "xdg")
    r = _plan(env, tmp_path / "out")
    assert r.returncode == 0, r.stderr[-2000:]
    entries = sorted((tmp_path / "xdg" / "dads" / "jax").glob("*-cache"))
    assert len(entries) > 5
    for e in entries:  # every entry torn, as by a SIGKILL while JAX wrote it (JAX writes in place)
        e.write_bytes(e.read_bytes()[: e.stat().st_size // 2])
    # JAX alone would warn "Error reading persistent compilation cache entry" and recompile at
    # this start and every later one (it never replaces an existing entry): the CLI drops them first
    r = _plan(env, tmp_path / "out")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "persistent compilation cache" not in r.stderr, r.stderr[-2000:]
    again = sorted((tmp_path / "xdg" / "dads" / "jax").glob("*-cache"))
    assert len(again) > 5  # written afresh (those compiled in over MIN_COMPILE_TIME_S this time)
    for e in again:
        zlib.decompress(e.read_bytes())  # whole again


def test_memo_remembers_a_value_per_key_and_computes_when_the_cache_is_off(tmp_path):
    from dads.jax_cache import MEMO, memo

    env = {"DADS_JAX_CACHE": str(tmp_path / "c")}
    calls = []

    def compute():
        calls.append(1)
        return 0.25

    assert memo({"a": 1}, compute, env) == 0.25 and memo({"a": 1}, compute, env) == 0.25
    assert len(calls) == 1  # the second came from the memo file
    assert memo({"a": 2}, compute, env) == 0.25 and len(calls) == 2  # another key
    (tmp_path / "c" / MEMO).write_text("{torn")  # unreadable: treated as empty, then rewritten
    assert memo({"a": 1}, compute, env) == 0.25 and len(calls) == 3
    assert memo({"a": 1}, compute, env) == 0.25 and len(calls) == 3
    off = {"DADS_JAX_CACHE": "off"}
    memo({"a": 1}, compute, off)
    memo({"a": 1}, compute, off)
    assert len(calls) == 5
