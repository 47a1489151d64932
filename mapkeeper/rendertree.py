"""The rendered files on disk: write a tree whole or not at all, and compare a deployed tree with a render.

:mod:`mapkeeper.render` makes ``{relative path: text}`` without any I/O; this module is the next arrow of
the flow (DESIGN.md): :func:`write_tree` checks every target path first (:func:`check_tree`) and then
writes each file atomically, :func:`diff_tree` reports drift against a folder of deployed files.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mapkeeper.errors import RenderError
from mapkeeper.fsutil import atomic_write_text, fsync_dir

__all__ = ["MANIFEST", "ChangedFile", "Drift", "check_tree", "diff_tree", "file_mode", "manifest", "write_tree"]

MANIFEST = "MANIFEST.json"
_EXECUTABLE = 0o755
_REGULAR = 0o644


def manifest(files: Mapping[str, str]) -> str:
    """MANIFEST.json: relative path -> sha256 of each rendered file (sorted, one trailing newline)."""
    digests = {p: hashlib.sha256(t.encode("utf-8")).hexdigest() for p, t in sorted(files.items()) if p != MANIFEST}
    return json.dumps(digests, indent=2, sort_keys=True) + "\n"


def file_mode(path: str) -> int:
    """Scripts are executable; everything else is a plain file."""
    return _EXECUTABLE if path.startswith("scripts/") else _REGULAR


_TEMP_EXTRA = len(".") + len(".") + 8 + len(".tmp")
"""What atomic_write_text's temporary sibling adds to a file name (``.<name>.<8 random>.tmp``, fsutil)."""


def _limits(path: Path) -> tuple[int, int, bool, bool]:
    """``(NAME_MAX, PATH_MAX, read-only, writable)`` where ``path`` (an existing folder) lives."""
    try:
        name_max, path_max = os.pathconf(path, "PC_NAME_MAX"), os.pathconf(path, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    try:
        read_only = bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        read_only = False
    return name_max, path_max, read_only, os.access(path, os.W_OK | os.X_OK)


def _nearest_existing(path: Path) -> Path:
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def check_tree(files: Mapping[str, str], out: Path) -> None:
    """Refuse (RenderError naming every problem) a tree that could not be written whole; writes nothing.

    Checked for every file before the first is written (issue 14.8: a 300-character unit name once left 8 of
    12 files and MANIFEST.json behind): a path outside ``out``; a file or folder name over the filesystem's
    NAME_MAX (with the temporary name the atomic write uses) or a path over PATH_MAX; a folder where a file
    goes, a file where a folder goes; a read-only filesystem or a folder this user may not write.
    """
    out = Path(out).absolute()
    problems: dict[str, None] = {}  # one line per cause, in file order: a read-only folder is said once
    for rel in sorted(files):
        if rel.startswith("/") or ".." in Path(rel).parts:
            raise RenderError(f"refusing to write outside the output folder: {rel}")
        target = out / rel
        anchor = _nearest_existing(target.parent)
        name_max, path_max, read_only, writable = _limits(anchor if anchor.is_dir() else anchor.parent)
        longest = max(len(p.encode()) for p in target.relative_to(anchor).parts)
        temp_name = len(target.name.encode()) + _TEMP_EXTRA
        if max(longest, temp_name) > name_max:
            problems[f"{rel}: a name is longer than the {name_max} bytes the filesystem allows"] = None
        elif len(str(target).encode()) + _TEMP_EXTRA >= path_max:
            problems[f"{rel}: {len(str(target).encode())} bytes of path, over PATH_MAX ({path_max})"] = None
        elif target.is_dir():
            problems[f"{rel}: {target} is a folder; render writes a file there"] = None
        elif not anchor.is_dir():
            problems[f"{anchor} is a file, not a folder"] = None
        elif read_only:
            problems[f"{anchor} is on a read-only filesystem"] = None
        elif not writable:
            problems[f"{anchor} is not writable for this user"] = None
    if problems:
        lines = list(problems)
        shown = lines[:4] + ([f"... and {len(lines) - 4} more"] if len(lines) > 4 else [])
        raise RenderError("cannot write the rendered files (nothing was written): " + "; ".join(shown), path=out)


def write_tree(files: Mapping[str, str], out: Path) -> list[Path]:
    """Write rendered ``files`` under ``out`` atomically (each file: temp + fsync + rename).

    :func:`check_tree` runs first, so a tree that cannot be written whole is not written at all.
    """
    out = Path(out)
    check_tree(files, out)
    written: list[Path] = []
    folders: dict[Path, None] = {}
    for rel in sorted(files):
        target = out / rel
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
            # each file is fsynced before its rename; each folder's entries are made durable once, below
            atomic_write_text(target, files[rel], mode=file_mode(rel), sync_dir=False)
        except OSError as exc:
            raise RenderError(f"cannot write {rel}: {exc.strerror or exc}", path=out) from None
        written.append(target)
        folders[target.parent] = None
    for folder in folders:
        fsync_dir(folder)
    return written


@dataclass(frozen=True)
class ChangedFile:
    """A file whose deployed text differs from the rendered one."""

    path: str
    diff: str
    hand_edited: bool


@dataclass(frozen=True)
class Drift:
    """What differs between rendered files and a folder of deployed ones."""

    changed: tuple[ChangedFile, ...]
    missing: tuple[str, ...]
    added: tuple[str, ...]

    @property
    def clean(self) -> bool:
        """True when the folder holds exactly what would be rendered."""
        return not (self.changed or self.missing or self.added)

    def to_json(self) -> dict[str, Any]:
        """One JSON-able document."""
        return {
            "drift": not self.clean,
            "changed": [{"path": c.path, "hand_edited": c.hand_edited, "diff": c.diff} for c in self.changed],
            "missing": list(self.missing),
            "added": list(self.added),
        }


def _deployed_manifest(folder: Path) -> dict[str, str]:
    try:
        data = json.loads((folder / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {str(k): str(v) for k, v in data.items()} if isinstance(data, dict) else {}


def diff_tree(files: Mapping[str, str], folder: Path) -> Drift:
    """Compare rendered ``files`` with ``folder``; hand edits are flagged against the folder's own MANIFEST.json."""
    import difflib

    deployed = _deployed_manifest(folder)
    changed: list[ChangedFile] = []
    missing: list[str] = []
    for rel in sorted(files):
        target = folder / rel
        try:
            mode = target.stat().st_mode
        except FileNotFoundError:
            missing.append(rel)
            continue
        if not stat.S_ISREG(mode):  # a folder, a FIFO (reading it would wait for ever), a device
            kind = "a directory" if stat.S_ISDIR(mode) else "not a regular file"
            note = f"{folder}/{rel}: is {kind}; render writes a file here\n"
            changed.append(ChangedFile(rel, note, rel in deployed))
            continue
        current = target.read_bytes()
        want = files[rel].encode("utf-8")
        if current == want:
            continue
        digest = hashlib.sha256(current).hexdigest()
        hand_edited = rel != MANIFEST and rel in deployed and deployed[rel] != digest
        text = current.decode("utf-8", errors="replace")
        diff = "".join(
            difflib.unified_diff(
                text.splitlines(keepends=True),
                files[rel].splitlines(keepends=True),
                fromfile=f"{folder}/{rel}",
                tofile=f"rendered/{rel}",
            )
        )
        changed.append(ChangedFile(rel, diff, hand_edited))
    added = sorted(p for p in deployed if p not in files and (folder / p).exists())
    return Drift(tuple(changed), tuple(missing), tuple(added))
