"""The map store: the kept version, its history, saves as transactions, restore, remap, identities.

See :mod:`mapkeeper.store` for the on-disk design and why it is crash safe. :class:`MapStore` is the
face the rest of mapkeeper uses; the work sits in small modules beside it: names in
:mod:`mapkeeper.mapfolder`, reading in :mod:`.history`, the commit point and recovery in :mod:`.writer`,
the save guards in :mod:`.guards`, a save in :mod:`.txn`, rotation in :mod:`.tidy`, the live image in
:mod:`.images` and map identities in :mod:`.identity`.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from mapkeeper.errors import StoreError
from mapkeeper.mapfolder import GRAPH_SUFFIXES, HISTORY, META, MapFolder, graph_files
from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store import identity as _identity
from mapkeeper.store._fs import (
    HashCache,
    Holder,
    StoreLock,
    SupervisorHolder,
    SupervisorLock,
    hash_file,
    store_os_error,
    utc_now,
)
from mapkeeper.store.history import History
from mapkeeper.store.identity import IdentityMismatch
from mapkeeper.store.images import stage_image
from mapkeeper.store.quarantine import Quarantined, read_quarantine
from mapkeeper.store.tidy import Tidier
from mapkeeper.store.txn import GuardRefused, SaveTransaction
from mapkeeper.store.version import Problem, Version, read_manifest, verify_files
from mapkeeper.store.writer import StoreWriter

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

SaveWhy = Literal["after a drive", "periodic", "remap", "restore", "first map"]


@dataclass(frozen=True)
class RestoreResult:
    """What ``restore`` did: the new kept version, the version it came from, and the checksums compared."""

    version: Version
    source: Version
    checksums: list[tuple[str, str, str]]  # (file, sha256 at the kept path now, sha256 in the source manifest)
    removed: list[str]
    identity_changed: bool
    rewritten: list[str] = field(default_factory=list)
    """What the restore fixed in the source's live image (map_saver's traps, issue 10.8)."""


@dataclass(frozen=True)
class RemapResult:
    """What ``commit_remap`` did, and which files made for the old identity no longer fit."""

    version: Version
    previous: Version | None
    stale: list[Path]


class MapStore:
    """The maps directory as a store of immutable versions; see :mod:`mapkeeper.store` for the layout.

    ``navigation_probe`` answers whether the navigation unit runs now (restore, remap and import refuse
    then); the components hand in their ``systemctl`` probe (:mod:`mapkeeper.components.units`). Without
    one the store assumes nothing navigates.
    """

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
        navigation_probe: Callable[[], bool] | None = None,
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
        self.navigation_probe = navigation_probe
        self.home_pose = home_pose
        self.meta = self.folder.meta
        self.objects = self.folder.objects
        self.staging = self.folder.staging
        self.current = self.folder.current
        self.history_dir = self.folder.history_dir
        self.quarantine_dir = self.folder.quarantine_dir
        self.warnings: list[str] = []
        """Non-fatal problems of the last operations (tidying after a commit point), for the caller to log."""
        self._lock = StoreLock(self.folder.lock_file)
        self._supervisor = SupervisorLock(self.folder.supervisor_lock_file)
        self._txn: SaveTransaction | None = None
        self._history = History(self.folder)
        self._tidier = Tidier(self.folder, self._history, history)
        self._writer = StoreWriter(
            self.folder, self._history, self._tidier, spec_hash=spec_hash, warnings=self.warnings
        )

    @classmethod
    def from_spec(cls, loaded: LoadedSpec, *, navigation_active: Callable[[], bool] | None) -> MapStore:
        """The store of a robot spec: ``maps.*``, ``keeping.growth_guard``, ``services.navigation``.

        ``navigation_active`` is the probe of ``services.navigation`` (required, so no caller forgets it;
        None only where nothing can navigate, such as a copy of the maps folder).
        """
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
            navigation_probe=navigation_active,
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
        self.folder.require()
        return self._lock.hold(owner, wait_s)

    def is_locked(self) -> bool:
        """True when any writer holds the store lock now."""
        return self._lock.is_locked()

    def claim_supervisor(self, command: str | None = None) -> SupervisorLock:
        """Hold ``.mapkeeper/supervisor.lock`` for this process's life (issue 14.2); the supervisor calls it first.

        A second supervisor on the same maps folder gets SupervisorRunning (exit 2) naming the first one's
        pid, user, command and start time. ``command`` defaults to this process's command line. Keep the
        returned lock referenced until exit (or ``release()`` it at a clean stop).
        """
        self.folder.require()
        self._supervisor.acquire(command if command is not None else " ".join(sys.argv) or "mapkeeper supervise")
        return self._supervisor

    def supervisor_holder(self) -> SupervisorHolder | None:
        """Who holds the supervisor lock, as its holder recorded it (None when nobody recorded one)."""
        return self._supervisor.holder()

    @contextlib.contextmanager
    def writer(self, owner: str) -> Iterator[StoreWriter]:
        """Hold the lock, recover what a killed writer left, and hand out the write interface."""
        with self.lock(owner):
            try:
                self._tidier.wait()
                self.meta.mkdir(exist_ok=True)
                for d in (self.objects, self.staging, self.history_dir, self.quarantine_dir):
                    d.mkdir(parents=True, exist_ok=True)
                if self._txn is None:
                    self._writer.recover()
                try:
                    yield self._writer
                finally:
                    self._writer.fix_owner()
            except OSError as exc:  # a full, read-only or not-writable folder: one clear line, never a traceback
                raise store_os_error(exc, self.root, f"{owner} failed, the kept map is untouched") from exc

    # -------------------------------------------------------------- reading
    def kept_version(self) -> Version | None:
        """The version at the kept paths now, or None (no map installed yet, or files not yet adopted)."""
        return self._history.kept_version()

    def versions(self) -> list[Version]:
        """Every complete version in history (the kept one included, marked ``kept``), newest first."""
        return self._history.versions()

    def version(self, stamp: str) -> Version:
        """The version ``stamp``; StoreError listing the known stamps when there is none."""
        return self._history.version(stamp)

    def kept_exists(self) -> bool:
        """True when the store keeps a version, or a graph it does not manage yet is at the kept paths."""
        return self.kept_version() is not None or any(p.is_file() and not p.is_symlink() for p in self.kept_paths)

    def quarantined(self) -> list[Quarantined]:
        """Every refused or interrupted save in ``history/quarantine/``, newest first, with its reason."""
        return read_quarantine(self.folder)

    def lock_holder(self) -> Holder | None:
        """Who holds the store lock now (as the holder recorded itself), or None when nobody does."""
        return self._lock.holder() if self.is_locked() else None

    def legacy_files(self) -> list[Path]:
        """Regular files at the kept/live paths that the store does not manage yet (adopted on the next write)."""
        return self._writer.legacy_files()

    def verify(self) -> list[Problem]:
        """Check every version against its manifest, and that the kept map is whole (:meth:`kept_problems`)."""
        self.tidy_wait()
        cache = HashCache()
        problems: list[Problem] = []
        for d in sorted(self._history.version_dirs()):
            if not d.is_dir():
                continue
            where = f"{HISTORY}/{d.name}"
            try:
                v = read_manifest(d)
            except StoreError as exc:
                problems.append(Problem(where, "unreadable", exc.message))
                continue
            problems.extend(verify_files(v, where=where, cache=cache))
        problems.extend(self.kept_problems(cache))
        return problems

    def verify_version(self, v: Version) -> list[Problem]:
        """Check one version against its manifest."""
        return verify_files(v, where=f"{HISTORY}/{v.stamp}")

    def kept_problems(self, cache: HashCache | None = None) -> list[Problem]:
        """What keeps the kept map from being whole: the pointers, the kept and live names, the kept copy.

        ``current`` must be the store's relative pointer into its own history (14.5); ``kept`` must point
        at the copy of that same version; every kept/live name of the version must be the store's link and
        resolve (no dangling link, 14.1), its content the manifest's (no write-through, 10.9); a name the
        version does not have must not exist. Empty only when slam_toolbox and navigation would open
        exactly the kept version's files.
        """
        cache = cache or HashCache()
        f = self.folder
        problems: list[Problem] = []
        pointer = self._history.current_pointer()
        stamp, why = pointer.stamp, pointer.problem
        versions = self._history.versions()
        if why is not None:
            problems.append(
                Problem(
                    f"{META}/current", "mismatched", f"{why}; the next writer keeps the newest version that verifies"
                )
            )
        kept = next((v for v in versions if v.stamp == stamp), None) if stamp else None
        if stamp is not None and kept is None:
            problems.append(
                Problem(f"{META}/current", "missing", f"names {HISTORY}/{stamp}, which is not a complete version")
            )
        if stamp is None and why is None and versions:
            problems.append(
                Problem(
                    f"{META}/current",
                    "missing",
                    f"no kept version although history holds {len(versions)}; the next writer keeps the newest "
                    "that verifies",
                )
            )
        if kept is None:
            for name in f.managed_names:
                link = self.root / name
                if link.is_symlink() and not link.exists():
                    problems.append(
                        Problem(name, "missing", f"dangling link to {link.readlink()}: no kept map behind it")
                    )
            return problems
        if pointer.legacy:
            problems.append(
                Problem(
                    f"{META}/current",
                    "mismatched",
                    f"points into {HISTORY}/{kept.stamp} itself (the layout before the kept copy): a write through "
                    "a kept name would change history; the next save or restore gives the kept names their own copy",
                )
            )
        else:
            problems.extend(self._writer.checkout.problems(kept, cache))
        for name in f.managed_names:
            link = self.root / name
            want = f.current_link(name)
            if name in kept.files:
                if not link.is_symlink() or str(link.readlink()) != want:
                    problems.append(Problem(name, "mismatched", f"is not the store's link to {want}"))
                elif not link.exists():
                    problems.append(Problem(name, "missing", f"dangling link to {want}"))
            elif os.path.lexists(link):
                problems.append(Problem(name, "mismatched", f"is not part of the kept version {kept.stamp}"))
        return problems

    # ------------------------------------------------------------- identity
    def identity(self) -> str | None:
        """The map identity of the kept version (which first map it descends from)."""
        v = self.kept_version()
        return v.identity if v else None

    identity_file = staticmethod(MapFolder.identity_file)
    identity_of = staticmethod(_identity.identity_of)

    def stamp_identity(self, path: Path, identity: str | None = None) -> str:
        """Record that ``path`` (a keepout mask YAML, a home pose) was made for ``identity`` (default: kept)."""
        return _identity.stamp_identity(path, identity or self.identity())

    def check_identity(self, path: Path) -> str:
        """Refuse (IdentityMismatch) a mask / home pose not made for the kept map; return the identity."""
        return _identity.check_identity(path, self.identity())

    def stale_identity_files(self) -> list[Path]:
        """The keepout mask and home pose when they exist and do not carry the kept identity."""
        return _identity.stale_identity_files(self.folder, self.identity())

    # ------------------------------------------------------------ navigation
    def navigation_active(self) -> bool:
        """True when the navigation probe handed in says the navigation unit runs now."""
        return bool(self.navigation_unit) and self.navigation_probe is not None and self.navigation_probe()

    def refuse_while_navigating(self, probe: Callable[[], bool] | None, what: str) -> None:
        """StoreError when navigation runs (``probe`` overrides the store's own)."""
        if (probe or self.navigation_active)():
            unit = self.navigation_unit or "navigation"
            raise StoreError(
                f"refusing to {what} while navigation runs ({unit} is active: slam_toolbox would keep the old "
                f"graph in memory and overwrite it at the next save); stop it first: sudo systemctl stop {unit}",
                path=self.root,
            )

    def repair_kept(self, owner: str) -> list[str]:
        """Make the kept names whole again from the store's own verified history; what was done.

        The same recovery every writer runs first (a lost ``current``, a write-through, a dangling link:
        :meth:`StoreWriter.recover`), for a reader that must not open a damaged pair: the supervisor,
        before slam_toolbox loads the kept graph. Raises StoreLocked when a writer holds the store.
        """
        start = len(self.warnings)
        with self.writer(owner):
            pass
        return self.warnings[start:]

    # ------------------------------------------------------------ tidying
    def tidy_wait(self) -> None:
        """Wait until the background freeing of rotated-out versions is done (tests, benchmarks, exit)."""
        self._tidier.wait()

    def close(self) -> None:
        """Finish background tidying and stop the worker threads (before a fork, at exit)."""
        self._tidier.close()

    # --------------------------------------------------------------- saving
    def begin_save(self, why: SaveWhy, *, origin: str | None = None, note: str = "") -> SaveTransaction:
        """Open a save: a fresh staging folder; hold the lock (taken here unless the caller holds it).

        ``origin`` starts a new map identity, ``<origin>@<graph sha256[:12]>`` (a first map, a remap);
        without it the save continues the kept map's identity.
        """
        return self._begin(why, origin=origin, note=note)

    def _begin(
        self, why: str, *, identity: str | None = None, origin: str | None = None, note: str = ""
    ) -> SaveTransaction:
        if self._txn is not None:
            raise StoreError("a save is already open on this store (commit or abort it first)")
        owns = not self._lock.held
        if owns:
            self._lock.acquire(f"mapkeeper save ({why})")

        def on_close() -> None:
            self._txn = None
            if owns:
                self._lock.release()

        try:
            with self.writer("mapkeeper save") as w:
                folder = self.staging / f"{utc_now().strftime('%Y%m%d_%H%M%S')}_{secrets.token_hex(4)}"
                folder.mkdir()  # no fsync: a staging folder lost to a power cut is just a lost save
                txn = SaveTransaction(
                    w,
                    why,
                    folder,
                    guard=self.guard,
                    live_formats=self.live_formats,
                    identity=identity,
                    origin=origin,
                    note=note,
                    on_close=on_close,
                )
        except BaseException:
            if owns:
                self._lock.release()
            raise
        self._txn = txn
        return txn

    # -------------------------------------------------------- installing
    def install_first(self, name: str) -> bool:
        """Install ``<root>/<name>.posegraph + .data`` (+ image) as the first kept version; False if one exists."""
        with self.writer("mapkeeper install-first"):  # recovers a kept map whose pointer was lost first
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
            yaml_src = self.root / f"{name}.yaml"
            txn = self._begin("first map", origin=name, note=f"installed from {name}")
            with txn:
                for kept_name, p in src.items():
                    shutil.copyfile(p, txn.folder / kept_name)
                if yaml_src.is_file():
                    stage_image(yaml_src, txn.image_base)
                txn.commit(driven_m=0.0, turned_rad=0.0)
        return True

    def commit_remap(self, folder: Path, *, navigation_active: Callable[[], bool] | None = None) -> RemapResult:
        """Make a fresh mapping in ``folder`` (one graph pair + its image) the kept map with a new identity."""
        folder = Path(folder)
        self.refuse_while_navigating(navigation_active, "commit a remap")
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
        with self.writer("mapkeeper commit-remap"):
            previous = self.kept_version()
            txn = self._begin("remap", origin=base.name, note=f"remap from {folder}")
            with txn:
                shutil.copyfile(graphs[0], txn.folder / self.graph_names[0])
                shutil.copyfile(data, txn.folder / self.graph_names[1])
                stage_image(yamls[0], txn.image_base)
                version = txn.commit(driven_m=0.0, turned_rad=0.0)
            stale = self.stale_identity_files()
        return RemapResult(version, previous, stale)

    def restore(self, stamp: str, *, navigation_active: Callable[[], bool] | None = None) -> RestoreResult:
        """Make version ``stamp`` the kept pair + live image again (as a new version, nothing is lost)."""
        self.refuse_while_navigating(navigation_active, f"restore {stamp}")
        with self.writer("mapkeeper restore") as w:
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
            files, notes, stage = w.restage(source, self.live_formats)
            try:
                version, removed = w.commit_version(
                    files, why="restore", identity=source.identity, restored_from=stamp, note=f"restored from {stamp}"
                )
            finally:
                if stage is not None:
                    shutil.rmtree(stage, ignore_errors=True)
            # the files carried over unchanged: the kept path now against the source's manifest
            checks = [
                (n, hash_file(self.root / n)[0], source.files[n].sha256)
                for n in sorted(files)
                if files[n][1] is not None
            ]
        return RestoreResult(version, source, checks, removed, before is not None and before != source.identity, notes)
