"""The map store: the kept version, its history, saves as transactions, restore, remap, identities.

See :mod:`mapkeeper.store` for the on-disk design and why it is crash safe.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import re
import secrets
import shutil
import subprocess
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Literal

from mapkeeper.errors import MapkeeperError, StoreError
from mapkeeper.fsutil import atomic_write_text, fsync_dir
from mapkeeper.mapfolder import GRAPH_SUFFIXES, HISTORY, IMAGE_FORMATS, META, QUARANTINE, MapFolder, graph_files
from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store._fs import (
    Digests,
    StoreLock,
    free_bytes,
    hash_and_fsync,
    hash_file,
    os_error_message,
    replace_symlink,
    utc_now,
)
from mapkeeper.store.version import MANIFEST, FileEntry, Problem, Version, read_manifest, verify_files

if TYPE_CHECKING:
    from mapkeeper.schema.loader import LoadedSpec

__all__ = [
    "GuardRefused",
    "IdentityMismatch",
    "MapStore",
    "RemapResult",
    "RestoreResult",
    "SaveTransaction",
]

MIN_FREE_BYTES = 1 << 20
"""Below this much free space the staged files may have been cut short by a full disk: refuse them."""

SaveWhy = Literal["after a drive", "periodic", "remap", "restore", "first map"]
_GUARDED: frozenset[str] = frozenset({"after a drive", "periodic"})


class GuardRefused(StoreError):
    """A save was refused by a guard; the staged files are in ``quarantine`` with a reason file."""

    def __init__(self, message: str, *, quarantine: Path | None, reason: str) -> None:
        self.quarantine = quarantine
        self.reason = reason
        super().__init__(message)


class IdentityMismatch(StoreError):
    """A keepout mask or home pose was made for another map identity (another map frame)."""


@dataclass(frozen=True)
class RestoreResult:
    """What ``restore`` did: the new kept version, the version it came from, and the checksums compared."""

    version: Version
    source: Version
    checksums: list[tuple[str, str, str]]  # (file, sha256 at the kept path now, sha256 in the source manifest)
    removed: list[str]
    identity_changed: bool


@dataclass(frozen=True)
class RemapResult:
    """What ``commit_remap`` did, and which files made for the old identity no longer fit."""

    version: Version
    previous: Version | None
    stale: list[Path]


class _Refusal(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(detail)


class MapStore:
    """The maps directory as a store of immutable versions; see :mod:`mapkeeper.store` for the layout."""

    def __init__(
        self,
        root: Path,
        *,
        kept: str = "room",
        live: str = "room_live",
        original: str,
        history: int = 10,
        guard: GrowthGuard | None = None,
        spec_hash: str = "",
        live_formats: Sequence[str] = ("pgm",),
        navigation_unit: str | None = None,
        home_pose: str = "home_pose.json",
        last_pose: str = "last_pose.json",
    ) -> None:
        self.folder = MapFolder(
            Path(root), original=original, kept=kept, live=live, last_pose=last_pose, home_pose=home_pose
        )
        self.root = self.folder.root
        self.kept = kept
        self.live = live
        self.original = original
        self.history = history
        self.guard = guard or GrowthGuard()
        self.spec_hash = spec_hash
        self.live_formats = tuple(live_formats)
        self.navigation_unit = navigation_unit
        self.home_pose = home_pose
        self.meta = self.folder.meta
        self.objects = self.folder.objects
        self.staging = self.folder.staging
        self.current = self.folder.current
        self.history_dir = self.folder.history_dir
        self.quarantine_dir = self.folder.quarantine_dir
        self._lock = StoreLock(self.folder.lock_file)
        self._txn: SaveTransaction | None = None
        self._tidy: list[Future[None]] = []
        self._workers: ThreadPoolExecutor | None = None
        self._manifests: dict[str, tuple[tuple[int, int, int], Version]] = {}
        self.warnings: list[str] = []
        """Non-fatal problems of the last operations (tidying after a commit point), for the caller to log."""

    @classmethod
    def from_spec(cls, loaded: LoadedSpec) -> MapStore:
        """The store of a robot spec: ``maps.*``, ``keeping.growth_guard``, ``services.navigation``."""
        s = loaded.spec
        return cls(
            Path(s.maps.directory),
            kept=s.maps.kept,
            live=s.maps.live,
            original=s.maps.original,
            history=s.maps.history,
            guard=s.keeping.growth_guard,
            spec_hash=loaded.sha256,
            live_formats=tuple(s.maps.live_formats),
            navigation_unit=s.services.navigation,
            home_pose=s.maps.home_pose,
            last_pose=s.maps.last_pose,
        )

    # ----------------------------------------------------------------- names
    @property
    def graph_names(self) -> tuple[str, str]:
        """``(<kept>.posegraph, <kept>.data)`` (:class:`~mapkeeper.mapfolder.MapFolder` owns the names)."""
        return self.folder.graph_names

    @property
    def live_names(self) -> tuple[str, ...]:
        """``<live>.yaml`` and every image format the live image may have."""
        return self.folder.live_names

    @property
    def kept_paths(self) -> tuple[Path, Path]:
        """The paths slam_toolbox loads (``map_file_name: <root>/<kept>``)."""
        return self.folder.kept_paths

    @property
    def keepout_mask(self) -> Path:
        """``<live>_keepout.yaml``: the name navigation looks for beside the live image."""
        return self.folder.keepout_mask

    # ------------------------------------------------------------- locking
    def lock(self, owner: str, *, wait_s: float = 0.0) -> contextlib.AbstractContextManager[None]:
        """Hold the store lock (StoreLocked names the holder when another process has it)."""
        self._check_root()
        return self._lock.hold(owner, wait_s)

    def is_locked(self) -> bool:
        """True when any writer holds the store lock now."""
        return self._lock.is_locked()

    def _check_root(self) -> None:
        self.folder.require()

    @contextlib.contextmanager
    def _writing(self, owner: str) -> Iterator[None]:
        with self.lock(owner):
            self.tidy_wait()
            self.meta.mkdir(exist_ok=True)
            for d in (self.objects, self.staging, self.history_dir, self.quarantine_dir):
                d.mkdir(parents=True, exist_ok=True)
            if self._txn is None:
                self._recover()
            try:
                yield
            finally:
                self._fix_owner()

    def _fix_owner(self) -> None:
        """Run as root (a playbook, `sudo mapkeeper maps restore`), hand what was made to the folder's owner.

        Otherwise the supervisor, running as the robot's user, could not rotate or tidy root-owned
        versions later.
        """
        if os.geteuid() != 0:
            return
        st = self.root.stat()
        if st.st_uid == 0:
            return
        paths: list[Path] = [self.root / n for n in (*self.graph_names, *self.live_names)]
        for top in (self.meta, self.history_dir):
            paths.append(top)
            for dirpath, dirnames, filenames in os.walk(top):
                paths.extend(Path(dirpath) / n for n in (*dirnames, *filenames))
        for p in paths:
            with contextlib.suppress(FileNotFoundError):
                if p.lstat().st_uid != st.st_uid:
                    os.lchown(p, st.st_uid, st.st_gid)

    # -------------------------------------------------------------- reading
    def _current_stamp(self) -> str | None:
        try:
            target = self.current.readlink()
        except (FileNotFoundError, OSError):
            return None
        return Path(target).name

    def kept_version(self) -> Version | None:
        """The version at the kept paths now, or None (no map installed yet, or files not yet adopted)."""
        stamp = self._current_stamp()
        if stamp is None:
            return None
        return next((v for v in self.versions() if v.stamp == stamp), None)

    def versions(self) -> list[Version]:
        """Every complete version in history (the kept one included, marked ``kept``), newest first."""
        kept = self._current_stamp()
        found: list[Version] = []
        if not self.history_dir.is_dir():
            return found
        for d in self.history_dir.iterdir():
            if d.name.startswith(".") or d.name == QUARANTINE:
                continue
            try:
                st = (d / MANIFEST).stat()
                ino = (st.st_ino, st.st_mtime_ns, st.st_size)
            except OSError:
                continue  # not a folder, or no manifest: not a complete version
            cached = self._manifests.get(d.name)
            if cached is None or cached[0] != ino:  # manifests are immutable: one read per version
                with contextlib.suppress(StoreError):
                    cached = (ino, read_manifest(d))
                    self._manifests[d.name] = cached
            if cached is not None and cached[0] == ino:
                v = cached[1]
                found.append(dataclasses.replace(v, kept=True) if d.name == kept else v)
        return sorted(found, key=lambda v: (v.seq, v.stamp), reverse=True)

    def version(self, stamp: str) -> Version:
        """The version ``stamp``; StoreError listing the known stamps when there is none."""
        for v in self.versions():
            if v.stamp == stamp:
                return v
        known = ", ".join(v.stamp for v in self.versions()[:12]) or "none"
        raise StoreError(f"no version {stamp!r} in history (known: {known})", path=self.history_dir)

    def kept_exists(self) -> bool:
        """True when anything is at the kept paths (a kept graph, even one the store does not manage yet)."""
        return any(os.path.lexists(p) for p in self.kept_paths) or os.path.lexists(self.current)

    def legacy_files(self) -> list[Path]:
        """Regular files at the kept/live paths that the store does not manage yet (adopted on the next write)."""
        names = (*self.graph_names, *self.live_names)
        return [self.root / n for n in names if (self.root / n).is_file() and not (self.root / n).is_symlink()]

    def verify(self) -> list[Problem]:
        """Check every version against its manifest and the kept paths against the kept version."""
        from mapkeeper.store._fs import HashCache

        self.tidy_wait()
        cache = HashCache()
        problems: list[Problem] = []
        if not self.history_dir.is_dir():
            return problems
        for d in sorted(self.history_dir.iterdir()):
            if d.name.startswith(".") or d.name == QUARANTINE or not d.is_dir():
                continue
            where = f"{HISTORY}/{d.name}"
            try:
                v = read_manifest(d)
            except StoreError as exc:
                problems.append(Problem(where, "unreadable", exc.message))
                continue
            problems.extend(verify_files(v, where=where, cache=cache))
        problems.extend(self._verify_kept(cache))
        return problems

    def verify_version(self, v: Version) -> list[Problem]:
        """Check one version against its manifest."""
        return verify_files(v, where=f"{HISTORY}/{v.stamp}")

    def _verify_kept(self, cache: object) -> list[Problem]:
        problems: list[Problem] = []
        stamp = self._current_stamp()
        if stamp is None:
            if os.path.lexists(self.current):
                problems.append(Problem(f"{META}/current", "unreadable", "not a symlink to a version"))
            return problems
        if not (self.history_dir / stamp / MANIFEST).is_file():
            problems.append(Problem(f"{META}/current", "missing", f"points at {HISTORY}/{stamp}, which is gone"))
            return problems
        for name in self.graph_names:
            link = self.root / name
            want = self.folder.current_link(name)
            if not link.is_symlink() or str(link.readlink()) != want:
                problems.append(Problem(name, "mismatched", f"is not the store's link to {want}"))
        return problems

    # ------------------------------------------------------------- identity
    def identity(self) -> str | None:
        """The map identity of the kept version (which first map it descends from)."""
        v = self.kept_version()
        return v.identity if v else None

    identity_file = staticmethod(MapFolder.identity_file)

    def identity_of(self, path: Path) -> str | None:
        """The identity a file was stamped with, or None when it has no (readable) sidecar."""
        try:
            doc = json.loads(self.identity_file(Path(path)).read_text(encoding="utf-8"))
            return str(doc["map_identity"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def stamp_identity(self, path: Path, identity: str | None = None) -> str:
        """Record that ``path`` (a keepout mask YAML, a home pose) was made for ``identity`` (default: kept)."""
        path = Path(path)
        if not path.exists():
            raise StoreError("cannot stamp a map identity on a file that does not exist", path=path)
        ident = identity or self.identity()
        if ident is None:
            raise StoreError("no kept map yet, so no identity to stamp: install the first map first", path=path)
        doc = {"map_identity": ident, "file": path.name, "stamped": utc_now().strftime("%Y-%m-%dT%H:%M:%SZ")}
        sidecar = self.identity_file(path)
        atomic_write_text(sidecar, json.dumps(doc, indent=2) + "\n")
        with contextlib.suppress(OSError):
            owner = path.stat()
            if os.geteuid() == 0 and sidecar.stat().st_uid != owner.st_uid:
                os.chown(sidecar, owner.st_uid, owner.st_gid)
        return ident

    def check_identity(self, path: Path) -> str:
        """Refuse (IdentityMismatch) a mask / home pose not made for the kept map; return the identity."""
        path = Path(path)
        kept = self.identity()
        if kept is None:
            raise StoreError("no kept map, so nothing to check this file against", path=path)
        mine = self.identity_of(path)
        if mine is None:
            raise IdentityMismatch(
                f"no map identity ({self.identity_file(path).name} is missing or unreadable): it may have been "
                f"made for another map. If it was made on the kept map {kept}, run `mapkeeper maps stamp {path}`",
                path=path,
            )
        if mine != kept:
            raise IdentityMismatch(
                f"made for map {mine}, but the kept map is {kept}: a new map has its own frame, so this mask or "
                "home pose would sit in the wrong place; make a new keepout mask and set home again",
                path=path,
            )
        return kept

    def stale_identity_files(self) -> list[Path]:
        """The keepout mask and home pose when they exist and do not carry the kept identity."""
        kept = self.identity()
        out: list[Path] = []
        for p in (self.keepout_mask, self.folder.home_pose_path):
            if p.exists() and self.identity_of(p) != kept:
                out.append(p)
        return out

    # ------------------------------------------------------------ navigation
    def navigation_active(self) -> bool:
        """True when ``systemctl is-active <services.navigation>`` says so ($MAPKEEPER_SYSTEMCTL overrides)."""
        if not self.navigation_unit:
            return False
        exe = os.environ.get("MAPKEEPER_SYSTEMCTL", "systemctl")
        try:
            r = subprocess.run(
                [exe, "is-active", "--quiet", self.navigation_unit], capture_output=True, timeout=15, check=False
            )
        except FileNotFoundError:
            return False  # no systemd here, so no navigation unit can be running
        except subprocess.TimeoutExpired:
            raise StoreError(f"`{exe} is-active {self.navigation_unit}` did not answer within 15 s") from None
        return r.returncode == 0

    def _refuse_if_navigating(self, probe: Callable[[], bool] | None, what: str) -> None:
        if (probe or self.navigation_active)():
            unit = self.navigation_unit or "navigation"
            raise StoreError(
                f"refusing to {what} while navigation runs ({unit} is active: slam_toolbox would keep the old "
                f"graph in memory and overwrite it at the next save); stop it first: sudo systemctl stop {unit}",
                path=self.root,
            )

    # --------------------------------------------------------------- saving
    def begin_save(self, why: SaveWhy) -> SaveTransaction:
        """Open a save: a fresh staging folder; hold the lock (taken here unless the caller holds it)."""
        return self._begin(why)

    def _begin(self, why: str, *, identity: str | None = None, note: str = "") -> SaveTransaction:
        if self._txn is not None:
            raise StoreError("a save is already open on this store (commit or abort it first)")
        owns = not self._lock.held
        if owns:
            self._lock.acquire(f"mapkeeper save ({why})")
        try:
            with self._writing("mapkeeper save"):
                folder = self.staging / f"{utc_now().strftime('%Y%m%d_%H%M%S')}_{secrets.token_hex(4)}"
                folder.mkdir()  # no fsync: a staging folder lost to a power cut is just a lost save
                txn = SaveTransaction(self, why, folder, owns_lock=owns, identity=identity, note=note)
        except BaseException:
            if owns:
                self._lock.release()
            raise
        self._txn = txn
        return txn

    def _new_stamp(self) -> str:
        base = utc_now().strftime("%Y%m%d_%H%M%S")
        stamp, n = base, 1
        while (self.history_dir / stamp).exists() or (self.quarantine_dir / stamp).exists():
            n += 1
            stamp = f"{base}_{n}"
        return stamp

    def _next_seq(self) -> int:
        return max((v.seq for v in self.versions()), default=0) + 1

    def _commit_version(
        self,
        files: dict[str, tuple[Path, FileEntry | None]],
        *,
        why: str,
        identity: str | None,
        driven_m: float = 0.0,
        turned_rad: float = 0.0,
        restored_from: str | None = None,
        note: str = "",
        prehashed: Digests | None = None,
    ) -> tuple[Version, list[str]]:
        """Store ``files`` as a new immutable version and make it the kept one (the one commit point)."""
        previous = self.kept_version()
        stamp = self._new_stamp()
        tmp = self.history_dir / f".tmp-{stamp}-{secrets.token_hex(3)}"
        tmp.mkdir()
        try:
            entries: dict[str, FileEntry] = {}
            fresh = [n for n, (_, known) in files.items() if known is None]
            pre = prehashed.result() if prehashed else {}
            rest = [files[n][0] for n in fresh if files[n][0] not in pre]
            by_path = {**pre, **dict(zip(rest, hash_and_fsync(rest), strict=True))}
            digests = {n: by_path[files[n][0]] for n in fresh}
            for name, (src, known) in files.items():
                if known is None:
                    digest, size = digests[name]
                    obj = self.objects / digest
                    if not obj.exists():
                        src.chmod(0o444)  # nothing may write a stored version in place (serialize_map would)
                        os.link(src, obj)
                    entries[name] = FileEntry(digest, size)
                    try:
                        os.link(obj, tmp / name)
                    except FileNotFoundError:  # an orphan object was collected just now: keep our own copy
                        src.chmod(0o444)
                        os.link(src, tmp / name)
                else:
                    entries[name] = known
                    os.link(src, tmp / name)
            # objects/ itself is not fsynced: the version folder's own links keep the data; a lost object
            # name only costs one missed dedupe.
            graph = entries.get(self.graph_names[0])
            ident = identity or (previous.identity if previous else None)
            if ident is None:
                ident = f"{self.kept}@{graph.sha256[:12] if graph else 'unknown'}"
            version = Version(
                stamp=stamp,
                path=self.history_dir / stamp,
                seq=self._next_seq(),
                created=utc_now().strftime("%Y-%m-%dT%H:%M:%SZ"),
                why=why,
                identity=ident,
                previous=previous.stamp if previous else None,
                spec_hash=self.spec_hash,
                files=entries,
                driven_m=driven_m,
                turned_rad=turned_rad,
                restored_from=restored_from,
                note=note,
                kept=True,
            )
            version.write_manifest(tmp)
            tmp.rename(version.path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        fsync_dir(self.history_dir)
        replace_symlink(self.current, f"../{HISTORY}/{stamp}")  # the commit point
        # From here on the version is kept; tidying that fails (a full disk) is redone by the next writer.
        removed: list[str] = []
        try:
            removed = self._sync_links(version)
            self._rotate()
        except OSError as exc:
            self.warnings.append(
                f"kept {stamp}, but tidying up failed (the next save retries): {os_error_message(exc)}"
            )
        with contextlib.suppress(OSError):
            self._fix_owner()
        return version, removed

    def _sync_links(self, version: Version) -> list[str]:
        """Make the kept/live names links into ``current`` for the files ``version`` has; drop the others."""
        removed: list[str] = []
        changed = False
        for name in (*self.graph_names, *self.live_names):
            link = self.root / name
            if name in version.files:
                want = self.folder.current_link(name)
                if link.is_symlink() and str(link.readlink()) == want:
                    continue
                if link.is_file() and not link.is_symlink() and not link.samefile(version.path / name):
                    self._keep_aside(link, version.stamp)
                replace_symlink(link, want)
            elif link.is_symlink() or link.exists():
                if not link.is_symlink():
                    self._keep_aside(link, version.stamp)
                link.unlink()
                removed.append(name)
                changed = True
        if changed:
            fsync_dir(self.root)
        return removed

    def _keep_aside(self, path: Path, stamp: str) -> None:
        """A foreign file at a managed name is linked into .mapkeeper/replaced/ before being replaced."""
        aside = self.folder.replaced / stamp
        aside.mkdir(parents=True, exist_ok=True)
        target = aside / path.name
        with contextlib.suppress(FileNotFoundError):
            target.unlink()
        os.link(path, target)

    def _rotate(self) -> None:
        """Keep the kept version plus the newest ``history`` others; same for quarantine; drop orphan objects.

        The doomed folders are renamed to ``.del-*`` here (instant and atomic); freeing their blocks
        (a 13.5 MB unlink costs milliseconds) runs on a worker thread, off the save's critical
        path; it may outlive the lock (the process waits for it at exit). That is safe: only
        ``.del-*`` folders and objects at link count 1 (referenced by no version) are removed,
        and a writer whose dedupe link to such an object fails keeps its own copy instead.
        """
        doomed: list[Path] = []
        others = [v for v in self.versions() if not v.kept]
        for v in others[self.history :]:
            doomed.append(self._doom(v.path))
        if self.quarantine_dir.is_dir():
            q = sorted((d for d in self.quarantine_dir.iterdir() if d.is_dir()), key=lambda d: d.stat().st_mtime_ns)
            for d in q[: max(0, len(q) - self.history)]:
                doomed.append(self._doom(d))
        self._tidy.append(self.pool.submit(self._free, doomed))

    def tidy_wait(self) -> None:
        """Wait until the background freeing of rotated-out versions is done (tests, benchmarks, exit)."""
        while self._tidy:
            self._tidy.pop().result()

    @property
    def pool(self) -> ThreadPoolExecutor:
        """Two worker threads for flushing and tidying, made on first use and reused by every save."""
        if self._workers is None:
            self._workers = ThreadPoolExecutor(max_workers=2, thread_name_prefix="mapkeeper-store")
        return self._workers

    def close(self) -> None:
        """Finish background tidying and stop the worker threads (before a fork, at exit)."""
        self.tidy_wait()
        if self._workers is not None:
            self._workers.shutdown(wait=True)
            self._workers = None

    def _discard(self, folder: Path) -> None:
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
            self._gc_objects()

    @staticmethod
    def _doom(d: Path) -> Path:
        # Rename first, so a crash mid-delete never leaves a half version that verify would call missing.
        gone = d.parent / f".del-{d.name}-{secrets.token_hex(3)}"
        d.rename(gone)
        return gone

    def _gc_objects(self) -> None:
        if not self.objects.is_dir():
            return
        for obj in self.objects.iterdir():
            with contextlib.suppress(FileNotFoundError):
                if obj.stat().st_nlink <= 1:
                    obj.unlink()

    def _recover(self) -> None:
        """Under the lock: clean what an interrupted writer left, adopt legacy files, re-sync links."""
        for d in list(self.staging.iterdir()) if self.staging.is_dir() else []:
            shutil.rmtree(d, ignore_errors=True)
        for d in self.history_dir.iterdir() if self.history_dir.is_dir() else []:
            if d.name.startswith((".tmp-", ".del-")):
                shutil.rmtree(d, ignore_errors=True)
        for folder in (self.meta, self.root):
            for p in folder.glob(".*.tmp"):
                if p.is_symlink():
                    p.unlink()
        kept = self.kept_version()
        if kept is not None:
            for v in self.versions():
                if v.seq > kept.seq:  # made complete, but the kill came before it became the kept version
                    self._quarantine_dir(
                        v.path,
                        "interrupted",
                        "the save was interrupted before this version "
                        "became the kept one; the kept version stayed as it was",
                    )
            self._sync_links(kept)
        elif not os.path.lexists(self.current):
            vs = self.versions()
            if len(vs) == 1 and vs[0].previous is None:
                self._quarantine_dir(vs[0].path, "interrupted", "the first install was interrupted")
            if self.legacy_files():
                self._adopt_legacy()
        self._gc_objects()

    def _adopt_legacy(self) -> None:
        graph = [self.root / n for n in self.graph_names]
        present = [p for p in graph if p.is_file() and not p.is_symlink()]
        if len(present) == 1:
            raise StoreError(
                f"found {present[0].name} without its partner: a graph pair belongs together from one save; "
                "put the pair back (or move the single file aside) before saving",
                path=present[0],
            )
        if not present:
            return  # only a live image: nothing to continue from, the next save makes the first version
        files: dict[str, tuple[Path, FileEntry | None]] = {}
        stage = self.staging / f"adopt_{secrets.token_hex(4)}"
        stage.mkdir()
        for p in self.legacy_files():
            os.link(p, stage / p.name)
            files[p.name] = (stage / p.name, None)
        ident: str | None = None
        orig = self.root / self.folder.original_graph_names[0]
        note = "files found at the kept paths before the store managed them"
        if orig.is_file():
            ident = f"{self.original}@{hash_file(orig)[0][:12]}"
            note += f"; assumed to descend from the original {self.original} (install_live_map.sh made it from there)"
        self._commit_version(files, why="adopted", identity=ident, note=note)
        shutil.rmtree(stage, ignore_errors=True)

    def _quarantine_dir(self, folder: Path, reason: str, detail: str) -> Path:
        stamp = self._new_stamp()
        dest = self.quarantine_dir / stamp
        self.quarantine_dir.mkdir(parents=True, exist_ok=True)
        folder.rename(dest)
        with contextlib.suppress(OSError):  # a full disk must not hide the refusal itself
            atomic_write_text(dest / "REASON.txt", f"{reason}: {detail}\n")
        with contextlib.suppress(OSError):
            fsync_dir(self.quarantine_dir)
        return dest

    # -------------------------------------------------------- installing
    def install_first(self, name: str) -> bool:
        """Install ``<root>/<name>.posegraph + .data`` (+ image) as the first kept version; False if one exists."""
        if self.kept_exists():
            return False
        with self._writing("mapkeeper install-first"):
            if self.kept_exists():
                return False
            src = {n: self.root / f for n, f in zip(self.graph_names, graph_files(name), strict=True)}
            for p in src.values():
                if not p.is_file():
                    raise StoreError(
                        f"no first map: {p.name} is missing; make one (serialize_map to {self.root / name}) "
                        "or copy it back from a backup",
                        path=p,
                    )
            ident = f"{name}@{hash_file(src[self.graph_names[0]])[0][:12]}"
            yaml_src = self.root / f"{name}.yaml"
            txn = self._begin("first map", identity=ident, note=f"installed from {name}")
            with txn:
                for kept_name, p in src.items():
                    shutil.copyfile(p, txn.folder / kept_name)
                if yaml_src.is_file():
                    _stage_image(yaml_src, txn.image_base)
                txn.commit(driven_m=0.0, turned_rad=0.0)
        return True

    def commit_remap(self, folder: Path, *, navigation_active: Callable[[], bool] | None = None) -> RemapResult:
        """Make a fresh mapping in ``folder`` (one graph pair + its image) the kept map with a new identity."""
        folder = Path(folder)
        self._refuse_if_navigating(navigation_active, "commit a remap")
        graphs = sorted(folder.glob(f"*{GRAPH_SUFFIXES[0]}"))
        if len(graphs) != 1:
            raise StoreError(
                f"expected exactly one {GRAPH_SUFFIXES[0]} in the remap folder, found {len(graphs)}"
                + (f" ({', '.join(g.name for g in graphs)})" if graphs else ""),
                path=folder,
            )
        base = graphs[0].with_suffix("")
        data = Path(graph_files(str(base))[1])
        if not data.is_file():
            raise StoreError(f"{graphs[0].name} has no partner {data.name}: the pair belongs together", path=data)
        yamls = [base.with_suffix(".yaml")] if base.with_suffix(".yaml").is_file() else sorted(folder.glob("*.yaml"))
        if len(yamls) != 1:
            raise StoreError(f"expected the mapping's image YAML ({base.name}.yaml) in the remap folder", path=folder)
        with self._writing("mapkeeper commit-remap"):
            previous = self.kept_version()
            ident = f"{base.name}@{hash_file(graphs[0])[0][:12]}"
            txn = self._begin("remap", identity=ident, note=f"remap from {folder}")
            with txn:
                shutil.copyfile(graphs[0], txn.folder / self.graph_names[0])
                shutil.copyfile(data, txn.folder / self.graph_names[1])
                _stage_image(yamls[0], txn.image_base)
                version = txn.commit(driven_m=0.0, turned_rad=0.0)
            stale = self.stale_identity_files()
        return RemapResult(version, previous, stale)

    def restore(self, stamp: str, *, navigation_active: Callable[[], bool] | None = None) -> RestoreResult:
        """Make version ``stamp`` the kept pair + live image again (as a new version, nothing is lost)."""
        self._refuse_if_navigating(navigation_active, f"restore {stamp}")
        with self._writing("mapkeeper restore"):
            source = self.version(stamp)
            problems = self.verify_version(source)
            if problems:
                raise StoreError(
                    f"refusing to restore {stamp}: it fails verification ("
                    + "; ".join(p.format() for p in problems)
                    + ")",
                    path=source.path,
                )
            before = self.identity()
            files: dict[str, tuple[Path, FileEntry | None]] = {n: (source.path / n, e) for n, e in source.files.items()}
            version, removed = self._commit_version(
                files, why="restore", identity=source.identity, restored_from=stamp, note=f"restored from {stamp}"
            )
            checks = [
                (n, hash_file(self.root / n)[0], source.files[n].sha256) for n in sorted(source.files) if n in files
            ]
        return RestoreResult(version, source, checks, removed, before is not None and before != source.identity)


class SaveTransaction:
    """One save: slam_toolbox and save_map write into ``folder``; :meth:`commit` verifies and keeps it."""

    def __init__(
        self, store: MapStore, why: str, folder: Path, *, owns_lock: bool, identity: str | None, note: str
    ) -> None:
        self.store = store
        self.why = why
        self.folder = folder
        self.created_ns = folder.stat().st_mtime_ns
        self.graph_base = folder / store.kept
        self.image_base = folder / store.live
        self._owns_lock = owns_lock
        self._identity = identity
        self._note = note
        self._open = True

    def __enter__(self) -> SaveTransaction:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._open:
            self.abort()

    def _close(self) -> None:
        self._open = False
        self.store._txn = None
        if self._owns_lock:
            self.store._lock.release()

    def abort(self) -> None:
        """Throw the staged files away; the kept version stays as it was."""
        if not self._open:
            return
        try:
            shutil.rmtree(self.folder, ignore_errors=True)
        finally:
            self._close()

    def commit(self, *, driven_m: float, turned_rad: float) -> Version:
        """Verify the staged files, apply the growth guards, then make them the kept version atomically."""
        if not self._open:
            raise StoreError("this save is already committed or aborted")
        store = self.store
        try:
            if driven_m < 0 or turned_rad < 0:
                raise StoreError(f"driven_m {driven_m} and turned_rad {turned_rad} must not be negative")
            # Hash + flush what was staged in the background while the image is checked.
            staged = [self.folder / n for n in (*store.graph_names, *store.live_names)]
            staged = [p for p in staged if p.is_file() and not p.is_symlink()]
            prehashed = Digests(staged, store.pool) if staged else None
            try:
                try:
                    files = self._verified()
                    self._guard(files, driven_m, turned_rad)
                except _Refusal as r:
                    if prehashed:
                        prehashed.wait()
                    where = store._quarantine_dir(self.folder, r.reason, r.detail)
                    raise GuardRefused(
                        f"save refused ({r.reason}): {r.detail}; the kept map is untouched, the staged files are "
                        f"in {where}",
                        quarantine=where,
                        reason=r.reason,
                    ) from None
                version, _ = store._commit_version(
                    {n: (p, None) for n, p in files.items()},
                    why=self.why,
                    identity=self._identity,
                    driven_m=driven_m,
                    turned_rad=turned_rad,
                    note=self._note,
                    prehashed=prehashed,
                )
            except OSError as exc:
                if prehashed:
                    prehashed.wait()
                shutil.rmtree(self.folder, ignore_errors=True)
                raise StoreError(
                    f"save failed, the kept map is untouched: {os_error_message(exc)}", path=store.root
                ) from exc
            store._discard(self.folder)
            return version
        finally:
            self._close()

    def _verified(self) -> dict[str, Path]:
        """The staged files that form the version; _Refusal when they were not all written by this save."""
        store = self.store
        files: dict[str, Path] = {}
        graph = [self.folder / n for n in store.graph_names]
        missing = [p.name for p in graph if not p.exists()]
        if len(missing) == 2:
            raise _Refusal(
                "nothing written",
                f"serialize_map wrote neither {store.graph_names[0]} nor {store.graph_names[1]} (slam_toolbox "
                "answers success but writes nothing in localization mode)",
            )
        if missing:
            raise _Refusal(
                "half a pair",
                f"only {', '.join(p.name for p in graph if p.exists())} was written; "
                f"{missing[0]} is missing and the pair belongs together from one save",
            )
        for p in graph:
            st = p.stat()
            if st.st_size == 0:
                raise _Refusal("nothing written", f"{p.name} is empty (serialize_map answered but wrote nothing)")
            if st.st_nlink != 1 or st.st_mtime_ns < self.created_ns:
                raise _Refusal(
                    "not from this save",
                    f"{p.name} was not written by this save (older than the staging folder or linked from elsewhere)",
                )
            files[p.name] = p
        avail = free_bytes(self.folder)
        if avail < MIN_FREE_BYTES:
            raise _Refusal(
                "disk full",
                f"only {avail} bytes are free on the maps filesystem: the staged files "
                "may have been cut short by a full disk",
            )
        yaml_path = self.image_base.with_suffix(".yaml")
        if not yaml_path.is_file() and self.why == "first map":
            return files  # a first map kept as its pose graph only (install_live_map.sh copied just that)
        if not yaml_path.is_file():
            raise _Refusal("no image", f"save_map wrote no {yaml_path.name} (no /map received yet?)")
        try:
            image = _normalize_image_key(yaml_path, self.folder)
            _load_map(yaml_path)
        except MapkeeperError as exc:
            raise _Refusal("image does not load", str(exc)) from None
        files[yaml_path.name] = yaml_path
        files[image.name] = image
        for fmt in store.live_formats:
            other = self.image_base.with_suffix(f".{fmt}")
            if not other.exists():
                _convert_image(image, other)
            files[other.name] = other
        return files

    def _guard(self, files: dict[str, Path], driven_m: float, turned_rad: float) -> None:
        store = self.store
        kept = store.kept_version()
        if kept is None or self.why not in _GUARDED:
            return
        g = store.guard
        old = kept.graph_bytes(store.kept)
        new = sum(files[n].stat().st_size for n in store.graph_names)
        if old and new < g.min_ratio * old:
            raise _Refusal(
                "graph shrank",
                f"the graph shrank from {old} to {new} bytes, below {g.min_ratio:g} of the kept one (a failed load "
                "silently starts a scratch map)",
            )
        allowed = g.slack_bytes + g.bytes_per_metre * driven_m + g.bytes_per_radian * turned_rad
        if new - old > allowed:
            raise _Refusal(
                "graph grew too much",
                f"the graph grew by {new - old} bytes ({old} -> {new}), but {driven_m:.2f} m driven and "
                f"{turned_rad:.2f} rad turned explain at most {int(allowed)} (phantom nodes: wheels turning on a "
                "stand or charger, 4.0 -> 8.5 MB in ten seconds on 2026-10-06)",
            )


def _load_map(yaml_path: Path) -> None:
    """Load the staged image exactly like Nav2 (mapkeeper.maps); MapFileError when it does not."""
    from mapkeeper.maps import load_map

    load_map(yaml_path)


_IMAGE_LINE = re.compile(r"^(\s*image\s*:\s*)(.+?)\s*$", re.MULTILINE)


def _normalize_image_key(yaml_path: Path, folder: Path) -> Path:
    """The staged image the YAML names; a path into the staging folder is rewritten to the bare name."""
    import yaml

    from mapkeeper.errors import MapFileError

    text = yaml_path.read_text(encoding="utf-8")
    try:
        doc = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise MapFileError(f"not valid YAML: {exc}", path=yaml_path) from None
    image = doc.get("image") if isinstance(doc, dict) else None
    if not isinstance(image, str) or not image:
        raise MapFileError("image: missing", path=yaml_path)
    name = Path(image).name
    if Path(image).is_absolute() and Path(image).parent == folder:
        atomic_write_text(yaml_path, _IMAGE_LINE.sub(lambda m: m.group(1) + name, text, count=1))
    elif image != name:
        raise MapFileError(f"image: {image!r} is not beside the YAML in the save folder", path=yaml_path)
    p = folder / name
    if p.suffix.lstrip(".") not in IMAGE_FORMATS or p.stem != yaml_path.stem:
        raise MapFileError(f"image: {image!r} must be {yaml_path.stem}.pgm or .png", path=yaml_path)
    return p


def _stage_image(yaml_src: Path, image_base: Path) -> None:
    """Copy a map YAML + its image into staging under the live name, pointing the YAML at the copy."""
    import yaml

    from mapkeeper.errors import MapFileError

    text = yaml_src.read_text(encoding="utf-8")
    doc = yaml.safe_load(text)
    image = doc.get("image") if isinstance(doc, dict) else None
    if not isinstance(image, str):
        raise MapFileError("image: missing", path=yaml_src)
    src = Path(image) if Path(image).is_absolute() else yaml_src.parent / image
    ext = src.suffix.lstrip(".").lower()
    if ext not in IMAGE_FORMATS:
        raise MapFileError(f"image: {image!r} is not a .pgm or .png", path=yaml_src)
    dest = image_base.with_suffix(f".{ext}")
    shutil.copyfile(src, dest)
    atomic_write_text(image_base.with_suffix(".yaml"), _IMAGE_LINE.sub(lambda m: m.group(1) + dest.name, text, count=1))


def _convert_image(src: Path, dest: Path) -> None:
    """Write the live image in another format (the GPU localizer of the seed could not read PGM)."""
    from PIL import Image

    with Image.open(src) as im:
        im.save(dest, format=dest.suffix.lstrip(".").upper().replace("PGM", "PPM"))
