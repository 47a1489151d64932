"""Atomic, durable file writes shared by every writer in mapkeeper.

A file is written to a temporary sibling, fsynced, renamed over the target and
the directory fsynced, so a crash at any instant leaves the old file or the new
one, never a torn mix. The robot's map files, rendered configs and pose memory
all go through here.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from mapkeeper.errors import MapkeeperError

__all__ = ["atomic_write_bytes", "atomic_write_text", "fsync_dir", "replace_atomically"]


def fsync_dir(path: Path) -> None:
    """Flush a directory entry so a rename inside it survives power loss."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def _temp_sibling(target: Path) -> Iterator[tuple[int, Path]]:
    if not target.parent.is_dir():
        # an output path given on the command line into a folder that is not there is bad input
        raise MapkeeperError(f"cannot write {target.name}: the folder does not exist", path=target.parent)
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    tmp = Path(name)
    try:
        yield fd, tmp
    except BaseException:
        with contextlib.suppress(OSError):
            os.close(fd)
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_bytes(
    target: Path, data: bytes, *, mode: int = 0o644, durable: bool = True, sync_dir: bool = True
) -> None:
    """Write ``data`` to ``target`` atomically (temp + fsync + rename + dir fsync).

    ``durable=False`` skips the fsyncs for files that are cheap to regenerate
    (test output, previews); the rename stays atomic either way. ``sync_dir=False``
    leaves the directory fsync to a caller that writes many files into it and
    calls :func:`fsync_dir` once at the end.
    """
    target = Path(target)
    with _temp_sibling(target) as (fd, tmp):
        view = memoryview(data)
        while view:
            written = os.write(fd, view)
            view = view[written:]
        os.fchmod(fd, mode)
        if durable:
            os.fsync(fd)
        os.close(fd)
        tmp.replace(target)
    if durable and sync_dir:
        fsync_dir(target.parent)


def atomic_write_text(
    target: Path, text: str, *, mode: int = 0o644, durable: bool = True, sync_dir: bool = True
) -> None:
    """Write UTF-8 ``text`` atomically; see :func:`atomic_write_bytes`."""
    atomic_write_bytes(target, text.encode("utf-8"), mode=mode, durable=durable, sync_dir=sync_dir)


def replace_atomically(src: Path, dst: Path) -> None:
    """Rename ``src`` over ``dst`` (same filesystem) and make the rename durable."""
    Path(src).replace(dst)
    fsync_dir(Path(dst).parent)
