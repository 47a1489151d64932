"""One stored version of the map: its manifest (what, when, why, which map it descends from) and checks."""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.mapfolder import graph_files
from mapkeeper.store._fs import HashCache

__all__ = [
    "MANIFEST",
    "FileEntry",
    "Problem",
    "Version",
    "Why",
    "check_name",
    "file_entry",
    "read_manifest",
    "verify_files",
]

MANIFEST = "manifest.json"
FORMAT = "mapkeeper-map-version/1"
_SHA256 = re.compile(r"[0-9a-f]{64}")
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=@,-]*")
"""A plain file name: no separator, no leading dot, no control or shell-special character (stamps too)."""


def check_name(name: object, what: str) -> str:
    """``name`` when it is a plain file name of a version, else ValueError naming ``what`` and why.

    The one rule for every name a manifest, a bundle index or a stamp carries: a name is joined to a
    folder of the store, so ``/abs/secret`` or ``../../x`` would reach outside it (issue 14.4).
    """
    if not isinstance(name, str):
        raise ValueError(f"{what} {name!r} is not a string")
    if len(name.encode("utf-8")) > 255 or not _NAME.fullmatch(name) or name in (MANIFEST, ".", ".."):
        raise ValueError(
            f"{what} {name!r} is not a plain file name (letters, digits, _ . + = @ , -; no '/', no leading "
            "dot, at most 255 bytes)"
        )
    return name


def file_entry(raw: object, what: str) -> FileEntry:
    """A ``{"sha256": <64 hex>, "size": <int >= 0>}`` object as a FileEntry; ValueError naming ``what``."""
    if not isinstance(raw, dict) or set(raw) != {"sha256", "size"}:
        raise ValueError(f"{what}: expected an object with exactly sha256 and size, got {_shape(raw)}")
    sha, size = raw["sha256"], raw["size"]
    if not isinstance(sha, str) or not _SHA256.fullmatch(sha):
        raise ValueError(f"{what}: sha256 {sha!r} is not 64 lowercase hex digits")
    if not isinstance(size, int) or isinstance(size, bool) or not 0 <= size < 1 << 53:
        raise ValueError(f"{what}: size {size!r} is not a byte count")
    return FileEntry(sha, size)


