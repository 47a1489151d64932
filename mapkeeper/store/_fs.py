"""File-level building blocks of the store: hashing, durable links and renames, the store lock.

Everything here works on one filesystem (the maps directory): hard links and
renames never cross a mount, which is what makes them atomic.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import hashlib
import json
import mmap
import os
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from mapkeeper.errors import StoreError, StoreLocked
from mapkeeper.fsutil import fsync_dir

__all__ = [
    "Digests",
    "HashCache",
    "StoreDiskFull",
    "StoreLock",
    "StoreNotWritable",
    "SupervisorLock",
    "SupervisorRunning",
    "clone_file",
    "free_bytes",
    "hash_and_fsync",
    "hash_file",
    "os_error_message",
    "replace_symlink",
    "store_os_error",
    "utc_now",
]


def utc_now() -> datetime:
    """The current time in UTC (stamps are UTC: robots change time zones, UTC never repeats an hour)."""
    return datetime.now(timezone.utc)


def hash_file(path: Path, *, fsync: bool = False) -> tuple[str, int]:
    """sha256 hex digest and size of ``path``; optionally fsync it on the same descriptor.

    The file is hashed through mmap: no copy into Python buffers, and hashlib releases the
    GIL for the whole update (a 13.5 MB graph takes about 10 ms here).
    """
    h = hashlib.sha256()
    fd = os.open(path, os.O_RDONLY)
    try:
        size = os.fstat(fd).st_size
        if size:
            with mmap.mmap(fd, size, access=mmap.ACCESS_READ) as m:
                h.update(m)
        if fsync:
            os.fsync(fd)
    finally:
        os.close(fd)
    return h.hexdigest(), size


class Digests:
    """sha256 + size of files, hashed by the caller while one background thread fsyncs them.

    Created as soon as the staged files are known, so the flush to disk runs while the caller
    checks the image and then hashes (fsync and hashlib both release the GIL): a save pays about
    max(hash, flush) instead of their sum. One thread only: starting more costs more than it
    saves under the GIL's 5 ms switch interval. :meth:`result` hashes, waits for the flush and
    re-raises its first error.
    """

    def __init__(self, paths: list[Path], pool: ThreadPoolExecutor) -> None:
        self.paths = list(paths)
        self._errors: list[OSError] = []
        self._flusher = pool.submit(self._flush)

    def _flush(self) -> None:
        for p in self.paths:
            try:
                fd = os.open(p, os.O_RDONLY)
                try:
                    os.fsync(fd)
                finally:
                    os.close(fd)
            except OSError as exc:
                self._errors.append(exc)

    def wait(self) -> None:
        """Only wait for the flush (a refused save needs no digests)."""
        self._flusher.result()

    def result(self) -> dict[Path, tuple[str, int]]:
        """Hash every file that still exists; wait for the flush; the digests by path."""
        digests: dict[Path, tuple[str, int]] = {}
        try:
            for p in self.paths:
                with contextlib.suppress(FileNotFoundError):
                    digests[p] = hash_file(p)
        finally:
            self._flusher.result()
        if self._errors:
            raise self._errors[0]
        return digests


def hash_and_fsync(paths: list[Path]) -> list[tuple[str, int]]:
    """sha256 + size of each file, fsynced durably (small files; see :class:`Digests` for the big pair)."""
    return [hash_file(p, fsync=True) for p in paths]


class HashCache:
    """Hashes by inode: versions share inodes (hard links), so one verify reads each object once."""

    def __init__(self) -> None:
        self._seen: dict[tuple[int, int, int, int], str] = {}

    def digest(self, path: Path) -> tuple[str, int]:
        """sha256 and size of ``path``, read once per (device, inode, size, mtime)."""
        st = path.stat()
        key = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
        if key not in self._seen:
            self._seen[key] = hash_file(path)[0]
        return self._seen[key], st.st_size


def replace_symlink(link: Path, target: str) -> None:
    """Point ``link`` at ``target`` with one atomic rename of a fresh symlink, then fsync the directory.

    A reader opening ``link`` at any instant follows either the old target or the
    new one; there is no moment without a link.
    """
    tmp = link.with_name(f".{link.name}.{os.getpid()}.tmp")
    with contextlib.suppress(FileNotFoundError):
        tmp.unlink()
    tmp.symlink_to(target)
    tmp.replace(link)
    fsync_dir(link.parent)


_FICLONE = 0x40049409
"""ioctl FICLONE (linux/fs.h): share the source's blocks copy-on-write (btrfs, XFS with reflink, bcachefs)."""


