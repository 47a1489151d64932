"""Backup bundles of a whole store: one tar with every version, its manifests and the maps folder's own files.

Layout of a bundle (plain tar; hard-linked identical files are stored once)::

    mapkeeper-bundle.json        format, kept stamp, identity, spec hash, extras' sha256 + size
    history/<stamp>/manifest.json + files   every version of the store
    extras/<name>                the other regular files of the maps folder: the original
                                 (room_20260928.*), keepout mask, home/last pose, .mapid sidecars

Import checks every checksum in the bundle (each version against its manifest,
each extra against the bundle's list) before it changes anything in the store.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import io
import json
import lzma
import os
import secrets
import shutil
import tarfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import check_output_path, fsync_dir, make_parent_folders, replace_atomically
from mapkeeper.mapfolder import HISTORY, META
from mapkeeper.store._fs import free_bytes, hash_file, os_error_message, store_os_error, utc_now
from mapkeeper.store.core import MapStore
from mapkeeper.store.version import (
    MANIFEST,
    FileEntry,
    Version,
    check_name,
    file_entry,
    read_manifest,
    verify_files,
)
from mapkeeper.store.writer import StoreWriter

__all__ = [
    "BUNDLE_FORMAT",
    "BundleIndex",
    "ExportResult",
    "ImportResult",
    "export_store",
    "import_bundle",
    "unpack_for_reading",
]

BUNDLE_FORMAT = "mapkeeper-store-bundle/1"
BUNDLE_INDEX = "mapkeeper-bundle.json"
EXTRAS = "extras"


@dataclass(frozen=True)
class ExportResult:
    """What went into a bundle."""

    path: Path
    kept: str | None
    versions: list[str]
    extras: list[str]
    size: int


@dataclass(frozen=True)
class ImportResult:
    """What an import added and which version is kept afterwards."""

    kept: Version
    added: list[str]
    skipped: list[str]
    extras: list[str]


def _extras(store: MapStore) -> list[Path]:
    managed = {*store.graph_names, *store.live_names}
    return sorted(
        p
        for p in store.root.iterdir()
        if p.is_file() and not p.is_symlink() and not p.name.startswith(".") and p.name not in managed
    )


def export_store(store: MapStore, out: Path, *, wait_s: float = 30.0) -> ExportResult:
    """Write every version plus the folder's own files into one tar at ``out`` (atomically).

    ``out``'s missing folders are created once the store has verified (the CLI's output-path rule).
    """
    out = Path(out)
    check_output_path(out, make_parents=True)
    with store.lock("mapkeeper export", wait_s=wait_s):
        kept = store.kept_version()
        versions = store.versions()
        if not versions:
            raise StoreError("the store holds no version yet: nothing to back up", path=store.root)
        problems = [p for v in versions for p in store.verify_version(v)]
        if problems:
            raise StoreError(
                "refusing to export a store that fails verification (run `mapkeeper maps verify`): "
                + "; ".join(p.format() for p in problems[:5]),
                path=store.root,
            )
        extras = _extras(store)
        index = {
            "format": BUNDLE_FORMAT,
            "created": utc_now().strftime("%Y-%m-%dT%H:%M:%SZ"),
            "source": str(store.root),
            "kept": kept.stamp if kept else None,
            "identity": kept.identity if kept else None,
            "spec_hash": store.spec_hash,
            "versions": [v.stamp for v in versions],
            "extras": {p.name: dict(zip(("sha256", "size"), hash_file(p), strict=True)) for p in extras},
        }
        make_parent_folders(out)
        tmp = out.with_name(f".{out.name}.{secrets.token_hex(3)}.tmp")
        try:
            with tarfile.open(tmp, "w", format=tarfile.PAX_FORMAT) as tar:
                data = (json.dumps(index, indent=2, sort_keys=True) + "\n").encode("utf-8")
                info = tarfile.TarInfo(BUNDLE_INDEX)
                info.size = len(data)
                info.mtime = int(utc_now().timestamp())
                info.mode = 0o644
                tar.addfile(info, io.BytesIO(data))
                for v in versions:
                    tar.add(v.path, arcname=f"{HISTORY}/{v.stamp}", recursive=True)
                for p in extras:
                    tar.add(p, arcname=f"{EXTRAS}/{p.name}")
            with tmp.open("rb") as fh:
                os.fsync(fh.fileno())
            replace_atomically(tmp, out)
        except OSError as exc:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            raise StoreError(f"export failed: {os_error_message(exc)}", path=out) from exc
    return ExportResult(
        out, kept.stamp if kept else None, [v.stamp for v in versions], [p.name for p in extras], out.stat().st_size
    )


def _member_path(raw: str, bundle: Path, *, file: bool) -> PurePosixPath:
    """A member name as a path of the bundle's layout; StoreError for anything else.

    Files: the index, ``history/<stamp>/<name>`` and ``extras/<name>``; folders: ``history``,
    ``history/<stamp>`` and ``extras``. Every part is a plain name (:func:`check_name`).
    """
    parts = PurePosixPath(raw).parts
    try:
        if raw.startswith("/") or not parts or ".." in parts:
            raise ValueError("it leaves the bundle")
        top, rest = parts[0], parts[1:]
        for i, part in enumerate(rest):
            if not (top == HISTORY and i == 1 and part == MANIFEST):
                check_name(part, "stamp" if i == 0 and top == HISTORY else "name")
        shape = (top, len(rest), file)
        allowed = {(BUNDLE_INDEX, 0, True), (HISTORY, 0, False), (HISTORY, 1, False), (HISTORY, 2, True)}
        allowed |= {(EXTRAS, 0, False), (EXTRAS, 1, True)}
        if shape not in allowed:
            raise ValueError("not part of a mapkeeper store bundle")
    except ValueError as exc:
        raise StoreError(f"unexpected member {raw!r}: {exc}", path=bundle) from None
    return PurePosixPath(*parts)


def _unpack(bundle: Path, dest: Path) -> None:
    """Extract by hand: regular files, folders and hard links inside the bundle, each once, nothing else.

    The members' sizes are summed before anything is written: a bundle claiming more than the free space
    of the maps filesystem is refused whole, instead of filling the disk the supervisor saves to.
    """
    try:
        with tarfile.open(bundle, "r:*") as tar:
            members = tar.getmembers()
            for m in members:
                if not (m.isfile() or m.isdir() or m.islnk()):
                    raise StoreError(f"member {m.name!r} is neither a file, a folder nor a hard link", path=bundle)
                _member_path(m.name, bundle, file=not m.isdir())
                if m.islnk():
                    _member_path(m.linkname, bundle, file=True)
            need = sum(m.size for m in members if m.isfile())
            if need > free_bytes(dest):
                raise StoreError(
                    f"the bundle unpacks to {need} bytes, more than the {free_bytes(dest)} bytes free beside the store",
                    path=bundle,
                )
            for m in members:
                _unpack_member(tar, m, bundle, dest)
    except (tarfile.TarError, EOFError, zlib.error, lzma.LZMAError) as exc:
        raise StoreError(f"not a readable tar: {_one_line(exc)}", path=bundle) from None
    except OSError as exc:
        if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM):
            raise
        raise StoreError(f"not a readable tar: {_one_line(exc)}", path=bundle) from None


def _one_line(exc: BaseException) -> str:
    """tarfile's reason on one line (``file could not be opened successfully:`` lists each method below)."""
    lines = [ln.strip(" -") for ln in str(exc).splitlines() if ln.strip()]
    return "; ".join(lines)[:300] or type(exc).__name__