def _shape(raw: object) -> str:
    """A short description of a JSON value's shape, for an error message."""
    if isinstance(raw, dict):
        return "an object with keys " + ", ".join(sorted(repr(k) for k in raw))[:120]
    return {list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(type(raw), type(raw).__name__)


def _field(doc: dict[str, Any], key: str, kind: type | tuple[type, ...], *, optional: bool = False) -> Any:
    """``doc[key]`` when it has the JSON type ``kind`` (bool is never a number); ValueError otherwise."""
    if key not in doc:
        if optional:
            return None
        raise ValueError(f"{key}: missing")
    value = doc[key]
    if value is None and optional:
        return None
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
        raise ValueError(f"{key}: {_shape(value)} where {'/'.join(k.__name__ for k in kinds)} belongs")
    return value


Why = Literal["after a drive", "periodic", "remap", "restore", "first map", "adopted", "import"]
"""Why a version was made; "adopted" = files found at the kept paths before the store managed them."""


@dataclass(frozen=True)
class FileEntry:
    """A file of a version as the manifest records it."""

    sha256: str
    size: int


@dataclass(frozen=True)
class Problem:
    """One thing wrong in the store: ``kind`` is missing, corrupt, mismatched or unreadable."""

    where: str
    kind: Literal["missing", "corrupt", "mismatched", "unreadable"]
    detail: str

    def format(self) -> str:
        """``history/20261006_153709/room.posegraph: corrupt: sha256 ... != manifest ...``."""
        return f"{self.where}: {self.kind}: {self.detail}"


@dataclass(frozen=True)
class Version:
    """A version of the kept map: an immutable folder ``history/<stamp>/`` with its manifest."""

    stamp: str
    path: Path
    seq: int
    created: str
    why: str
    identity: str
    previous: str | None
    spec_hash: str
    files: dict[str, FileEntry]
    driven_m: float = 0.0
    turned_rad: float = 0.0
    restored_from: str | None = None
    note: str = ""
    kept: bool = field(default=False, compare=False)

    def graph_bytes(self, kept_name: str) -> int:
        """Size of the graph pair (posegraph + data) in bytes."""
        return sum(self.files[n].size for n in graph_files(kept_name) if n in self.files)

    def to_json(self) -> dict[str, Any]:
        """The manifest document (also what ``maps list --json`` shows per version)."""
        return {
            "format": FORMAT,
            "stamp": self.stamp,
            "seq": self.seq,
            "created": self.created,
            "why": self.why,
            "identity": self.identity,
            "previous": self.previous,
            "spec_hash": self.spec_hash,
            "driven_m": self.driven_m,
            "turned_rad": self.turned_rad,
            "restored_from": self.restored_from,
            "note": self.note,
            "files": {n: {"sha256": e.sha256, "size": e.size} for n, e in sorted(self.files.items())},
        }

    def write_manifest(self, folder: Path) -> None:
        """Write the manifest atomically and durably into ``folder``."""
        atomic_write_text(folder / MANIFEST, json.dumps(self.to_json(), indent=2, sort_keys=True) + "\n", mode=0o444)


def read_manifest(folder: Path, *, kept: bool = False) -> Version:
    """Read ``folder/manifest.json``; StoreError naming the file and the field when it is unusable.

    Strict about shapes (a list where an object belongs, a string where a number belongs), about names
    (:func:`check_name`: every file name and the stamp are plain names) and about the stamp matching the
    folder's name, so that nothing read from a manifest can point outside its version (issue 14.4/14.8).
    """
    path = folder / MANIFEST
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StoreError("no manifest: not a complete version", path=path) from None
    except (OSError, ValueError, RecursionError) as exc:
        raise StoreError(f"manifest unreadable: {exc}", path=path) from None
    try:
        if not isinstance(doc, dict):
            raise ValueError(f"the manifest is {_shape(doc)}, not an object")
        if doc.get("format") != FORMAT:
            raise ValueError(f"format {doc.get('format')!r}, expected {FORMAT!r}")
        stamp = check_name(_field(doc, "stamp", str), "stamp")
        if stamp != folder.name:
            raise ValueError(f"stamp {stamp!r} differs from its folder {folder.name!r}")
        raw_files = _field(doc, "files", dict)
        files = {check_name(n, "file name"): file_entry(e, f"files.{n}") for n, e in raw_files.items()}
        previous = _field(doc, "previous", str, optional=True)
        restored = _field(doc, "restored_from", str, optional=True)
        return Version(
            stamp=stamp,
            path=folder,
            seq=_field(doc, "seq", int),
            created=_field(doc, "created", str),
            why=_field(doc, "why", str),
            identity=_field(doc, "identity", str),
            previous=None if previous is None else check_name(previous, "previous"),
            spec_hash=_field(doc, "spec_hash", str, optional=True) or "",
            files=files,
            driven_m=float(_field(doc, "driven_m", (int, float), optional=True) or 0.0),
            turned_rad=float(_field(doc, "turned_rad", (int, float), optional=True) or 0.0),
            restored_from=None if restored is None else check_name(restored, "restored_from"),
            note=_field(doc, "note", str, optional=True) or "",
            kept=kept,
        )
    except ValueError as exc:
        raise StoreError(f"manifest field missing or wrong: {exc}", path=path) from None


def verify_files(version: Version, *, where: str, cache: HashCache | None = None) -> list[Problem]:
    """Compare every file of ``version`` against its manifest (size, then sha256); extra files are mismatched."""
    cache = cache or HashCache()
    problems: list[Problem] = []
    for name, entry in sorted(version.files.items()):
        p = version.path / name
        label = f"{where}/{name}"
        try:
            digest, size = cache.digest(p)
        except FileNotFoundError:
            problems.append(Problem(label, "missing", "listed in the manifest, not on disk"))
            continue
        except OSError as exc:
            problems.append(Problem(label, "unreadable", exc.strerror or str(exc)))
            continue
        if size != entry.size:
            problems.append(Problem(label, "mismatched", f"size {size} bytes, manifest says {entry.size}"))
        elif digest != entry.sha256:
            problems.append(Problem(label, "corrupt", f"sha256 {digest[:12]}..., manifest says {entry.sha256[:12]}..."))
    listed = set(version.files) | {MANIFEST}
    for extra in sorted(p.name for p in version.path.iterdir() if p.name not in listed):
        problems.append(Problem(f"{where}/{extra}", "mismatched", "on disk but not in the manifest"))
    return problems
