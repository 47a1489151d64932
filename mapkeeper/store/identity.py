"""Map identities of the files made for one map: keepout masks and home poses carry a ``<file>.mapid`` sidecar.

A map identity (``<first map name>@<sha256[:12] of its graph>``) is recorded in every manifest; each save
inherits it, a remap makes a new one. A mask or a pose made on one map sits in the wrong place on another
(each new map has its own frame), so the store refuses one whose sidecar names another identity.
"""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.mapfolder import MapFolder
from mapkeeper.store._fs import utc_now

__all__ = [
    "IdentityMismatch",
    "check_identity",
    "graph_identity",
    "identity_of",
    "stale_identity_files",
    "stamp_identity",
]


class IdentityMismatch(StoreError):
    """A keepout mask or home pose was made for another map identity (another map frame)."""


def graph_identity(name: str, graph_sha256: str) -> str:
    """``<name>@<sha256[:12]>``: the identity of a map first made as ``name`` with this graph."""
    return f"{name}@{graph_sha256[:12]}"


def identity_of(path: Path) -> str | None:
    """The identity a file was stamped with, or None when it has no (readable) sidecar."""
    try:
        doc = json.loads(MapFolder.identity_file(Path(path)).read_text(encoding="utf-8"))
        return str(doc["map_identity"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def stamp_identity(path: Path, identity: str | None) -> str:
    """Record that ``path`` (a keepout mask YAML, a home pose) was made for ``identity`` (None: no kept map)."""
    path = Path(path)
    if not path.exists():
        raise StoreError("cannot stamp a map identity on a file that does not exist", path=path)
    if identity is None:
        raise StoreError("no kept map yet, so no identity to stamp: install the first map first", path=path)
    doc = {"map_identity": identity, "file": path.name, "stamped": utc_now().strftime("%Y-%m-%dT%H:%M:%SZ")}
    sidecar = MapFolder.identity_file(path)
    atomic_write_text(sidecar, json.dumps(doc, indent=2) + "\n")
    with contextlib.suppress(OSError):
        owner = path.stat()
        if os.geteuid() == 0 and sidecar.stat().st_uid != owner.st_uid:
            os.chown(sidecar, owner.st_uid, owner.st_gid)
    return identity


def check_identity(path: Path, kept: str | None) -> str:
    """Refuse (IdentityMismatch) a mask / home pose not made for the kept map ``kept``; return it."""
    path = Path(path)
    if kept is None:
        raise StoreError("no kept map, so nothing to check this file against", path=path)
    mine = identity_of(path)
    if mine is None:
        raise IdentityMismatch(
            f"no map identity ({MapFolder.identity_file(path).name} is missing or unreadable): it may have been "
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


def stale_identity_files(folder: MapFolder, kept: str | None) -> list[Path]:
    """The keepout mask and home pose when they exist and do not carry the kept identity."""
    return [p for p in (folder.keepout_mask, folder.home_pose_path) if p.exists() and identity_of(p) != kept]
