"""What the report says, as plain data: read from a map store through its public read API, never written.

:func:`collect` reads a :class:`~mapkeeper.store.MapStore` (a robot's maps folder, or a backup bundle
unpacked by :func:`~mapkeeper.store.unpack_for_reading`) into a :class:`Report`: every version newest
first with its sizes, growth and verification, the quarantine beside the versions it would have
replaced, the pieces made for another map identity, and the store's own state. ``--json`` prints
:meth:`Report.to_json`; the HTML page draws the same record (plus the pictures, :mod:`.pictures`).
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from mapkeeper.mapfolder import HISTORY
from mapkeeper.store import BundleIndex, MapStore, Problem, Version
from mapkeeper.store.guards import GROWTH_GUARDED

__all__ = [
    "FORMAT",
    "Piece",
    "QuarantineEntry",
    "Report",
    "StoreState",
    "VersionEntry",
    "collect",
]

FORMAT = "mapkeeper-map-report/1"


@dataclass(frozen=True)
class Piece:
    """A file made for one map identity: the keepout mask, the home pose or the last pose."""

    kind: str
    """``keepout``, ``home`` or ``last``."""
    name: str
    identity: str | None
    """The identity it was made for (its ``.mapid`` sidecar, or ``map_identity`` inside a pose file)."""
    stale: bool
    """True when the store says it was not made for the kept map (``MapStore.stale_identity_files``)."""
    pose: tuple[float, float, float] | None = None

    def fits(self, identity: str, kept: bool) -> bool:
        """Drawn on a version of ``identity``: made for it, or (no identity recorded) on the kept one only."""
        return self.identity == identity if self.identity is not None else kept


@dataclass(frozen=True)
class VersionEntry:
    """One version of the history as the report shows it."""

    stamp: str
    seq: int
    created: str
    why: str
    kept: bool
    identity: str
    previous: str | None
    restored_from: str | None
    note: str
    posegraph_bytes: int
    data_bytes: int
    image_bytes: int
    graph_bytes: int
    growth_vs: str | None
    """The version the growth is measured against: the one kept before it, else the next older one."""
    growth_bytes: int | None
    driven_m: float
    turned_rad: float
    allowed_bytes: int | None
    """The growth the save guard allowed for this motion (saves after drives and periodic ones only)."""
    new_identity: bool
    """Its identity differs from the version it followed (a remap, or a restore of another map)."""
    problems: list[str]
    image: str | None
    """The live image's YAML of the version (file name), None when it has none."""
    path: Path = field(compare=False)

    @property
    def verified(self) -> bool:
        """True when every file matched its manifest."""
        return not self.problems

    @property
    def growth_per_m(self) -> float | None:
        """Bytes of graph growth per metre driven, when it drove."""
        if self.growth_bytes is None or self.driven_m <= 0:
            return None
        return self.growth_bytes / self.driven_m


@dataclass(frozen=True)
class QuarantineEntry:
    """A refused (or interrupted) save beside the kept version it would have replaced."""

    stamp: str
    reason: str
    detail: str
    refused: str
    why: str | None
    driven_m: float | None
    turned_rad: float | None
    posegraph_bytes: int | None
    data_bytes: int | None
    would_replace: str | None
    """The stamp kept when it was refused (None: nothing kept then, or not recorded by an older mapkeeper)."""
    would_replace_in_history: bool
    growth_bytes: int | None
    image: str | None
    path: Path = field(compare=False)

    @property
    def graph_bytes(self) -> int | None:
        """The staged pair's size, when both files were written."""
        if self.posegraph_bytes is None or self.data_bytes is None:
            return None
        return self.posegraph_bytes + self.data_bytes


@dataclass(frozen=True)
class StoreState:
    """The store's own state: where the data came from, its verification, free disk, the lock."""

    robot: str
    source: str
    """``store`` (a maps folder) or ``bundle`` (a backup bundle, read without restoring it)."""
    root: str
    generated: str
    kept: str | None
    identity: str | None
    verify_ok: bool
    verify_problems: list[str]
    verify_how: str
    free_bytes: int | None
    total_bytes: int | None
    lock_holder: str | None
    lock_note: str
    supervisor: str | None
    """The supervisor that holds the maps folder for its life (pid, user, command, since), None when none runs."""
    bundle: dict[str, Any] | None
    legacy_files: list[str]


