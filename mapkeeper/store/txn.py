"""One save as a transaction: stage, verify against the guards, then keep atomically (or quarantine).

slam_toolbox's serialize_map and map_saver write into a fresh staging folder (``graph_base`` and
``image_base``); :meth:`SaveTransaction.verify` runs every guard of :mod:`.guards` and
:meth:`SaveTransaction.commit` makes the verified files the kept version through the store's one commit
point (:class:`~mapkeeper.store.writer.StoreWriter`). Every save goes this way, the first map included.
"""

from __future__ import annotations

import contextlib
import secrets
import shutil
from collections.abc import Callable, Sequence
from concurrent.futures import Future
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, NoReturn

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import fsync_dir
from mapkeeper.mapfolder import graph_files
from mapkeeper.store._fs import Digests, hash_file, store_os_error
from mapkeeper.store.guards import Refusal, StagedSave, first_refusal
from mapkeeper.store.images import stage_image
from mapkeeper.store.version import Version
from mapkeeper.store.writer import StoreWriter

if TYPE_CHECKING:
    from mapkeeper.schema.models import GrowthGuard

__all__ = ["GuardRefused", "SaveTransaction"]


class GuardRefused(StoreError):
    """A save was refused by a guard; the staged files are in ``quarantine`` with a reason file."""

    def __init__(self, message: str, *, quarantine: Path | None, reason: str) -> None:
        self.quarantine = quarantine
        self.reason = reason
        super().__init__(message)


