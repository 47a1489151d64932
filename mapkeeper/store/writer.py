"""The store's narrow internal write interface: the one commit point, the kept links, quarantine, recovery.

Everything that makes a version (a save's transaction, install-first, restore, remap, a bundle import)
goes through :class:`StoreWriter`, which the store hands out only under its lock
(:meth:`mapkeeper.store.MapStore.writer`). See :mod:`mapkeeper.store` for why the sequence below is
crash safe.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from concurrent.futures import Future
from pathlib import Path

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import fsync_dir
from mapkeeper.mapfolder import HISTORY, META, MapFolder
from mapkeeper.store._fs import Digests, hash_and_fsync, hash_file, os_error_message, replace_symlink, utc_now
from mapkeeper.store.checkout import Checkout
from mapkeeper.store.history import History
from mapkeeper.store.identity import graph_identity
from mapkeeper.store.images import finish_live_image, normalize_image_key
from mapkeeper.store.quarantine import write_reason
from mapkeeper.store.tidy import Tidier
from mapkeeper.store.version import FileEntry, Version, read_manifest, verify_files

__all__ = ["StagedFiles", "StoreWriter"]

StagedFiles = dict[str, tuple[Path, FileEntry | None]]
"""A version's files by name: where the body is now, and its entry when already known (None: hash it)."""


