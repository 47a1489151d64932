"""The save guards: each a small named function that refuses one kind of bad save, all in :data:`GUARDS`.

Every save goes through them, the first map included (:class:`~mapkeeper.store.txn.SaveTransaction`
runs :func:`first_refusal` before anything is kept). A guard takes the :class:`StagedSave` and returns
a :class:`Refusal` (reason + detail: the staged files go to quarantine with that reason) or None. To add
a guard, write one such function and put it into :data:`GUARDS`, where the order is the order in which
a save's faults are reported.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

from mapkeeper.errors import MapkeeperError
from mapkeeper.store._fs import free_bytes
from mapkeeper.store.images import finish_live_image, normalize_image_key
from mapkeeper.store.version import Version

if TYPE_CHECKING:
    from mapkeeper.schema.models import GrowthGuard

__all__ = [
    "GROWTH_GUARDED",
    "GUARDS",
    "MIN_FREE_BYTES",
    "Guard",
    "Refusal",
    "StagedSave",
    "disk_not_full",
    "first_refusal",
    "graph_did_not_shrink",
    "graph_from_this_save",
    "graph_growth_explained",
    "graph_not_empty",
    "graph_pair_written",
    "image_loads",
]

MIN_FREE_BYTES = 1 << 20
"""Below this much free space the staged files may have been cut short by a full disk: refuse them."""
GROWTH_GUARDED: frozenset[str] = frozenset({"after a drive", "periodic"})
"""The saves whose graph growth is weighed against the motion (a remap or restore may change size freely)."""


class Refusal(Exception):
    """Why a save must not be kept: ``reason`` (a short label, REASON.txt's first word) and ``detail``."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        self.detail = detail
        super().__init__(detail)


@dataclass(frozen=True)
class StagedSave:
    """One save as the guards see it: the staged files and what they are weighed against."""

    folder: Path
    why: str
    created_ns: int
    """mtime of the staging folder: a staged file older than it was not written by this save."""
    graph: tuple[Path, Path]
    """The staged ``<kept>.posegraph`` and ``<kept>.data``."""
    image_yaml: Path
    """The staged ``<live>.yaml`` (map_saver's output)."""
    kept: Version | None
    """The kept version now (None before the first map)."""
    kept_name: str
    policy: GrowthGuard
    driven_m: float
    turned_rad: float
    live_formats: tuple[str, ...] = ("pgm",)
    """``maps.live_formats``: the formats the live image is kept in."""

    @cached_property
    def image(self) -> Path:
        """The staged image the YAML names (its ``image:`` made a bare name); MapFileError when it cannot."""
        return normalize_image_key(self.image_yaml, self.folder)

    @cached_property
    def live(self) -> tuple[dict[str, Path], list[str]]:
        """The finished live image (:func:`~mapkeeper.store.images.finish_live_image`): files and notes."""
        return finish_live_image(self.image_yaml, self.image, self.live_formats)

    def graph_bytes(self) -> int:
        """Size of the staged graph pair."""
        return sum(p.stat().st_size for p in self.graph)


Guard = Callable[[StagedSave], Refusal | None]


def graph_pair_written(s: StagedSave) -> Refusal | None:
    """Both files of the pair exist: slam_toolbox answers success but writes nothing in localization mode."""
    missing = [p.name for p in s.graph if not p.exists()]
    if len(missing) == 2:
        return Refusal(
            "nothing written",
            f"serialize_map wrote neither {s.graph[0].name} nor {s.graph[1].name} (slam_toolbox "
            "answers success but writes nothing in localization mode)",
        )
    if missing:
        return Refusal(
            "half a pair",
            f"only {', '.join(p.name for p in s.graph if p.exists())} was written; "
            f"{missing[0]} is missing and the pair belongs together from one save",
        )
    return None


def graph_not_empty(s: StagedSave) -> Refusal | None:
    """No file of the pair is empty."""
    for p in s.graph:
        if p.stat().st_size == 0:
            return Refusal("nothing written", f"{p.name} is empty (serialize_map answered but wrote nothing)")
    return None


def graph_from_this_save(s: StagedSave) -> Refusal | None:
    """Both files were written by this save: newer than the staging folder and linked from nowhere else."""
    for p in s.graph:
        st = p.stat()
        if st.st_nlink != 1 or st.st_mtime_ns < s.created_ns:
            return Refusal(
                "not from this save",
                f"{p.name} was not written by this save (older than the staging folder or linked from elsewhere)",
            )
    return None


def disk_not_full(s: StagedSave) -> Refusal | None:
    """Enough free space that the staged files cannot have been cut short by a full disk."""
    avail = free_bytes(s.folder)
    if avail < MIN_FREE_BYTES:
        return Refusal(
            "disk full",
            f"only {avail} bytes are free on the maps filesystem: the staged files "
            "may have been cut short by a full disk",
        )
    return None


def image_loads(s: StagedSave) -> Refusal | None:
    """map_saver wrote the image; in the live formats, with map_saver's traps fixed (issue 10.8), it loads as
    Nav2 loads it and keeps every unknown cell unknown (a first map may be its pose graph only)."""
    if not s.image_yaml.is_file():
        if s.why == "first map":
            return None  # a first map kept as its pose graph only (install_live_map.sh copied just that)
        return Refusal("no image", f"save_map wrote no {s.image_yaml.name} (no /map received yet?)")
    try:
        _ = s.live  # fixed as navigation must load it, then loaded as Nav2 does (unknown cells stay unknown)
    except MapkeeperError as exc:
        return Refusal("image does not load", str(exc))
    return None


def graph_did_not_shrink(s: StagedSave) -> Refusal | None:
    """A drive's save is not much smaller than the kept graph (a failed load silently starts a scratch map)."""
    if s.kept is None or s.why not in GROWTH_GUARDED:
        return None
    old, new, g = s.kept.graph_bytes(s.kept_name), s.graph_bytes(), s.policy
    if old and new < g.min_ratio * old:
        return Refusal(
            "graph shrank",
            f"the graph shrank from {old} to {new} bytes, below {g.min_ratio:g} of the kept one (a failed load "
            "silently starts a scratch map)",
        )
    return None


def graph_growth_explained(s: StagedSave) -> Refusal | None:
    """The graph grew no more than the motion since the last save explains (phantom nodes on a stand)."""
    if s.kept is None or s.why not in GROWTH_GUARDED:
        return None
    old, new, g = s.kept.graph_bytes(s.kept_name), s.graph_bytes(), s.policy
    allowed = g.slack_bytes + g.bytes_per_metre * s.driven_m + g.bytes_per_radian * s.turned_rad
    if new - old > allowed:
        return Refusal(
            "graph grew too much",
            f"the graph grew by {new - old} bytes ({old} -> {new}), but {s.driven_m:.2f} m driven and "
            f"{s.turned_rad:.2f} rad turned explain at most {int(allowed)} (phantom nodes: wheels turning on a "
            "stand or charger, 4.0 -> 8.5 MB in ten seconds on 2026-10-06)",
        )
    return None


GUARDS: tuple[Guard, ...] = (
    graph_pair_written,
    graph_not_empty,
    graph_from_this_save,
    disk_not_full,
    image_loads,
    graph_did_not_shrink,
    graph_growth_explained,
)
"""Every save guard, in the order a save's faults are reported. Add a new guard here, once."""


def first_refusal(s: StagedSave, guards: Sequence[Guard] | None = None) -> Refusal | None:
    """The first guard's refusal of ``s`` (``guards`` default: :data:`GUARDS`), or None when all let it pass."""
    for guard in GUARDS if guards is None else guards:
        refusal = guard(s)
        if refusal is not None:
            return refusal
    return None
