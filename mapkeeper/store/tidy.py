"""Rotation and tidying: what may go once a version is kept, freed off the save's critical path.

Only the kept version plus the newest ``maps.history`` others stay; the same count for quarantine. A
doomed folder is renamed to ``.del-*`` first (instant and atomic), so no half version is ever visible;
freeing its blocks (a 13.5 MB unlink costs milliseconds) and dropping objects no version references
(link count 1) runs on a worker thread. It may outlive the store lock (the process waits for it at
exit). That is safe: only ``.del-*`` / ``.done-*`` folders and objects at link count 1 are removed, and a
writer whose dedupe link to such an object fails keeps its own copy instead.
"""

from __future__ import annotations

import contextlib
import secrets
import shutil
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from mapkeeper.mapfolder import MapFolder
from mapkeeper.store.history import History

__all__ = ["Tidier"]


class Tidier:
    """Rotation of history and quarantine, background freeing, and the leftovers of killed writers."""

    def __init__(self, folder: MapFolder, history: History, keep: int) -> None:
        self.folder = folder
        self.history = history
        self.keep = keep
        self._tidy: list[Future[None]] = []
        self._workers: ThreadPoolExecutor | None = None

    @property
    def pool(self) -> ThreadPoolExecutor:
        """Two worker threads for flushing and tidying, made on first use and reused by every save."""
        if self._workers is None:
            self._workers = ThreadPoolExecutor(max_workers=2, thread_name_prefix="mapkeeper-store")
        return self._workers

    def wait(self) -> None:
        """Wait until the background freeing of rotated-out versions is done (tests, benchmarks, exit)."""
        while self._tidy:
            self._tidy.pop().result()

    def close(self) -> None:
        """Finish background tidying and stop the worker threads (before a fork, at exit)."""
        self.wait()
        if self._workers is not None:
            self._workers.shutdown(wait=True)
            self._workers = None

    def rotate(self) -> None:
        """Keep the kept version plus the newest ``keep`` others; same for quarantine; drop orphan objects."""
        doomed: list[Path] = []
        others = [v for v in self.history.versions() if not v.kept]
        for v in others[self.keep :]:
            doomed.append(_doom(v.path))
        q_dir = self.folder.quarantine_dir
        if q_dir.is_dir():
            q = sorted((d for d in q_dir.iterdir() if d.is_dir()), key=lambda d: d.stat().st_mtime_ns)
            for d in q[: max(0, len(q) - self.keep)]:
                doomed.append(_doom(d))
        self._tidy.append(self.pool.submit(self._free, doomed))

    def free(self, doomed: list[Path]) -> None:
        """Delete already renamed-away folders (``.del-*``) in the background."""
        if doomed:
            self._tidy.append(self.pool.submit(self._free, doomed))

    def discard(self, folder: Path) -> None:
        """Delete a used staging folder in the background (after the commit point, nothing needs it)."""
        gone = folder.with_name(f".done-{folder.name}")
        try:
            folder.rename(gone)
        except OSError:
            shutil.rmtree(folder, ignore_errors=True)
            return
        self._tidy.append(self.pool.submit(self._free, [gone]))

    def _free(self, doomed: list[Path]) -> None:
        for d in doomed:
            shutil.rmtree(d, ignore_errors=True)
        with contextlib.suppress(OSError):
            self.gc_objects()

    def gc_objects(self) -> None:
        """Drop the objects no version links to any more (link count 1)."""
        objects = self.folder.objects
        if not objects.is_dir():
            return
        for obj in objects.iterdir():
            with contextlib.suppress(FileNotFoundError):
                if obj.stat().st_nlink <= 1:
                    obj.unlink()

    def clean_leftovers(self) -> None:
        """Under the lock: remove the staging folders, ``.tmp-*`` / ``.del-*`` versions and temporary links
        that a killed writer left."""
        f = self.folder
        for d in list(f.staging.iterdir()) if f.staging.is_dir() else []:
            shutil.rmtree(d, ignore_errors=True)
        for top in (f.history_dir, f.checkout_dir):
            for d in top.iterdir() if top.is_dir() else []:
                if d.name.startswith((".tmp-", ".del-")):
                    shutil.rmtree(d, ignore_errors=True)
        for top in (f.meta, f.root):
            for p in top.glob(".*.tmp"):
                if p.is_symlink():
                    p.unlink()


def _doom(d: Path) -> Path:
    # Rename first, so a crash mid-delete never leaves a half version that verify would call missing.
    gone = d.parent / f".del-{d.name}-{secrets.token_hex(3)}"
    d.rename(gone)
    return gone
