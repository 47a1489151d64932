"""Test kit for bundles: a real exported bundle, and the same bundle with members edited, added or dropped.

Tests of hostile bundles start from a bundle `maps export` really wrote and change exactly the member
the issue names, so every other check of the import still passes and only the one under test can fail.
"""

from __future__ import annotations

import io
import json
import tarfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mapkeeper.store import MapStore, export_store
from tests.store.storekit import ORIGINAL, make_store, save, write_first_map

__all__ = ["Exported", "Snapshot", "edit_json", "exported", "rewrite", "snapshot_tree"]

Edit = Callable[[str, bytes], bytes | None]


@dataclass(frozen=True)
class Exported:
    """A store with two versions, its bundle, and the bundle's kept stamp."""

    store: MapStore
    bundle: Path
    kept: str


def exported(tmp_path: Path) -> Exported:
    """A first map plus one save in ``tmp_path/src``, exported to ``tmp_path/src.tar``."""
    src = tmp_path / "src"
    src.mkdir()
    write_first_map(src)
    s = make_store(src)
    assert s.install_first(ORIGINAL)
    save(s, graph=41_000, seed=1)
    r = export_store(s, tmp_path / "src.tar")
    assert r.kept is not None
    return Exported(s, r.path, r.kept)


def rewrite(src: Path, dest: Path, edit: Edit, *, add: dict[str, bytes] | None = None) -> Path:
    """Copy tar ``src`` to ``dest``; ``edit(name, data)`` returns a member's new bytes (None drops it).

    Folders and hard links are copied as they are; ``add`` appends new regular members.
    """
    with tarfile.open(src) as tin, tarfile.open(dest, "w", format=tarfile.PAX_FORMAT) as tout:
        for m in tin.getmembers():
            if not m.isfile():
                tout.addfile(m)
                continue
            fh = tin.extractfile(m)
            assert fh is not None
            data = edit(m.name, fh.read())
            if data is None:
                continue
            info = tarfile.TarInfo(m.name)
            info.size, info.mode, info.mtime = len(data), m.mode, m.mtime
            tout.addfile(info, io.BytesIO(data))
        for name, data in (add or {}).items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tout.addfile(info, io.BytesIO(data))
    return dest


def edit_json(member: str, change: Callable[[Any], Any]) -> Edit:
    """An edit that parses ``member`` as JSON, applies ``change`` (returning the new document) and dumps it."""

    def edit(name: str, data: bytes) -> bytes | None:
        if name != member:
            return data
        return json.dumps(change(json.loads(data))).encode("utf-8")

    return edit


Snapshot = dict[str, tuple[int, int, int, int, int, str]]


def snapshot_tree(*roots: Path) -> Snapshot:
    """Every path under ``roots`` with its mode, owner, group, link count, size and link target.

    Compared before and after a refused import: nothing at all may change (mtime is left out on purpose
    for folders only, whose atime/mtime a read may not touch but a refused staging folder does).
    """
    snap: Snapshot = {}
    for root in roots:
        paths = [root, *root.rglob("*")] if root.is_dir() else [root]
        for p in paths:
            st = p.lstat()
            target = str(p.readlink()) if p.is_symlink() else ""
            size = 0 if p.is_dir() and not p.is_symlink() else st.st_size
            snap[str(p)] = (st.st_mode, st.st_uid, st.st_gid, st.st_nlink if not p.is_dir() else 0, size, target)
    return snap