def clone_file(src: Path, dest: Path, *, mode: int = 0o444) -> None:
    """Make ``dest`` a file of its own with ``src``'s content, fsynced: a reflink where the filesystem has
    them (no blocks copied), else an in-kernel copy (``copy_file_range``, falling back to ``sendfile``).

    ``dest`` must not exist. A write into ``dest`` later can never reach ``src``: they are two inodes.
    """
    fin = os.open(src, os.O_RDONLY)
    try:
        fout = os.open(dest, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            try:
                fcntl.ioctl(fout, _FICLONE, fin)
            except OSError:
                size = os.fstat(fin).st_size
                done = 0
                while done < size:
                    try:
                        n = os.copy_file_range(fin, fout, size - done, done, done)
                    except OSError as exc:
                        if exc.errno not in (errno.EXDEV, errno.ENOSYS, errno.EOPNOTSUPP, errno.EINVAL):
                            raise
                        os.lseek(fout, done, os.SEEK_SET)  # copy_file_range with offsets left it at 0
                        n = os.sendfile(fout, fin, done, size - done)
                    if n == 0:
                        raise OSError(errno.EIO, f"{src} shrank while it was copied", str(src)) from None
                    done += n
            os.fchmod(fout, mode)
            os.fsync(fout)
        finally:
            os.close(fout)
    finally:
        os.close(fin)


def free_bytes(path: Path) -> int:
    """Bytes an unprivileged writer may still use on the filesystem holding ``path``."""
    st = os.statvfs(path)
    return st.f_bavail * st.f_frsize


def os_error_message(exc: OSError) -> str:
    """A short text for an OSError, naming a full disk plainly."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device (disk full)"
    text = exc.strerror or str(exc)
    return f"{text} ({exc.filename})" if exc.filename else text


class StoreNotWritable(StoreError):
    """The maps folder cannot be written (read-only filesystem, no permission): nothing was changed."""


class StoreDiskFull(StoreNotWritable):
    """The maps filesystem is full (ENOSPC / EDQUOT): the kept map is untouched; try again once there is room.

    The supervisor catches this one to keep running and retry its save later.
    """


_NOT_WRITABLE = (errno.EROFS, errno.EACCES, errno.EPERM)


def store_os_error(exc: OSError, root: Path, prefix: str) -> StoreError:
    """The StoreError for an OSError met by a writer of the store at ``root``: ``<root>: <prefix>: <cause>``.

    One line naming the folder and the cause; :class:`StoreDiskFull` for a full disk,
    :class:`StoreNotWritable` for a read-only or not-writable folder, else a plain StoreError.
    """
    cause = os_error_message(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return StoreDiskFull(f"{prefix}: {cause}", path=root)
    if exc.errno in _NOT_WRITABLE:
        return StoreNotWritable(f"{prefix}: {cause} (running as {_user()})", path=root)
    return StoreError(f"{prefix}: {cause}", path=root)


def _user() -> str:
    import pwd

    try:
        return pwd.getpwuid(os.geteuid()).pw_name
    except KeyError:
        return f"uid {os.geteuid()}"


@dataclass(frozen=True)
class Holder:
    """Who holds the store lock (written into the lock file by the holder)."""

    owner: str
    pid: int
    since: str

    def describe(self) -> str:
        """``supervisor (pid 1234, since 2026-10-06T15:37:09Z)``."""
        return f"{self.owner} (pid {self.pid}, since {self.since})"


class StoreLock:
    """One exclusive ``flock`` on ``<store>/.mapkeeper/lock``; the holder writes its name and pid into it.

    flock belongs to the open file description, so the kernel drops it when the
    holder dies (even by SIGKILL): a crashed supervisor never leaves the store
    locked. Re-entrant within one :class:`StoreLock` object.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None
        self._depth = 0

    @property
    def held(self) -> bool:
        """True while this object holds the lock."""
        return self._depth > 0

    def holder(self) -> Holder | None:
        """The holder recorded in the lock file, or None when nobody recorded one."""
        try:
            raw = self.path.read_text(encoding="utf-8")
            doc = json.loads(raw)
            return Holder(str(doc["owner"]), int(doc["pid"]), str(doc["since"]))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def is_locked(self) -> bool:
        """True when someone (another process or another StoreLock here) holds the lock right now."""
        if self._depth:
            return True
        try:
            fd = os.open(self.path, os.O_RDONLY)
        except FileNotFoundError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        finally:
            os.close(fd)
        return False

    def acquire(self, owner: str, wait_s: float = 0.0) -> None:
        """Take the lock, waiting up to ``wait_s`` seconds; StoreLocked names the holder when refused."""
        if self._depth:
            self._depth += 1
            return
        root = self.path.parent.parent
        try:
            self.path.parent.mkdir(exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise store_os_error(exc, root, "cannot take the store lock, nothing was changed") from None
        deadline = time.monotonic() + wait_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    os.close(fd)
                    who = self.holder()
                    by = who.describe() if who else "another process"
                    waited = f" after waiting {wait_s:g} s" if wait_s > 0 else ""
                    raise StoreLocked(
                        f"the map store is locked by {by}{waited}: only one writer (supervisor, CLI, playbook) "
                        "may change the maps at a time; try again when it is done",
                        path=self.path.parent.parent,
                    ) from None
                time.sleep(0.02)
        record = {"owner": owner, "pid": os.getpid(), "since": utc_now().strftime("%Y-%m-%dT%H:%M:%SZ")}
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(record).encode("utf-8"), 0)
        except OSError:  # a full disk: the lock itself holds; only the holder's name is not recorded
            pass
        self._fd = fd
        self._depth = 1

    def release(self) -> None:
        """Drop one level; the last one clears the holder record and unlocks."""
        if not self._depth:
            raise StoreError("store lock released but not held (a bug in the caller)")
        self._depth -= 1
        if self._depth:
            return
        fd, self._fd = self._fd, None
        assert fd is not None
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)

    @contextlib.contextmanager
    def hold(self, owner: str, wait_s: float = 0.0) -> Iterator[None]:
        """Context manager around :meth:`acquire` / :meth:`release`."""
        self.acquire(owner, wait_s)
        try:
            yield
        finally:
            self.release()