def _unpack_member(tar: tarfile.TarFile, m: tarfile.TarInfo, bundle: Path, dest: Path) -> None:
    rel = _member_path(m.name, bundle, file=not m.isdir())
    target = dest.joinpath(*rel.parts)
    if m.isdir():
        target.mkdir(parents=True, exist_ok=True)
        return
    if os.path.lexists(target):
        raise StoreError(f"member {m.name!r} is in the bundle twice", path=bundle)
    target.parent.mkdir(parents=True, exist_ok=True)
    if m.islnk():
        src = dest.joinpath(*_member_path(m.linkname, bundle, file=True).parts)
        if not src.is_file() or src.is_symlink():
            raise StoreError(f"hard link {m.name!r} -> {m.linkname!r}: no such file earlier in the bundle", path=bundle)
        target.hardlink_to(src)
        return
    fh = tar.extractfile(m)
    if fh is None:
        raise StoreError(f"member {m.name!r} has no data", path=bundle)
    with fh, target.open("xb") as out:
        shutil.copyfileobj(fh, out, 1 << 20)


def import_bundle(
    store: MapStore,
    bundle: Path,
    *,
    replace: bool = False,
    navigation_active: Callable[[], bool] | None = None,
) -> ImportResult:
    """Check a bundle completely, then add its versions and files to the store and keep its kept version."""
    bundle = Path(bundle)
    if not bundle.is_file():
        raise StoreError("no such bundle", path=bundle)
    store.refuse_while_navigating(navigation_active, "import a bundle")
    with store.writer("mapkeeper import") as w:
        work = store.meta / f"import-{secrets.token_hex(4)}"
        work.mkdir()
        try:
            return _import(store, w, bundle, work, replace)
        except OSError as exc:
            raise store_os_error(exc, store.root, f"import of {bundle} failed, the kept map is untouched") from exc
        finally:
            shutil.rmtree(work, ignore_errors=True)