class StoreWriter:
    """Writes versions into one maps folder; only ever used while the store lock is held."""

    def __init__(
        self, folder: MapFolder, history: History, tidier: Tidier, *, spec_hash: str, warnings: list[str]
    ) -> None:
        self.folder = folder
        self.history = history
        self.tidier = tidier
        self.spec_hash = spec_hash
        self.warnings = warnings
        self.checkout = Checkout(folder)

    # ----------------------------------------------------------------------------- the commit point
    def commit_version(
        self,
        files: StagedFiles,
        *,
        why: str,
        identity: str | None,
        origin: str | None = None,
        driven_m: float = 0.0,
        turned_rad: float = 0.0,
        restored_from: str | None = None,
        note: str = "",
        prehashed: Digests | None = None,
        kept_copy: Future[Path] | None = None,
    ) -> tuple[Version, list[str]]:
        """Store ``files`` as a new immutable version and make it the kept one (the one commit point).

        The version's identity: ``identity``; else with ``origin`` (a first map, a remap) a new one,
        ``<origin>@<sha256[:12] of the graph>``; else the kept version's (a save continues its map).
        ``kept_copy``: the kept copy of ``files`` being made on a worker (:meth:`Checkout.prepare`).
        """
        previous = self.history.kept_version()
        stamp = self.history.new_stamp()
        tmp = self.folder.history_dir / f".tmp-{stamp}-{secrets.token_hex(3)}"
        tmp.mkdir()
        try:
            entries = self._link_files(files, tmp, prehashed)
            graph = entries.get(self.folder.graph_names[0])
            ident = identity or (None if origin else previous.identity if previous else None)
            if ident is None:
                ident = graph_identity(origin or self.folder.kept, graph.sha256 if graph else "unknown")
            version = Version(
                stamp=stamp,
                path=self.folder.history_dir / stamp,
                seq=self.history.next_seq(),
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
        try:
            fsync_dir(self.folder.history_dir)
            # the kept copy is whole and flushed before it can become kept
            if kept_copy is not None:
                self.checkout.install(kept_copy.result(), version)
            else:
                self.checkout.make(version)
        except BaseException:
            shutil.rmtree(version.path, ignore_errors=True)  # before the commit point: as if never made
            raise
        self.checkout.point(stamp)  # the commit point
        # From here on the version is kept; tidying that fails (a full disk) is redone by the next writer.
        removed: list[str] = []
        try:
            removed = self.sync_links(version)
            self.tidier.free(self.checkout.others(stamp))
            self.tidier.rotate()
        except OSError as exc:
            self.warnings.append(
                f"kept {stamp}, but tidying up failed (the next save retries): {os_error_message(exc)}"
            )
        with contextlib.suppress(OSError):
            self.fix_owner()
        return version, removed

    def _link_files(self, files: StagedFiles, tmp: Path, prehashed: Digests | None) -> dict[str, FileEntry]:
        """Hash what is new, link each body into ``objects/<sha256>`` (reusing an identical one) and into ``tmp``."""
        objects = self.folder.objects
        entries: dict[str, FileEntry] = {}
        fresh = [n for n, (_, known) in files.items() if known is None]
        pre = prehashed.result() if prehashed else {}
        rest = [files[n][0] for n in fresh if files[n][0] not in pre]
        by_path = {**pre, **dict(zip(rest, hash_and_fsync(rest), strict=True))}
        digests = {n: by_path[files[n][0]] for n in fresh}
        for name, (src, known) in files.items():
            if known is not None:
                entries[name] = known
                os.link(src, tmp / name)
                continue
            digest, size = digests[name]
            obj = objects / digest
            if not obj.exists():
                src.chmod(0o444)  # nothing may write a stored version in place (serialize_map would)
                os.link(src, obj)
            entries[name] = FileEntry(digest, size)
            try:
                os.link(obj, tmp / name)
            except FileNotFoundError:  # an orphan object was collected just now: keep our own copy
                src.chmod(0o444)
                os.link(src, tmp / name)
        # objects/ itself is not fsynced: the version folder's own links keep the data; a lost object
        # name only costs one missed dedupe.
        return entries

    def restage(self, source: Version, formats: tuple[str, ...]) -> tuple[StagedFiles, list[str], Path | None]:
        """``source``'s files for a new version (restore, import): the graph as it is, the live image finished.

        The live image goes through :func:`~mapkeeper.store.images.finish_live_image` like every save's
        (issue 10.8: a version made before it still carries map_saver's traps). Unchanged files keep their
        entries (no copy, no hash); returns the files, what was changed, and the staging folder to remove.
        """
        files: StagedFiles = {n: (source.path / n, e) for n, e in source.files.items()}
        yaml_name = self.folder.live_yaml_name
        if yaml_name not in source.files:
            return files, [], None  # a version of the pose graph only
        live = set(self.folder.live_names)
        stage = self.folder.staging / f"restage_{secrets.token_hex(4)}"
        stage.mkdir(parents=True)
        try:
            shutil.copyfile(source.path / yaml_name, stage / yaml_name)
            for n in source.files:
                if n in live and n != yaml_name:
                    os.link(source.path / n, stage / n)
            image = normalize_image_key(stage / yaml_name, stage)
            finished, notes = finish_live_image(stage / yaml_name, image, formats)
        except BaseException:
            shutil.rmtree(stage, ignore_errors=True)
            raise
        for n in live & set(files):
            del files[n]
        for n, path in finished.items():
            same = n in source.files and (n != yaml_name or not notes)
            files[n] = (source.path / n, source.files[n]) if same else (path, None)
        return files, notes, stage

    def keep_existing(self, version: Version) -> None:
        """Make a version already in history the kept one: its kept copy first, then the commit point."""
        self.checkout.make(version)
        self.checkout.point(version.stamp)  # the commit point
        self.sync_links(version)
        self.tidier.free(self.checkout.others(version.stamp))
        self.tidier.rotate()

    def rotate(self) -> None:
        """Rotate history and quarantine (see :mod:`.tidy`)."""
        self.tidier.rotate()

    # ---------------------------------------------------------------------------------- kept links
    def sync_links(self, version: Version) -> list[str]:
        """Make the kept/live names links into the kept copy for the files ``version`` has; drop the others."""
        removed: list[str] = []
        changed = False
        for name in self.folder.managed_names:
            link = self.folder.root / name
            if name in version.files:
                want = self.folder.current_link(name)
                if link.is_symlink() and str(link.readlink()) == want:
                    continue
                if link.is_file() and not link.is_symlink() and hash_file(link)[0] != version.files[name].sha256:
                    self.keep_aside(link, version.stamp)
                replace_symlink(link, want)
            elif link.is_symlink() or link.exists():
                if not link.is_symlink():
                    self.keep_aside(link, version.stamp)
                link.unlink()
                removed.append(name)
                changed = True
        if changed:
            fsync_dir(self.folder.root)
        return removed

    def keep_aside(self, path: Path, stamp: str) -> None:
        """A foreign file at a managed name is linked into .mapkeeper/replaced/ before being replaced."""
        aside = self.folder.replaced / stamp
        aside.mkdir(parents=True, exist_ok=True)
        target = aside / path.name
        with contextlib.suppress(FileNotFoundError):
            target.unlink()
        os.link(path, target)

    def quarantine(
        self,
        folder: Path,
        reason: str,
        detail: str,
        *,
        why: str | None = None,
        driven_m: float | None = None,
        turned_rad: float | None = None,
    ) -> Path:
        """Move ``folder`` to ``history/quarantine/<stamp>`` with a REASON.txt; return where it went.

        REASON.txt also records the version kept now and the save's motion (:mod:`.quarantine`), so the
        refused save can be shown beside the version it would have replaced.
        """
        dest = self.folder.quarantine_dir / self.history.new_stamp()
        kept = self.history.current_stamp()
        self.folder.quarantine_dir.mkdir(parents=True, exist_ok=True)
        folder.rename(dest)
        with contextlib.suppress(OSError):  # a full disk must not hide the refusal itself
            write_reason(dest, reason, detail, kept=kept, why=why, driven_m=driven_m, turned_rad=turned_rad)
        with contextlib.suppress(OSError):
            fsync_dir(self.folder.quarantine_dir)
        return dest

    def fix_owner(self) -> None:
        """Run as root (a playbook, `sudo mapkeeper maps restore`), hand what was made to the folder's owner.

        Otherwise the supervisor, running as the robot's user, could not rotate or tidy root-owned
        versions later.
        """
        if os.geteuid() != 0:
            return
        f = self.folder
        st = f.root.stat()
        if st.st_uid == 0:
            return
        paths: list[Path] = [f.root / n for n in f.managed_names]
        for top in (f.meta, f.history_dir):
            paths.append(top)
            for dirpath, dirnames, filenames in os.walk(top):
                paths.extend(Path(dirpath) / n for n in (*dirnames, *filenames))
        for p in paths:
            with contextlib.suppress(FileNotFoundError):
                if p.lstat().st_uid != st.st_uid:
                    os.lchown(p, st.st_uid, st.st_gid)

    # ------------------------------------------------------------------------------------ recovery
    def legacy_files(self) -> list[Path]:
        """Regular files at the kept/live paths that the store does not manage yet (adopted on the next write)."""
        paths = [self.folder.root / n for n in self.folder.managed_names]
        return [p for p in paths if p.is_file() and not p.is_symlink()]

    def recover(self) -> None:
        """Under the lock: clean what an interrupted writer left, find the kept version, make its names whole.

        A lost or foreign ``current`` (deleted, dropped by a copy, pointing elsewhere) is never a reason to
        quarantine anything: the newest version of the store's own history that verifies is kept again
        (issue 14.1). Versions newer than a valid ``current`` are saves interrupted before their commit
        point and go to quarantine, as before.
        """
        self.tidier.clean_leftovers()
        kept = self.history.kept_version()
        if kept is None:
            kept = self._repoint()
        else:
            for v in self.history.versions():
                if v.seq > kept.seq:  # made complete, but the kill came before it became the kept version
                    self.quarantine(
                        v.path,
                        "interrupted",
                        "the save was interrupted before this version "
                        "became the kept one; the kept version stayed as it was",
                    )
        if kept is not None:
            self.ensure_kept_copy(kept)
            self.sync_links(kept)
        elif self.legacy_files():
            self._adopt_legacy()
        self.tidier.gc_objects()

    def _repoint(self) -> Version | None:
        """``current`` is missing or not the store's: keep the newest version that verifies (None: none does)."""
        f = self.folder
        why = self.history.current_pointer().problem
        if os.path.lexists(f.current) and not f.current.is_symlink():  # a copy that followed the links
            aside = f.replaced / f"current_{utc_now().strftime('%Y%m%d_%H%M%S')}_{secrets.token_hex(2)}"
            aside.parent.mkdir(parents=True, exist_ok=True)
            f.current.rename(aside)
            self.warnings.append(f"{META}/current was not a symlink; moved it to {aside}")
        versions = self.history.versions()
        if not versions:
            return None
        target = str(f.current.readlink()) if f.current.is_symlink() else ""
        wanted = target.rsplit("/", 1)[-1]
        for v in sorted(versions, key=lambda v: (v.stamp != wanted, -v.seq)):
            if not verify_files(v, where=f"{HISTORY}/{v.stamp}"):
                lost = f"pointed at {target!r}" if target else "was missing"
                self.warnings.append(
                    f"{META}/current {lost}: the kept map is {HISTORY}/{v.stamp} again (the "
                    f"{'version it named' if v.stamp == wanted else 'newest version that verifies'}); nothing "
                    "was quarantined"
                )
                return read_manifest(v.path, kept=True)
        self.warnings.append(
            f"{META}/current {why or 'is missing'}, and no version of {HISTORY}/ verifies: nothing is kept; "
            "restore a backup (`mapkeeper maps import`)"
        )
        return None

    def ensure_kept_copy(self, kept: Version) -> None:
        """Make the kept names resolve into a whole, unwritten copy of ``kept`` (repairing a write-through).

        Files changed through a kept or live name are moved to ``.mapkeeper/replaced/<stamp>_written/``
        first, so what an operator wrote there is not lost; the copy is then made again from history.
        """
        co = self.checkout
        pointer = self.history.current_pointer()
        intact = pointer.stamp == kept.stamp and not pointer.legacy and (co.dir / kept.stamp).is_dir()
        changed = co.changed(kept) if intact else []
        if intact and not changed:
            return
        if changed:
            aside = self.folder.replaced / f"{utc_now().strftime('%Y%m%d_%H%M%S')}_written"
            kept_aside = co.set_aside(kept, changed, aside)
            self.warnings.append(
                f"{', '.join(changed)} of the kept map had been written through its name; history/{kept.stamp} "
                f"is intact and the kept copy was made again from it"
                + (f" (the written files are in {aside})" if kept_aside else "")
            )
        co.make(kept)
        co.point(kept.stamp)
        self.sync_links(kept)
        self.tidier.free(co.others(kept.stamp))

    def _adopt_legacy(self) -> None:
        f = self.folder
        present = [p for p in f.kept_paths if p.is_file() and not p.is_symlink()]
        if len(present) == 1:
            raise StoreError(
                f"found {present[0].name} without its partner: a graph pair belongs together from one save; "
                "put the pair back (or move the single file aside) before saving",
                path=present[0],
            )
        if not present:
            return  # only a live image: nothing to continue from, the next save makes the first version
        files: StagedFiles = {}
        stage = f.staging / f"adopt_{secrets.token_hex(4)}"
        stage.mkdir()
        for p in self.legacy_files():
            os.link(p, stage / p.name)
            files[p.name] = (stage / p.name, None)
        ident: str | None = None
        orig = f.root / f.original_graph_names[0]
        note = "files found at the kept paths before the store managed them"
        if orig.is_file():
            ident = graph_identity(f.original, hash_file(orig)[0])
            note += f"; assumed to descend from the original {f.original} (install_live_map.sh made it from there)"
        self.commit_version(files, why="adopted", identity=ident, note=note)
        shutil.rmtree(stage, ignore_errors=True)
