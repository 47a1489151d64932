"""Atomic, durable file writes shared by every writer in mapkeeper, and safe opening of inputs.

A file is written to a temporary sibling, fsynced, renamed over the target and
the directory fsynced, so a crash at any instant leaves the old file or the new
one, never a torn mix. The robot's map files, rendered configs and pose memory
all go through here.

The output-path rule (README, "Conventions"), one for every writer of the CLI: the missing
folders of an output path are created (as `render --out` always did, and as `ros2 bag record -o`
does), after every check of the input and just before the first file is written, so bad input
leaves no folder behind either. An output path that names an existing folder, or that runs
through a file, is bad input (exit 2 naming it). The library writers create folders only when
asked (``make_parents=True``); internal writers (the store, pose memory) never do, so a maps
folder that vanished is not silently re-created.

Inputs are opened with :func:`open_regular`: a FIFO, a device or a socket given as a map or spec
file is refused at once instead of blocking the reader forever.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from mapkeeper.errors import MapkeeperError

__all__ = [
    "NotRegularFile",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_output_path",
    "fsync_dir",
    "make_parent_folders",
    "open_regular",
    "replace_atomically",
]


class NotRegularFile(OSError):
    """An input path names a FIFO, device, socket or folder instead of a regular file."""

    def __init__(self, kind: str, path: Path) -> None:
        self.kind = kind
        super().__init__(f"is a {kind}, not a regular file")
        self.filename = str(path)
        self.strerror = f"is a {kind}, not a regular file"


def _kind(mode: int) -> str:
    for test, name in (
        (stat.S_ISDIR, "folder"),
        (stat.S_ISFIFO, "FIFO (named pipe)"),
        (stat.S_ISCHR, "character device"),
        (stat.S_ISBLK, "block device"),
        (stat.S_ISSOCK, "socket"),
    ):
        if test(mode):
            return name
    return "special file"


def open_regular(path: Path | str) -> BinaryIO:
    """Open ``path`` for binary reading, only when it is a regular file (symlinks to one are fine).

    The open itself is non-blocking, so a FIFO with no writer never hangs the caller, and the
    type is checked on the opened descriptor (no window between a check and the open).
    Raises NotRegularFile (an OSError) for anything else, or the OSError of the open.
    """
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOCTTY", 0)
    fd = os.open(path, flags)
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise NotRegularFile(_kind(mode), Path(path))
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def check_output_path(target: Path, *, make_parents: bool = False) -> None:
    """Refuse an output path that cannot be written (MapkeeperError, exit 2); writes nothing.

    Refused: a path onto an existing folder, a path whose nearest existing ancestor is a file,
    and (unless ``make_parents``, when :func:`make_parent_folders` will create them) a path into
    a folder that does not exist. Writers call it before their slow work so that a bad path
    fails first.
    """
    target = Path(target)
    if target.is_dir():
        raise MapkeeperError("is a folder: give a file name to write", path=target)
    parent = target.parent
    if parent.is_dir():
        return
    ancestor = parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if ancestor.exists() and not ancestor.is_dir():
        raise MapkeeperError(f"cannot write {target.name}: {ancestor} is a file, not a folder", path=target)
    if not make_parents:
        # the library writers never invent folders; the CLI passes make_parents (README conventions)
        raise MapkeeperError(f"cannot write {target.name}: the folder does not exist", path=parent)


def make_parent_folders(target: Path) -> None:
    """Create the missing folders above ``target`` (mode 0755 under the umask); MapkeeperError on failure."""
    parent = Path(target).parent
    check_output_path(target, make_parents=True)
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MapkeeperError(f"cannot create the folder: {exc.strerror or exc}", path=parent) from None


def fsync_dir(path: Path) -> None:
    """Flush a directory entry so a rename inside it survives power loss."""
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def _temp_sibling(target: Path) -> Iterator[tuple[int, Path]]:
    check_output_path(target)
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
