"""The kept copy: the files slam_toolbox and navigation open, as inodes of their own, never history's.

A kept or live name resolves ``room.posegraph -> .mapkeeper/current/room.posegraph``, ``.mapkeeper/current
-> checkout/<stamp>``, and ``checkout/<stamp>/room.posegraph`` is a copy of ``history/<stamp>/room.posegraph``
(a reflink where the filesystem has them, else a real copy). A write through a kept name (an operator's
``sudo cp new.posegraph ~/maps/room.posegraph``: root ignores the 0444 mode) therefore changes only that
copy: every history version, and the content-addressed object other versions share, stays as it was
(issue 10.9). The copy records each file's size and mtime in ``.state.json``; a file that no longer
matches them and no longer has the manifest's checksum (written through, replaced, removed) is named by
``verify`` and put back from the intact history by the next writer, the written file kept aside in
``.mapkeeper/replaced/`` so nothing is lost.

The copy of a version is made and flushed before ``current`` moves to it, with one rename(2): the commit
point. ``current`` names the kept version (its stamp) and holds the kept names' files at once, so the two
can never disagree. Before this layout ``current`` pointed at ``../history/<stamp>`` itself; such a
pointer still names the kept version (:func:`read_current`), and the next writer moves it to a copy.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import shutil
from dataclasses import dataclass
from pathlib import Path

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import atomic_write_text, fsync_dir
from mapkeeper.mapfolder import HISTORY, META, MapFolder
from mapkeeper.store._fs import HashCache, clone_file, hash_file, replace_symlink
from mapkeeper.store.version import Problem, Version, check_name

__all__ = ["CHECKOUT", "STATE", "Checkout", "Pointer", "read_current", "read_pointer"]

CHECKOUT = "checkout"
STATE = ".state.json"

Stat = tuple[int, int]


def _stat(p: Path) -> Stat:
    """Size and mtime: a write changes them; a copy of the whole folder (cp -a, rsync -a) keeps them."""
    st = p.lstat()
    return st.st_size, st.st_mtime_ns


def read_pointer(link: Path, parent: str, base: Path) -> tuple[str | None, str | None]:
    """``(stamp, None)`` when ``link`` is the symlink ``<parent>/<stamp>`` resolving to a folder in ``base``.

    Else ``(None, why)``; ``(None, None)`` when there is no link at all. A pointer must be relative and
    stay inside the store: ``ln -sfn /elsewhere/<stamp> .mapkeeper/current`` would make slam_toolbox load
    files the store never checked (issue 14.5).
    """
    if not os.path.lexists(link):
        return None, None
    if not link.is_symlink():
        return None, "is not a symlink (was the folder copied with a tool that follows or drops links?)"
    target = str(link.readlink())
    stamp = target.rsplit("/", 1)[-1]
    try:
        check_name(stamp, "stamp")
    except ValueError:
        return None, f"points at {target!r}, not {parent}/<stamp>"
    if target != f"{parent}/{stamp}":
        return None, f"points at {target!r}, not {parent}/{stamp} inside the store"
    resolved = link.parent / target
    try:
        inside = resolved.resolve(strict=True).parent == base.resolve(strict=True)
    except (OSError, RuntimeError):
        return None, f"points at {target!r}, which is gone"
    if not inside or not resolved.is_dir():
        return None, f"points at {target!r}, which resolves outside {base}"
    return stamp, None


@dataclass(frozen=True)
class Pointer:
    """What ``.mapkeeper/current`` says: the kept stamp, or why it is not the store's pointer.

    ``legacy``: the layout before the kept copy (``../history/<stamp>``): valid, but the kept names then
    resolve into history itself, so :meth:`~mapkeeper.store.MapStore.verify` names it and the next
    writer moves it to a copy.
    """

    stamp: str | None
    problem: str | None
    legacy: bool = False


def read_current(folder: MapFolder) -> Pointer:
    """Read ``.mapkeeper/current`` of ``folder`` (see :class:`Pointer`)."""
    stamp, why = read_pointer(folder.current, CHECKOUT, folder.checkout_dir)
    if stamp is None and why is not None:
        old, old_why = read_pointer(folder.current, f"../{HISTORY}", folder.history_dir)
        if old is not None:
            return Pointer(old, None, legacy=True)
        if str(folder.current.readlink() if folder.current.is_symlink() else "").startswith(f"../{HISTORY}/"):
            why = old_why
    return Pointer(stamp, why)


class Checkout:
    """The kept copy of one maps folder: ``.mapkeeper/checkout/<stamp>/``, which ``current`` points at."""

    def __init__(self, folder: MapFolder) -> None:
        self.folder = folder
        self.dir = folder.checkout_dir

    def make(self, version: Version) -> Path:
        """Copy ``version``'s files (from history) into ``checkout/<stamp>``, each flushed; return the folder."""
        return self.install(self.prepare({n: version.path / n for n in version.files}), version)

    def prepare(self, files: dict[str, Path]) -> Path:
        """Copy ``files`` (name -> body) into a fresh ``checkout/.tmp-*`` folder, flushed; return it.

        A save runs this on a worker thread while it hashes the staged files, so the copy's write and
        flush overlap the hashing and the staged files' own flush.
        """
        self.dir.mkdir(parents=True, exist_ok=True)
        tmp = self.dir / f".tmp-{secrets.token_hex(4)}"
        tmp.mkdir()
        try:
            state: dict[str, Stat] = {}
            for name, src in sorted(files.items()):
                clone_file(src, tmp / name)
                state[name] = _stat(tmp / name)
            atomic_write_text(tmp / STATE, json.dumps(state, sort_keys=True) + "\n", mode=0o444)
            fsync_dir(tmp)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return tmp

    def install(self, tmp: Path, version: Version) -> Path:
        """Rename a prepared copy to ``checkout/<stamp>`` of ``version`` (not yet pointed at)."""
        try:
            names = {p.name for p in tmp.iterdir()} - {STATE}
            if names != set(version.files):
                raise StoreError(f"the kept copy holds {sorted(names)}, the version {sorted(version.files)}", path=tmp)
            dest = self.dir / version.stamp
            if os.path.lexists(dest):  # a copy left by an interrupted commit of this stamp
                self._doom(dest)
            tmp.rename(dest)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        fsync_dir(self.dir)
        return dest

    def point(self, stamp: str) -> None:
        """Swap ``.mapkeeper/current`` to ``checkout/<stamp>`` with one rename(2): THE commit point."""
        replace_symlink(self.folder.current, f"{CHECKOUT}/{stamp}")

    def changed(self, version: Version) -> list[str]:
        """The files of the kept copy of ``version`` that are missing or no longer have its content.

        Cheap in the usual case: a file whose size and mtime are those recorded when the copy was made is
        taken as unchanged; only a file whose stat differs is hashed (a write changes the mtime; a copy
        of the folder that did not keep it costs one hash, after which the record is brought up to date).
        ``verify`` compares every checksum (:meth:`problems`).
        """
        d = self.dir / version.stamp
        try:
            raw = json.loads((d / STATE).read_text(encoding="utf-8"))
            state = {str(n): tuple(v)[-2:] for n, v in raw.items()} if isinstance(raw, dict) else {}
        except (OSError, ValueError, TypeError):
            state = {}
        out: list[str] = []
        stale = False
        for name, entry in sorted(version.files.items()):
            p = d / name
            try:
                now: tuple[int, ...] | None = _stat(p) if p.is_file() and not p.is_symlink() else None
            except OSError:
                now = None
            if now is not None and state.get(name) == now:
                continue
            if now is not None and hash_file(p) == (entry.sha256, entry.size):
                stale = True
                continue
            out.append(name)
        if stale and not out:
            with contextlib.suppress(OSError):  # only a record: the next writer hashes again without it
                fresh = {n: _stat(d / n) for n in version.files}
                (d / STATE).unlink(missing_ok=True)
                atomic_write_text(d / STATE, json.dumps(fresh, sort_keys=True) + "\n", mode=0o444)
        return out

    def problems(self, version: Version, cache: HashCache) -> list[Problem]:
        """The kept copy against ``version``'s manifest, by checksum: what a write through a kept name did."""
        problems: list[Problem] = []
        d = self.dir / version.stamp
        for name, entry in sorted(version.files.items()):
            try:
                digest, size = cache.digest(d / name)
            except OSError:
                problems.append(
                    Problem(name, "missing", f"the kept copy {META}/{CHECKOUT}/{version.stamp}/{name} is gone")
                )
                continue
            if (digest, size) != (entry.sha256, entry.size):
                problems.append(
                    Problem(
                        name,
                        "corrupt",
                        f"was written through (sha256 {digest[:12]}..., history/{version.stamp} says "
                        f"{entry.sha256[:12]}...); history is intact: the next save or restore puts the kept "
                        "copy back (the written file is kept in .mapkeeper/replaced/)",
                    )
                )
        return problems

    def others(self, keep: str | None) -> list[Path]:
        """Kept copies of other versions (and leftovers of interrupted ones), renamed for freeing."""
        if not self.dir.is_dir():
            return []
        return [self._doom(d) for d in self.dir.iterdir() if d.name != keep and not d.name.startswith(".del-")]

    def _doom(self, d: Path) -> Path:
        gone = d.with_name(f".del-{d.name}-{secrets.token_hex(3)}")
        d.rename(gone)
        return gone

    def set_aside(self, version: Version, names: list[str], replaced: Path) -> list[Path]:
        """Move the changed files of ``version``'s kept copy into ``replaced`` (an operator may want them)."""
        d = self.dir / version.stamp
        kept: list[Path] = []
        for name in names:
            src = d / name
            if not os.path.lexists(src):
                continue
            replaced.mkdir(parents=True, exist_ok=True)
            dest = replaced / name
            with contextlib.suppress(FileNotFoundError):
                dest.unlink()
            try:
                src.rename(dest)
            except OSError as exc:
                raise StoreError(f"cannot keep the written-through {name} aside: {exc.strerror}", path=src) from exc
            kept.append(dest)
        return kept