@dataclass(frozen=True)
class Report:
    """Everything the page shows, in the order it shows it."""

    state: StoreState
    versions: list[VersionEntry]
    quarantine: list[QuarantineEntry]
    pieces: list[Piece]
    kept_name: str
    live_name: str
    guard: dict[str, float]

    @property
    def stale(self) -> list[Piece]:
        """The keepout mask / home pose made for another map identity."""
        return [p for p in self.pieces if p.stale]

    def version(self, stamp: str | None) -> VersionEntry | None:
        """The entry of ``stamp``, if it is in history."""
        return next((v for v in self.versions if v.stamp == stamp), None)

    def to_json(self) -> dict[str, Any]:
        """The report as one JSON document (``maps report --json``): the page's data, without the pictures."""
        versions = []
        for v in self.versions:
            d = asdict(v)
            d.pop("path")
            d["verified"] = v.verified
            d["growth_per_m"] = v.growth_per_m
            versions.append(d)
        quarantine = []
        for q in self.quarantine:
            d = asdict(q)
            d.pop("path")
            d["graph_bytes"] = q.graph_bytes
            quarantine.append(d)
        return {
            "format": FORMAT,
            "state": asdict(self.state),
            "names": {"kept": self.kept_name, "live": self.live_name},
            "growth_guard": self.guard,
            "versions": versions,
            "quarantine": quarantine,
            "pieces": [asdict(p) for p in self.pieces],
            "stale": [p.name for p in self.stale],
        }


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def _pose_file(path: Path) -> tuple[tuple[float, float, float] | None, str | None]:
    """The pose in a home/last pose file and the identity embedded in it (the supervisor's ``map_identity``)."""
    from mapkeeper.components.posememory import read_pose_file

    p = read_pose_file(path)
    embedded: str | None = None
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        if isinstance(doc, dict) and doc.get("map_identity"):
            embedded = str(doc["map_identity"])
    except (OSError, ValueError):
        pass
    return ((p.x, p.y, p.yaw) if p is not None else None), embedded


def _pieces(store: MapStore) -> list[Piece]:
    """The keepout mask, home pose and last pose that exist, with the identity each was made for."""
    folder = store.folder
    stale = set(store.stale_identity_files())
    kept = store.identity()
    out: list[Piece] = []
    if folder.keepout_mask.is_file():
        mask = folder.keepout_mask
        out.append(Piece("keepout", mask.name, store.identity_of(mask), mask in stale))
    for kind, path in (("home", folder.home_pose_path), ("last", folder.last_pose_path)):
        if not path.is_file():
            continue
        pose, embedded = _pose_file(path)
        ident = embedded or store.identity_of(path)
        is_stale = path in stale or (kind == "last" and ident is not None and kept is not None and ident != kept)
        out.append(Piece(kind, path.name, ident, is_stale, pose))
    return out


def _problems_by_version(problems: list[Problem]) -> dict[str, list[str]]:
    """``history/<stamp>/...`` problems grouped by stamp; the rest under ``""`` (the kept links)."""
    out: dict[str, list[str]] = {}
    for p in problems:
        parts = p.where.split("/")
        key = parts[1] if len(parts) > 1 and parts[0] == HISTORY else ""
        out.setdefault(key, []).append(p.format())
    return out


def _allowed(store: MapStore, v: Version) -> int | None:
    if v.why not in GROWTH_GUARDED:
        return None
    g = store.guard
    return int(g.slack_bytes + g.bytes_per_metre * v.driven_m + g.bytes_per_radian * v.turned_rad)


def _versions(store: MapStore, problems: dict[str, list[str]]) -> list[VersionEntry]:
    versions = store.versions()
    by_stamp = {v.stamp: v for v in versions}
    posegraph, data = store.graph_names
    live_yaml = store.folder.live_yaml_name
    out: list[VersionEntry] = []
    for i, v in enumerate(versions):
        base = by_stamp.get(v.previous or "") or (versions[i + 1] if i + 1 < len(versions) else None)
        graph = v.graph_bytes(store.kept)
        image = sum(e.size for n, e in v.files.items() if n.startswith(f"{store.live}."))
        out.append(
            VersionEntry(
                stamp=v.stamp,
                seq=v.seq,
                created=v.created,
                why=v.why,
                kept=v.kept,
                identity=v.identity,
                previous=v.previous,
                restored_from=v.restored_from,
                note=v.note,
                posegraph_bytes=v.files[posegraph].size if posegraph in v.files else 0,
                data_bytes=v.files[data].size if data in v.files else 0,
                image_bytes=image,
                graph_bytes=graph,
                growth_vs=base.stamp if base else None,
                growth_bytes=graph - base.graph_bytes(store.kept) if base else None,
                driven_m=v.driven_m,
                turned_rad=v.turned_rad,
                allowed_bytes=_allowed(store, v),
                new_identity=base is None or base.identity != v.identity,
                problems=problems.get(v.stamp, []),
                image=live_yaml if live_yaml in v.files else None,
                path=v.path,
            )
        )
    return out