@dataclass(frozen=True)
class _Bundle:
    """An unpacked bundle whose every checksum matched: its versions, kept stamp and extra files."""

    work: Path
    versions: list[Version]
    kept_stamp: str
    extras: dict[str, FileEntry]


def _read_index(bundle: Path, work: Path, store: MapStore | None) -> tuple[str, dict[str, FileEntry]]:
    """The kept stamp and the extras' entries of the bundle index; StoreError when it is unusable.

    Every name is checked with the manifests' own rule (:func:`check_name`), and an extra must not take
    a name the store manages or uses itself: extras are written to the top of the maps folder. Without
    a store (reading a bundle, :func:`unpack_for_reading`) only the store's own folders are reserved:
    the robot's graph and live names come from its spec, which a bundle alone does not carry.
    """
    reserved = {*(store.folder.managed_names if store is not None else ()), HISTORY, META}
    try:
        index = json.loads((work / BUNDLE_INDEX).read_text(encoding="utf-8"))
        if not isinstance(index, dict):
            raise ValueError(f"the index is {type(index).__name__}, not an object")
        if index.get("format") != BUNDLE_FORMAT:
            raise ValueError(f"format {index.get('format')!r}, expected {BUNDLE_FORMAT!r}")
        kept_stamp = check_name(index.get("kept"), "kept")
        raw = index.get("extras")
        if not isinstance(raw, dict):
            raise ValueError(f"extras: {type(raw).__name__} where an object of name -> sha256/size belongs")
        extras: dict[str, FileEntry] = {}
        for n, e in raw.items():
            if check_name(n, "extras name") in reserved:
                raise ValueError(f"extras name {n!r} is a name the store manages itself")
            extras[n] = file_entry(e, f"extras.{n}")
    except (OSError, ValueError, RecursionError) as exc:
        raise StoreError(f"bundle index {BUNDLE_INDEX} missing or wrong: {exc}", path=bundle) from None
    return kept_stamp, extras


def _checked(bundle: Path, work: Path, store: MapStore | None) -> _Bundle:
    """Phase 1: check everything in the unpacked bundle, touch nothing; StoreError listing the problems.

    Each version folder's manifest must carry the folder's stamp and plain file names of its own folder
    (:func:`read_manifest`), and every file the bundle holds must be one its manifest or index lists.
    """
    kept_stamp, extras = _read_index(bundle, work, store)
    versions: list[Version] = []
    problems: list[str] = []
    hist = work / HISTORY
    for d in sorted(hist.iterdir()) if hist.is_dir() else []:
        try:
            if not d.is_dir() or d.is_symlink():
                raise StoreError(f"{d.name} is not a version folder", path=d)
            v = read_manifest(d)
        except StoreError as exc:
            problems.append(f"{HISTORY}/{d.name}: unreadable: {exc.message}")
            continue
        problems.extend(p.format() for p in verify_files(v, where=f"{HISTORY}/{d.name}"))
        versions.append(v)
    listed = set(extras)
    on_disk = {p.name for p in (work / EXTRAS).iterdir()} if (work / EXTRAS).is_dir() else set()
    problems.extend(f"{EXTRAS}/{n}: not listed in the bundle index" for n in sorted(on_disk - listed))
    for name, entry in extras.items():
        p = work / EXTRAS / name
        if not p.is_file():
            problems.append(f"{EXTRAS}/{name}: missing")
        elif hash_file(p) != (entry.sha256, entry.size):
            problems.append(f"{EXTRAS}/{name}: corrupt: checksum differs from the bundle index")
    if kept_stamp not in {v.stamp for v in versions}:
        problems.append(f"the bundle's kept version {kept_stamp} is not in it")
    if problems:
        raise StoreError("refusing the bundle, nothing was changed: " + "; ".join(problems[:8]), path=bundle)
    return _Bundle(work, versions, kept_stamp, extras)