class SupervisorRunning(StoreLocked):
    """Another supervisor holds the maps folder: two would both save, and the last save would win."""


@dataclass(frozen=True)
class SupervisorHolder:
    """Who holds the supervisor lock: written into the lock file by the holder when it takes it."""

    pid: int
    user: str
    command: str
    since: str

    def describe(self) -> str:
        """``pid 1234 (user robot, command 'mapkeeper supervise ...', since 2026-10-06T15:37:09Z)``."""
        return f"pid {self.pid} (user {self.user}, command {self.command!r}, since {self.since})"


class SupervisorLock:
    """``<store>/.mapkeeper/supervisor.lock``: one ``flock`` held by an open descriptor for a process's life.

    Separate from the short writer lock (:class:`StoreLock`): a supervisor takes this once at start and
    keeps it until it exits, while it takes the writer lock only around each save. The kernel drops the
    lock with the descriptor, so a killed supervisor (even by SIGKILL) never blocks the next one. The
    descriptor is close-on-exec: programs the supervisor starts do not inherit the lock.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fd: int | None = None

    @property
    def held(self) -> bool:
        """True while this object holds the lock."""
        return self._fd is not None

    def holder(self) -> SupervisorHolder | None:
        """The holder recorded in the lock file, or None."""
        try:
            doc = json.loads(self.path.read_text(encoding="utf-8"))
            return SupervisorHolder(int(doc["pid"]), str(doc["user"]), str(doc["command"]), str(doc["since"]))
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def acquire(self, command: str) -> None:
        """Take the lock for this process's life; SupervisorRunning naming the holder when another has it."""
        if self._fd is not None:
            return
        root = self.path.parent.parent
        try:
            self.path.parent.mkdir(exist_ok=True)
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            raise store_os_error(exc, root, "cannot take the supervisor lock") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            who = self.holder()
            raise SupervisorRunning(
                f"another supervisor already runs on this maps folder: {who.describe() if who else 'a process'}"
                "; two would both save and the last save would win: stop it first",
                path=root,
            ) from None
        record = {
            "pid": os.getpid(),
            "user": _user(),
            "command": command,
            "since": utc_now().strftime("%Y-%m-%dT%H:%M:%SZ"),
        }
        with contextlib.suppress(OSError):  # a full disk: the lock holds, only the record is missing
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(record).encode("utf-8"), 0)
        self._fd = fd

    def release(self) -> None:
        """Give the lock up (at a clean stop; an exit drops it anyway)."""
        fd, self._fd = self._fd, None
        if fd is None:
            return
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)
