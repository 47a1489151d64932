"""The quarantine's records: why a save was set aside, and which kept version it would have replaced.

A refused or interrupted save sits in ``history/quarantine/<stamp>/`` with its files and a ``REASON.txt``.
The first line is ``<reason>: <detail>`` (the guard's short label, then its explanation); the lines after
it record the save's context as ``key: value``, so a reader (``mapkeeper maps report``) can put the
refused save side by side with the version it would have replaced without guessing from clocks::

    graph grew too much: the graph grew by 4500000 bytes (4000000 -> 8500000), but 0.00 m driven ...
    kept: 20261006_153709
    why: after a drive
    driven_m: 0.0
    turned_rad: 48.0

Folders quarantined by an older mapkeeper have the first line only; an interrupted version also
carries its manifest, whose ``previous`` names the version kept when it was made. Read-only except
:func:`write_reason`, which the store's writer calls.
"""

from __future__ import annotations

import contextlib
import datetime
from dataclasses import dataclass
from pathlib import Path

from mapkeeper.errors import StoreError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.mapfolder import MapFolder
from mapkeeper.store.version import MANIFEST, read_manifest

__all__ = ["REASON", "Quarantined", "read_quarantine", "write_reason"]

REASON = "REASON.txt"


@dataclass(frozen=True)
class Quarantined:
    """One set-aside save: its folder, why it was refused, when, and what it was weighed against."""

    stamp: str
    path: Path
    reason: str
    detail: str
    refused: str
    """When it was set aside (UTC, ``YYYY-mm-ddTHH:MM:SSZ``; the folder's modification time)."""
    kept: str | None
    """The stamp of the version kept when the save was refused (None: none kept, or not recorded)."""
    why: str | None
    driven_m: float | None
    turned_rad: float | None
    files: dict[str, int]
    """The set-aside files (name -> bytes), REASON.txt and a manifest left out."""


def _one_line(text: str) -> str:
    return " ".join(text.split())


def write_reason(
    dest: Path,
    reason: str,
    detail: str,
    *,
    kept: str | None,
    why: str | None = None,
    driven_m: float | None = None,
    turned_rad: float | None = None,
) -> None:
    """Write ``dest/REASON.txt``: ``reason: detail`` and the save's context (see the module docstring)."""
    lines = [f"{_one_line(reason)}: {_one_line(detail)}"]
    context: dict[str, object | None] = {"kept": kept, "why": why, "driven_m": driven_m, "turned_rad": turned_rad}
    lines += [f"{k}: {_one_line(str(v))}" for k, v in context.items() if v is not None]
    atomic_write_text(dest / REASON, "\n".join(lines) + "\n")


def _float(value: str | None) -> float | None:
    if value is None:
        return None
    try:
        return float(value)
    except ValueError:
        return None


def _read_one(d: Path) -> Quarantined:
    try:
        text = (d / REASON).read_text(encoding="utf-8", errors="replace")
    except OSError:
        text = ""
    first, *rest = text.splitlines() or [""]
    reason, sep, detail = first.partition(": ")
    if not sep:
        reason, detail = (first or "unknown"), ""
    ctx = {k.strip(): v.strip() for k, sep2, v in (ln.partition(":") for ln in rest) if sep2}
    kept, why = ctx.get("kept"), ctx.get("why")
    driven, turned = _float(ctx.get("driven_m")), _float(ctx.get("turned_rad"))
    if (d / MANIFEST).is_file():  # an interrupted version: its manifest says what it followed
        with contextlib.suppress(StoreError):
            v = read_manifest(d)
            kept, why = kept or v.previous, why or v.why
            driven = v.driven_m if driven is None else driven
            turned = v.turned_rad if turned is None else turned
    files: dict[str, int] = {}
    for p in sorted(d.iterdir()):
        if p.name not in (REASON, MANIFEST) and p.is_file() and not p.is_symlink():
            files[p.name] = p.stat().st_size
    mtime = datetime.datetime.fromtimestamp(d.stat().st_mtime, datetime.timezone.utc)
    return Quarantined(
        stamp=d.name,
        path=d,
        reason=reason,
        detail=detail,
        refused=mtime.strftime("%Y-%m-%dT%H:%M:%SZ"),
        kept=kept,
        why=why,
        driven_m=driven,
        turned_rad=turned,
        files=files,
    )


def read_quarantine(folder: MapFolder) -> list[Quarantined]:
    """Every folder of ``history/quarantine/``, newest first (by modification time, as rotation orders them)."""
    q = folder.quarantine_dir
    if not q.is_dir():
        return []
    found: list[tuple[int, Quarantined]] = []
    for d in q.iterdir():
        if d.name.startswith(".") or not d.is_dir() or d.is_symlink():
            continue
        with contextlib.suppress(OSError):  # rotated away while we read
            found.append((d.stat().st_mtime_ns, _read_one(d)))
    return [entry for _, entry in sorted(found, key=lambda t: (t[0], t[1].stamp), reverse=True)]