def _plan(store: MapStore, b: _Bundle) -> tuple[list[str], dict[str, str]]:
    """Which of the bundle's versions the store has already (skipped), and which need a new stamp (renamed)."""
    skipped: list[str] = []
    renamed: dict[str, str] = {}
    for v in b.versions:
        mine = store.history_dir / v.stamp
        if mine.exists():
            try:
                same = read_manifest(mine).files == v.files
            except StoreError:
                same = False
            if not same:  # another store's version made in the same second: import it under a new stamp
                n = 1
                while (store.history_dir / f"{v.stamp}_i{n}").exists():
                    n += 1
                renamed[v.stamp] = f"{v.stamp}_i{n}"
                continue
            skipped.append(v.stamp)
    return skipped, renamed


def _add_version(store: MapStore, v: Version, d: Path, stamp: str, bundle: Path) -> None:
    """Link one checked version's files into objects/ (reusing identical ones) and move it into history."""
    for name, entry in v.files.items():
        f = d / name
        obj = store.objects / entry.sha256
        if obj.exists():
            if f.samefile(obj):  # already linked (tar stored it as a hard link to an earlier copy)
                continue
            tmp = d / f".{name}.tmp"
            tmp.hardlink_to(obj)
            tmp.replace(f)
        else:
            f.chmod(0o444)
            obj.hardlink_to(f)
    (d / MANIFEST).chmod(0o444)
    if stamp != v.stamp:
        note = f"{v.note}; imported as {stamp} (was {v.stamp} in {bundle.name})".lstrip("; ")
        dataclasses.replace(v, stamp=stamp, note=note).write_manifest(d)
    fsync_dir(d)
    d.rename(store.history_dir / stamp)


def _import(store: MapStore, w: StoreWriter, bundle: Path, work: Path, replace: bool) -> ImportResult:
    _unpack(bundle, work)
    b = _checked(bundle, work, store)
    _check_live(store, b, bundle)
    current = store.kept_version()
    if current is not None and not replace:
        raise StoreError(
            f"the store already keeps {current.stamp} ({current.identity}); pass --replace to make the "
            f"bundle's {b.kept_stamp} the kept map (the current one stays in history)",
            path=store.root,
        )
    skipped, renamed = _plan(store, b)
    kept_stamp = renamed.get(b.kept_stamp, b.kept_stamp)
    odd = [n for n in b.extras if os.path.lexists(store.root / n) and not _plain_file(store.root / n)]
    if odd:
        raise StoreError(
            f"{', '.join(odd)} exist(s) in the maps folder but not as a regular file; the bundle's copy cannot "
            "replace it (move it aside first)",
            path=store.root,
        )
    conflicts = [
        n for n, e in b.extras.items() if (store.root / n).is_file() and hash_file(store.root / n) != (e.sha256, e.size)
    ]
    if conflicts and not replace:
        raise StoreError(
            f"{', '.join(conflicts)} differ(s) from the bundle's copy; pass --replace to overwrite "
            "(the old files are kept in .mapkeeper/replaced/)",
            path=store.root,
        )

    # Phase 2: apply. Versions first (content-addressed), then the kept pointer, then the folder's files.
    added: list[str] = []
    for v in b.versions:
        if v.stamp not in skipped:
            stamp = renamed.get(v.stamp, v.stamp)
            _add_version(store, v, work / HISTORY / v.stamp, stamp, bundle)
            added.append(stamp)
    fsync_dir(store.objects)
    fsync_dir(store.history_dir)
    kept = _keep(store, w, kept_stamp, first=current is None, bundle=bundle)
    stamp = utc_now().strftime("%Y%m%d_%H%M%S")
    for name in b.extras:
        dest = store.root / name
        if dest.is_file():
            if name not in conflicts:
                continue
            w.keep_aside(dest, f"import_{stamp}")
        replace_atomically(work / EXTRAS / name, dest)
    return ImportResult(kept, added, skipped, sorted(b.extras))