def _quarantine(store: MapStore, versions: list[VersionEntry]) -> list[QuarantineEntry]:
    known = {v.stamp: v for v in versions}
    posegraph, data = store.graph_names
    live_yaml = store.folder.live_yaml_name
    out: list[QuarantineEntry] = []
    for q in store.quarantined():
        staged = q.files.get(posegraph, 0) + q.files.get(data, 0) if posegraph in q.files else None
        base = known.get(q.kept or "")
        out.append(
            QuarantineEntry(
                stamp=q.stamp,
                reason=q.reason,
                detail=q.detail,
                refused=q.refused,
                why=q.why,
                driven_m=q.driven_m,
                turned_rad=q.turned_rad,
                posegraph_bytes=q.files.get(posegraph),
                data_bytes=q.files.get(data),
                would_replace=q.kept,
                would_replace_in_history=base is not None,
                growth_bytes=staged - base.graph_bytes if staged is not None and base is not None else None,
                image=live_yaml if live_yaml in q.files else None,
                path=q.path,
            )
        )
    return out


def _lock(store: MapStore) -> tuple[str | None, str]:
    holder = store.lock_holder()
    if holder is not None:
        return holder.describe(), "held now"
    if store.is_locked():
        return "another process (it recorded no name)", "held now"
    return None, "free: no writer holds the store now"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


def _supervisor(store: MapStore) -> str | None:
    """The supervisor holding the maps folder, as it recorded itself, when that process still runs.

    Read only: the record is cleared at a clean stop, and a killed supervisor's record names a pid that
    is gone. Probing the lock itself would take it for an instant, and a supervisor starting then
    would exit, so the report never does.
    """
    holder = store.supervisor_holder()
    return holder.describe() if holder is not None and _alive(holder.pid) else None


def _where(
    store: MapStore, bundle: BundleIndex | None, verified: list[Problem] | None
) -> tuple[list[Problem], dict[str, Any]]:
    """The verification and the state fields that depend on where the data comes from (folder or bundle)."""
    if bundle is None:
        usage = shutil.disk_usage(store.root)
        holder, lock_note = _lock(store)
        return store.verify() if verified is None else verified, {
            "source": "store",
            "root": str(store.root),
            "verify_how": "every version against its manifest and the kept links (mapkeeper maps verify)",
            "free_bytes": usage.free,
            "total_bytes": usage.total,
            "lock_holder": holder,
            "lock_note": lock_note,
            "supervisor": _supervisor(store),
            "bundle": None,
            "legacy_files": [p.name for p in store.legacy_files()],
        }
    # unpack_for_reading refused the bundle otherwise: every checksum in it matched
    return [], {
        "source": "bundle",
        "root": str(bundle.path),
        "verify_how": "every checksum in the bundle, as `mapkeeper maps import` checks it before restoring",
        "free_bytes": None,
        "total_bytes": None,
        "lock_holder": None,
        "lock_note": "not known: read from a backup bundle (the robot's lock is not in it)",
        "supervisor": None,
        "bundle": {
            "path": str(bundle.path),
            "created": bundle.created,
            "source": bundle.source,
            "kept": bundle.kept,
            "identity": bundle.identity,
            "spec_hash": bundle.spec_hash,
            "extras": bundle.extras,
        },
        "legacy_files": [],
    }


def collect(
    store: MapStore, *, robot: str, bundle: BundleIndex | None = None, verified: list[Problem] | None = None
) -> Report:
    """Read ``store`` into a :class:`Report` (``bundle``: the store is a checked bundle unpacked in a temp folder).

    ``verified``: the result of ``store.verify()`` when the caller ran it already (beside the pictures).
    """
    problems, where = _where(store, bundle, verified)
    versions = _versions(store, _problems_by_version(problems))
    kept = next((v for v in versions if v.kept), None)
    state = StoreState(
        robot=robot,
        generated=_utc_now(),
        kept=kept.stamp if kept else None,
        identity=kept.identity if kept else None,
        verify_ok=not problems,
        verify_problems=[p.format() for p in problems],
        **where,
    )
    g = store.guard
    return Report(
        state=state,
        versions=versions,
        quarantine=_quarantine(store, versions),
        pieces=_pieces(store),
        kept_name=store.kept,
        live_name=store.live,
        guard={
            "min_ratio": g.min_ratio,
            "bytes_per_metre": g.bytes_per_metre,
            "bytes_per_radian": g.bytes_per_radian,
            "slack_bytes": g.slack_bytes,
        },
    )
