"""One writer and one reader for every file the package writes or reads back.

Writing (``atomic_write``, ``write_bytes``, ``write_text``, ``write_csv``): the bytes go to a new
temporary file beside the destination, created with ``O_CREAT | O_EXCL | O_NOFOLLOW`` (a stale
one left by a crash, or a symbolic link planted at its name, is unlinked first: the link itself,
never its target), fsynced, then renamed over the destination. A symlink at the destination is
thus replaced, never written through; a killed process leaves the old file or the new one, never
half of one. ``temporary_path`` is the same for a writer that needs a path (ffmpeg), with a
random temporary name. ``open_nofollow`` opens a file written in place (the lock, an appended
log) without following a link.

Reading (``read_bytes``, ``read_text``, ``open_regular``): the file is opened with
``O_NOFOLLOW | O_NONBLOCK`` and must be a regular file (``fstat``) of at most ``limit`` bytes: a
symlink, a FIFO (which would block the reader forever), a device or a directory is refused with
``UnsafeFile`` (an OSError naming the file and what it is), as is a file over the bound.

Errors are plain OSErrors carrying the file name (a full disk: ENOSPC / EDQUOT); the callers turn
them into their one line. A leaf module: it imports nothing of the package.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import os
import stat
import uuid
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import IO, Any

__all__ = ["UnsafeFile", "atomic_write", "create_exclusive", "open_nofollow", "open_regular", "read_bytes",
           "read_text", "temporary_path", "write_bytes", "write_csv", "write_text"]  # fmt: skip

_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_NOFOLLOW_FLAGS = {"r": os.O_RDONLY, "w": os.O_WRONLY | os.O_CREAT | os.O_TRUNC,
                   "a": os.O_WRONLY | os.O_CREAT | os.O_APPEND,
                   "x": os.O_WRONLY | os.O_CREAT | os.O_EXCL}  # fmt: skip


MAX_FIGURE_BYTES = 64 << 20
"""A figure the package drew is well under a few MB: the bound of one read back to be copied."""


class UnsafeFile(OSError):
    """A file the reader refuses: not a regular file (a symlink, a FIFO, a device, a directory)
    or over its size bound. ``str()`` is one line: "PATH: is a FIFO, not a regular file"."""

    def __init__(self, code: int, why: str, path: str | Path):
        super().__init__(code, why, str(path))

    def __str__(self) -> str:
        return f"{self.filename}: {self.strerror}"


def open_nofollow(path: str | Path, mode: str = "w", **kwargs: Any) -> IO:
    """``open(path, mode)`` that never follows a symbolic link at ``path`` (OSError ELOOP): a link
    planted in a run directory does not get its target overwritten. For files written in place
    (the lock file, an appended log); ``kwargs`` go to ``open`` (``newline``, ``encoding``)."""
    base = mode.replace("b", "").replace("t", "")
    flags = _NOFOLLOW_FLAGS[base.rstrip("+")]
    if base.endswith("+"):
        flags = (flags & ~os.O_WRONLY) | os.O_RDWR
    fd = os.open(path, flags | os.O_NOFOLLOW | _CLOEXEC, 0o666)
    try:
        return os.fdopen(fd, mode, **kwargs)
    except BaseException:
        os.close(fd)
        raise


def create_exclusive(tmp: str | Path) -> int:
    """A new file at ``tmp`` (O_CREAT | O_EXCL | O_NOFOLLOW), mode 0666 less the umask. A stale one
    left by a crashed writer, or a symlink planted there, is unlinked first (the link itself, never
    its target)."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | _CLOEXEC
    for attempt in range(3):
        try:
            return os.open(tmp, flags, 0o666)
        except FileExistsError:
            if attempt == 2:
                raise
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)  # a directory there is an OSError: not ours to remove
    raise AssertionError("unreachable")


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY | _CLOEXEC)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> None:
    """Call ``write(fileobj)`` on a temporary file (``.NAME.tmp`` beside ``path``, created by
    ``create_exclusive``), fsync it, and rename it to ``path`` (a symlink there is replaced, its
    target left alone); then fsync the directory. On any failure the temporary file is removed
    and ``path`` is unchanged."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        fd = create_exclusive(tmp)
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
            raise
        _fsync_dir(path.parent)
    except OSError as e:
        if e.filename is None and e.errno is not None:  # what the CLI's disk-full line names
            e.filename = str(path)
        raise


def write_bytes(path: str | Path, data: bytes) -> None:
    """``data`` to ``path``, atomically and never through a link (``atomic_write``)."""
    atomic_write(path, lambda f: f.write(data))


def write_text(path: str | Path, text: str) -> None:
    """``text`` (UTF-8) to ``path``, atomically and never through a link (``atomic_write``)."""
    write_bytes(path, text.encode("utf-8"))


def write_csv(path: str | Path, fieldnames: list[str], rows: Iterable[dict[str, Any]],
              lineterminator: str = "\n", **kwargs: Any) -> None:  # fmt: skip
    """A header and ``rows`` (``csv.DictWriter``; ``kwargs`` go to it) to ``path``, atomically and
    never through a link."""
    out = io.StringIO()
    w = csv.DictWriter(out, fieldnames=fieldnames, lineterminator=lineterminator, **kwargs)
    w.writeheader()
    w.writerows(rows)
    write_text(path, out.getvalue())


@contextlib.contextmanager
def temporary_path(path: str | Path) -> Iterator[Path]:
    """A new, empty file with a random name beside ``path`` (created by ``create_exclusive``), for
    a writer that needs a path (ffmpeg): on a normal exit it is fsynced and renamed to ``path``;
    on an error it is removed. A link planted at any fixed name is never written through."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.tmp")
    os.close(create_exclusive(tmp))
    try:
        yield tmp
        fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW | _CLOEXEC)
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise UnsafeFile(errno.EINVAL, "was replaced by something not a regular file", tmp)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
        _fsync_dir(path.parent)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISFIFO, "a FIFO"), (stat.S_ISDIR, "a directory"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):  # fmt: skip
        if test(mode):
            return name
    return "not a regular file"


def open_regular(path: str | Path, limit: int | None = None) -> IO[bytes]:
    """``path`` opened for reading as a binary file object, if it is a regular file of at most
    ``limit`` bytes (None: any size); else ``UnsafeFile``. Never follows a symlink at ``path`` and
    never blocks (a FIFO is refused, not waited on). FileNotFoundError as ``open`` gives it."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | _CLOEXEC)
    except OSError as e:
        if e.errno == errno.ELOOP and os.path.islink(path):
            raise UnsafeFile(errno.ELOOP, "is a symbolic link, not a regular file", path) from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = _kind(st.st_mode)
            raise UnsafeFile(errno.EINVAL, f"is {kind}, not a regular file" if kind[0] == "a" else kind, path)
        if limit is not None and st.st_size > limit:
            raise UnsafeFile(errno.EFBIG, f"is {st.st_size} bytes, over the {limit} a file of its kind may "
                             "be", path)  # fmt: skip
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path: str | Path, limit: int) -> bytes:
    """The bytes of ``path`` (``open_regular``: a regular file of at most ``limit`` bytes; a file
    that grows past it while read is refused too)."""
    with open_regular(path, limit) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise UnsafeFile(errno.EFBIG, f"is over the {limit} bytes a file of its kind may be", path)
    return data


def read_text(path: str | Path, limit: int) -> str:
    """``read_bytes`` decoded as UTF-8 (UnicodeDecodeError for other bytes)."""
    return read_bytes(path, limit).decode("utf-8")