def _plain_file(p: Path) -> bool:
    return p.is_file() and not p.is_symlink()


def _keep(store: MapStore, w: StoreWriter, kept_stamp: str, *, first: bool, bundle: Path) -> Version:
    """Make the bundle's kept version the store's: point at it when it is the newest of an empty store,
    else commit it as a new version (nothing in the store is lost)."""
    top = max(store.versions(), key=lambda x: x.seq)
    source = read_manifest(store.history_dir / kept_stamp)
    files, notes, stage = w.restage(source, store.live_formats)  # the live image as every save's (10.8)
    try:
        if first and top.stamp == kept_stamp and not notes and set(files) == set(source.files):
            kept = read_manifest(store.history_dir / kept_stamp, kept=True)
            w.keep_existing(kept)
            return kept
        kept, _ = w.commit_version(
            files, why="import", identity=source.identity, restored_from=kept_stamp, note=f"imported from {bundle}"
        )
        return kept
    finally:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)


def _check_live(store: MapStore, b: _Bundle, bundle: Path) -> None:
    """Phase 1 too: the kept version's live image, finished as the import will finish it, must load."""
    from mapkeeper.errors import MapFileError
    from mapkeeper.store.images import finish_live_image, normalize_image_key

    src = b.work / HISTORY / b.kept_stamp
    yaml_name = store.folder.live_yaml_name
    if not (src / yaml_name).is_file():
        return
    trial = b.work / ".live-check"
    trial.mkdir()
    for n in store.folder.live_names:
        if (src / n).is_file():
            shutil.copyfile(src / n, trial / n)
    try:
        finish_live_image(trial / yaml_name, normalize_image_key(trial / yaml_name, trial), store.live_formats)
    except MapFileError as exc:
        raise StoreError(
            f"refusing the bundle, nothing was changed: the live image of {b.kept_stamp} does not load as "
            f"navigation needs it: {exc.message}",
            path=bundle,
        ) from None
    finally:
        shutil.rmtree(trial, ignore_errors=True)


@dataclass(frozen=True)
class BundleIndex:
    """What a bundle's index says about where and when it was made."""

    path: Path
    created: str | None
    source: str | None
    kept: str
    identity: str | None
    spec_hash: str
    extras: list[str]


def unpack_for_reading(bundle: Path, dest: Path) -> BundleIndex:
    """Unpack ``bundle`` into the empty folder ``dest`` and check it exactly as :func:`import_bundle` does.

    A bundle import would refuse is refused here too (StoreError listing the problems). Then ``dest`` is
    laid out as a maps folder that a :class:`MapStore` reads without changing anything: the versions in
    ``history/``, the extras (keepout mask, poses, ``.mapid`` sidecars) at the top and
    ``.mapkeeper/current`` naming the bundle's kept version. Nothing outside ``dest`` is written.
    """
    bundle = Path(bundle)
    if not bundle.is_file():
        raise StoreError("no such bundle", path=bundle)
    try:
        _unpack(bundle, dest)
        b = _checked(bundle, dest, None)
        index = json.loads((dest / BUNDLE_INDEX).read_text(encoding="utf-8"))
        for name in b.extras:
            if PurePosixPath(name).name != name or name in ("", ".", ".."):
                raise StoreError(f"bundle index names an extra file {name!r} that is not a plain name", path=bundle)
            (dest / EXTRAS / name).rename(dest / name)
        (dest / META).mkdir(exist_ok=True)
        (dest / META / "current").symlink_to(f"../{HISTORY}/{b.kept_stamp}")
    except OSError as exc:
        raise StoreError(f"cannot read the bundle: {os_error_message(exc)}", path=bundle) from exc

    def text(key: str) -> str | None:
        value = index.get(key)
        return None if value is None else str(value)

    return BundleIndex(
        path=bundle,
        created=text("created"),
        source=text("source"),
        kept=b.kept_stamp,
        identity=text("identity"),
        spec_hash=text("spec_hash") or "",
        extras=sorted(b.extras),
    )