class SaveTransaction:
    """One save: slam_toolbox and save_map write into ``folder``; :meth:`commit` verifies and keeps it."""

    def __init__(
        self,
        writer: StoreWriter,
        why: str,
        folder: Path,
        *,
        guard: GrowthGuard,
        live_formats: Sequence[str],
        identity: str | None,
        origin: str | None,
        note: str,
        on_close: Callable[[], None],
    ) -> None:
        self.writer = writer
        self.why = why
        self.folder = folder
        self.created_ns = folder.stat().st_mtime_ns
        self.graph_base = folder / writer.folder.kept
        self.image_base = folder / writer.folder.live
        self._guard = guard
        self._live_formats = tuple(live_formats)
        self._identity = identity
        self._origin = origin
        self._note = note
        self._on_close = on_close
        self._open = True
        self._verified: tuple[dict[str, Path], Digests | None] | None = None
        self._kept_copy: Future[Path] | None = None
        self.notes: list[str] = []
        self._saver_image: Path | None = None
        """What the store changed in the staged live image (map_saver's traps), for the caller to log."""

    def __enter__(self) -> SaveTransaction:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._open:
            self.abort()

    def _close(self) -> None:
        self._open = False
        self._on_close()

    def abort(self) -> None:
        """Throw the staged files away; the kept version stays as it was."""
        if not self._open:
            return
        try:
            if self._verified is not None and self._verified[1] is not None:
                self._verified[1].wait()
            self._drop_kept_copy()
            shutil.rmtree(self.folder, ignore_errors=True)
        finally:
            self._close()

    def staged(self, *, driven_m: float = 0.0, turned_rad: float = 0.0) -> StagedSave:
        """What the guards see of this save now."""
        names = self.writer.folder
        return StagedSave(
            folder=self.folder,
            why=self.why,
            created_ns=self.created_ns,
            graph=(self.folder / names.graph_names[0], self.folder / names.graph_names[1]),
            image_yaml=self.image_base.with_suffix(".yaml"),
            kept=self.writer.history.kept_version(),
            kept_name=names.kept,
            policy=self._guard,
            driven_m=driven_m,
            turned_rad=turned_rad,
            live_formats=self._live_formats,
        )

    def verify(self, *, driven_m: float = 0.0, turned_rad: float = 0.0) -> dict[str, Path]:
        """Run every guard; the files that form the version, or GuardRefused (staged files quarantined).

        The staged files are hashed and flushed in the background meanwhile, for :meth:`commit`.
        """
        if not self._open:
            raise StoreError("this save is already committed or aborted")
        if self._verified is not None:
            return self._verified[0]
        if driven_m < 0 or turned_rad < 0:
            self.abort()
            raise StoreError(f"driven_m {driven_m} and turned_rad {turned_rad} must not be negative")
        names = self.writer.folder
        staged = [self.folder / n for n in names.managed_names]
        staged = [p for p in staged if p.is_file() and not p.is_symlink()]
        prehashed = Digests(staged, self.writer.tidier.pool) if staged else None
        try:
            save = self.staged(driven_m=driven_m, turned_rad=turned_rad)
            refusal = first_refusal(save)
            if refusal is not None:
                raise refusal
            files = self._files(save)
        except Refusal as r:
            if prehashed:
                prehashed.wait()
            self._refuse(r, driven_m, turned_rad)
        except OSError as exc:
            self._fail(exc, prehashed)
        except BaseException:
            self._close()  # a bug or an interrupt: the next writer cleans the staging folder up
            raise
        self._verified = (files, prehashed)
        self._kept_copy = self.writer.tidier.pool.submit(self.writer.checkout.prepare, files)
        return files

    def _drop_kept_copy(self) -> None:
        """Wait for the kept copy being made for this save and delete it (the save was not kept)."""
        future, self._kept_copy = self._kept_copy, None
        if future is None:
            return
        with contextlib.suppress(Exception):  # a failed copy removed itself; the save's own error is what counts
            shutil.rmtree(future.result(), ignore_errors=True)

    def _files(self, save: StagedSave) -> dict[str, Path]:
        """The version's files: the pair, and the finished live image (its YAML and every live format)."""
        files = {p.name: p for p in save.graph}
        if not save.image_yaml.is_file():
            return files  # a first map kept as its pose graph only (the image guard allowed it)
        live, notes = save.live
        self.notes.extend(notes)
        self._saver_image = save.image
        files.update(live)
        return files

    def _refuse(self, r: Refusal, driven_m: float, turned_rad: float) -> NoReturn:
        try:
            where = self.writer.quarantine(
                self.folder, r.reason, r.detail, why=self.why, driven_m=driven_m, turned_rad=turned_rad
            )
        finally:
            self._close()
        raise GuardRefused(
            f"save refused ({r.reason}): {r.detail}; the kept map is untouched, the staged files are in {where}",
            quarantine=where,
            reason=r.reason,
        ) from None

    def _fail(self, exc: OSError, prehashed: Digests | None) -> NoReturn:
        try:
            if prehashed:
                prehashed.wait()
            self._drop_kept_copy()
            shutil.rmtree(self.folder, ignore_errors=True)
        finally:
            self._close()
        raise store_os_error(exc, self.writer.folder.root, "save failed, the kept map is untouched") from exc

    def export_as(self, dest: Path, name: str) -> list[Path]:
        """Copy the verified files out as ``dest/<name>.*`` (the pair, the YAML and the image map_saver wrote).

        The mapper keeps its first map as the original this way (or as a remap folder beside it). Each
        file appears whole (copy, fsync, rename); the image and its YAML first, then ``.data``, then
        ``.posegraph``, because an existing ``.posegraph`` is what marks a graph (install_live_map.sh).
        """
        files = self.verify()
        names = self.writer.folder
        dest.mkdir(exist_ok=True)
        out: list[Path] = []
        yaml_path = self.image_base.with_suffix(".yaml")
        if yaml_path.name in files:
            stage_image(yaml_path, dest / name, image=self._saver_image)  # the image map_saver wrote
            out.append(dest / f"{name}.yaml")
        for src_name, dest_name in reversed(list(zip(names.graph_names, graph_files(name), strict=True))):
            target = dest / dest_name
            tmp = target.with_name(f".{dest_name}.{secrets.token_hex(3)}.tmp")
            shutil.copyfile(files[src_name], tmp)
            hash_file(tmp, fsync=True)
            tmp.replace(target)
            out.append(target)
        fsync_dir(dest)
        return out

    def commit(self, *, driven_m: float, turned_rad: float) -> Version:
        """Verify the staged files (unless :meth:`verify` did), then make them the kept version atomically."""
        files = self.verify(driven_m=driven_m, turned_rad=turned_rad)
        assert self._verified is not None
        prehashed = self._verified[1]
        try:
            version, _ = self.writer.commit_version(
                {n: (p, None) for n, p in files.items()},
                why=self.why,
                identity=self._identity,
                origin=self._origin,
                driven_m=driven_m,
                turned_rad=turned_rad,
                note=self._note,
                prehashed=prehashed,
                kept_copy=self._kept_copy,
            )
            self._kept_copy = None  # installed (or removed again by commit_version on its failure)
        except OSError as exc:
            self._fail(exc, prehashed)
        except BaseException:
            self._close()
            raise
        self.writer.tidier.discard(self.folder)
        self._close()
        return version
