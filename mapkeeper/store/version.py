"""One stored version of the map: its manifest (what, when, why, which map it descends from) and checks."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.mapfolder import graph_files
from mapkeeper.store._fs import HashCache

__all__ = ["MANIFEST", "FileEntry", "Problem", "Version", "Why", "read_manifest", "verify_files"]

MANIFEST = "manifest.json"
FORMAT = "mapkeeper-map-version/1"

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
    """Read ``folder/manifest.json``; StoreError naming the file and the field when it is unusable."""
    path = folder / MANIFEST
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise StoreError("no manifest: not a complete version", path=path) from None
    except (OSError, ValueError) as exc:
        raise StoreError(f"manifest unreadable: {exc}", path=path) from None
    try:
        if doc.get("format") != FORMAT:
            raise ValueError(f"format {doc.get('format')!r}, expected {FORMAT!r}")
        files = {str(n): FileEntry(str(e["sha256"]), int(e["size"])) for n, e in dict(doc["files"]).items()}
        return Version(
            stamp=str(doc["stamp"]),
            path=folder,
            seq=int(doc["seq"]),
            created=str(doc["created"]),
            why=str(doc["why"]),
            identity=str(doc["identity"]),
            previous=None if doc.get("previous") is None else str(doc["previous"]),
            spec_hash=str(doc.get("spec_hash", "")),
            files=files,
            driven_m=float(doc.get("driven_m", 0.0)),
            turned_rad=float(doc.get("turned_rad", 0.0)),
            restored_from=None if doc.get("restored_from") is None else str(doc["restored_from"]),
            note=str(doc.get("note", "")),
            kept=kept,
        )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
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
