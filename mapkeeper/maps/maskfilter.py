"""A keepout mask as Nav2 humble's KeepoutFilter applies it to the global costmap, and the check of it.

Nav2 does not need a mask on the map's own cell lattice: it samples the mask at each costmap
cell's centre. What that means, cell by cell (navigation2 humble 1.1.20, nav2_costmap_2d):

* The global costmap takes the map's size, resolution and origin from the static layer
  (plugins/static_layer.cpp:191-208), so its cells are the map's cells.
* The mask's OccupancyGrid becomes a Costmap2D (plugins/costmap_filters/keepout_filter.cpp:146,
  src/costmap_2d.cpp:62-90): -1 is NO_INFORMATION, a value v is ``round(v * 254 / 100)``, so only
  100 gives LETHAL_OBSTACLE. Both resolutions are the message's float32
  (nav_msgs/msg/MapMetaData.msg:7, filled from the YAML's double in map_io.cpp:218); origins stay
  doubles. The yaw of either origin is not read (costmap_2d.cpp:71-72).
* ``KeepoutFilter::process`` (keepout_filter.cpp:236-270, mask and costmap in the same frame)
  visits the costmap cells ``i`` in ``[mg_min_x, mg_max_x)``, where ``mg_min_x`` is the costmap
  cell holding the centre of the mask's first cell and ``mg_max_x`` the one holding the point half
  a mask cell beyond its last cell (``worldToMapNoBounds``, costmap_2d.cpp:302-306, truncating
  toward zero), clipped to the update window. A mask coarser than the map therefore leaves the
  map cells under the near half of its first row and column unvisited: Nav2's own quirk, reported
  here as "skipped by KeepoutFilter's window".
* For each visited cell, its centre (``mapToWorld``: origin + (i + 0.5) * resolution,
  costmap_2d.cpp:281-285) is looked up in the mask with ``worldToMap`` (costmap_2d.cpp:287-299:
  refused below the mask's origin, else ``(unsigned)((wx - ox) / resolution)`` below the size)
  (keepout_filter.cpp:299-312). NO_INFORMATION is skipped; otherwise the cell takes the mask's
  cost when it is higher than the costmap's or the costmap's is NO_INFORMATION
  (keepout_filter.cpp:313-321): an allowed (0) mask cell turns an unknown map cell free.
* Once the static layer has published the map, the filters run over the whole map
  (src/layered_costmap.cpp:225-247: the plugins' window, then every filter over the same window);
  mapkeeper models that full window. Not modelled: a mask in another frame than the costmap (the
  TF branch, keepout_filter.cpp:203-228) and rolling (local) costmaps.

The arithmetic below is that C++ in float64, in the same order, one axis at a time (the lookup is
separable), so the sampled cells are Nav2's bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mapkeeper.maps.io import OccupancyMap
from mapkeeper.maps.stats import human

__all__ = [
    "LATTICE_TOLERANCE_CELLS",
    "OUTSIDE",
    "AppliedMask",
    "MaskCheck",
    "apply_mask",
    "check_applied",
    "lattice_differences",
]

OUTSIDE = -128  # a map cell the filter leaves alone: no mask cell is sampled for it
LATTICE_TOLERANCE_CELLS = 1e-3
KEEPOUT = 100  # the only mask value that becomes LETHAL_OBSTACLE


@dataclass(frozen=True, eq=False)
class _Axis:
    """One axis of the lookup: per map cell, the mask cell sampled (-1 for none)."""

    sampled: np.ndarray  # int64, len = map cells on this axis
    inside: np.ndarray  # bool: the cell's centre is inside the mask image (window or not)
    per_mask_cell: np.ndarray  # int64, len = mask cells: map cells sampling each mask cell
    overlap: np.ndarray  # bool, len = mask cells: the mask cell's extent overlaps the map's


def _axis(map_axis: tuple[int, float, float], mask_axis: tuple[int, float, float]) -> _Axis:
    """keepout_filter.cpp:249-312 along one axis (the update window is the whole map).

    Each argument is (cells, origin, resolution) of the map and of the mask on this axis.
    """
    n, origin, res = map_axis
    mask_n, mask_origin, mask_res = mask_axis
    res = float(np.float32(res))
    mask_res = float(np.float32(mask_res))
    half = 0.5 * mask_res
    lo = math.trunc((mask_origin + half - origin) / res)
    hi = math.trunc((mask_origin + float(mask_n) * mask_res + half - origin) / res)
    centre = origin + (np.arange(n, dtype=np.float64) + 0.5) * res
    q = (centre - mask_origin) / mask_res
    inside = (centre >= mask_origin) & (q < mask_n)
    cell = np.where(inside, np.floor(np.where(inside, q, 0.0)), -1.0).astype(np.int64)
    window = np.zeros(n, dtype=bool)
    window[max(0, lo) : max(0, min(n, hi))] = True
    sampled = np.where(window & inside, cell, -1)
    per_mask_cell = np.bincount(sampled[sampled >= 0], minlength=mask_n)[:mask_n]
    edges = mask_origin + np.arange(mask_n + 1, dtype=np.float64) * mask_res
    overlap = (edges[1:] > origin) & (edges[:-1] < origin + n * res)
    return _Axis(sampled, inside, per_mask_cell, overlap)


def _gather(data: np.ndarray, idx: np.ndarray, axis: int) -> np.ndarray:
    """``np.take(data, idx, axis)`` for a non-decreasing ``idx``, fast in the usual cases.

    Consecutive indices (the map's own lattice) are a slice; indices that step by 0 or 1 (a mask
    coarser than the map) are one ``np.repeat`` of a slice; anything else is ``np.take``.
    """
    first, last = int(idx[0]), int(idx[-1])
    part = data[first : last + 1] if axis == 0 else data[:, first : last + 1]
    if last - first == idx.size - 1:
        return part
    steps = np.diff(idx)
    if bool(np.all(steps <= 1)):
        return np.repeat(part, np.bincount(idx - first, minlength=last - first + 1), axis=axis)
    return np.take(data, idx, axis=axis)


@dataclass(frozen=True, eq=False)
class AppliedMask:
    """The mask value KeepoutFilter applies to each map cell (grid order, row 0 = bottom).

    ``values`` is read-only: for a mask on the map's own lattice it may be the mask's array itself.
    """

    values: np.ndarray  # int8 (map height, width): mask value -1..100, or OUTSIDE
    cols: _Axis
    rows: _Axis

    def keepout(self) -> np.ndarray:
        """Map cells made lethal (grid order)."""
        return np.asarray(self.values == KEEPOUT)

    def unconstrained(self) -> np.ndarray:
        """Map cells the mask says nothing about: outside it, skipped, or under unknown mask cells."""
        return np.asarray((self.values == OUTSIDE) | (self.values == -1))


def apply_mask(mask: OccupancyMap, m: OccupancyMap) -> AppliedMask:
    """Sample ``mask`` at every cell centre of ``m`` exactly as KeepoutFilter does (see the module)."""
    cols = _axis((m.width, m.origin[0], m.resolution), (mask.width, mask.origin[0], mask.resolution))
    rows = _axis((m.height, m.origin[1], m.resolution), (mask.height, mask.origin[1], mask.resolution))
    rc = np.flatnonzero(rows.sampled >= 0)  # a consecutive run: the window and the image are intervals
    cc = np.flatnonzero(cols.sampled >= 0)
    if rc.size == m.height and cc.size == m.width:  # the mask covers the whole map: no fill needed
        values = np.ascontiguousarray(_gather(_gather(mask.data, rows.sampled, 0), cols.sampled, 1))
    else:
        values = np.full(m.data.shape, OUTSIDE, dtype=np.int8)
        if rc.size and cc.size:
            part = _gather(_gather(mask.data, rows.sampled[rc], 0), cols.sampled[cc], 1)
            values[rc[0] : rc[-1] + 1, cc[0] : cc[-1] + 1] = part
    return AppliedMask(values, cols, rows)


# --- the check --------------------------------------------------------------------------------


def _box(cells: np.ndarray, m: OccupancyMap) -> dict[str, list[float]] | None:
    """Map-frame extent (x, y ranges of the cells' edges) of the true cells of a grid-order array."""
    if not cells.any():
        return None
    rows = np.flatnonzero(cells.any(axis=1))
    cols = np.flatnonzero(cells.any(axis=0))
    r = m.resolution
    x0, x1 = m.origin[0] + int(cols[0]) * r, m.origin[0] + (int(cols[-1]) + 1) * r
    y0, y1 = m.origin[1] + int(rows[0]) * r, m.origin[1] + (int(rows[-1]) + 1) * r
    return {"x": [round(x0, 6), round(x1, 6)], "y": [round(y0, 6), round(y1, 6)]}


def _where(box: dict[str, list[float]] | None) -> str:
    if box is None:
        return ""
    (x0, x1), (y0, y1) = box["x"], box["y"]
    return f" at x {human(x0, 3)}..{human(x1, 3)} m, y {human(y0, 3)}..{human(y1, 3)} m"


@dataclass
class MaskCheck:
    """What KeepoutFilter makes of a mask on a map: problems (exit 1), warnings, facts, a JSON document."""

    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    lattice: list[str] = field(default_factory=list)  # how the lattice differs, for callers that require it
    facts: list[str] = field(default_factory=list)
    doc: dict[str, Any] = field(default_factory=dict)


def _unsampled(applied: AppliedMask) -> np.ndarray | None:
    """Mask cells (grid order) whose extent overlaps the map but that no map cell samples; None if none."""
    rows_unused = (applied.rows.per_mask_cell == 0) & applied.rows.overlap
    cols_unused = (applied.cols.per_mask_cell == 0) & applied.cols.overlap
    if not rows_unused.any() and not cols_unused.any():
        return None
    over = applied.rows.overlap[:, None] & applied.cols.overlap[None, :]
    return np.asarray(over & (rows_unused[:, None] | cols_unused[None, :]))


def _coverage(applied: AppliedMask) -> tuple[str, dict[str, int]]:
    """(sentence, {map cells per mask cell: number of mask cells}) for the sampled mask cells."""
    cx, cy = applied.cols.per_mask_cell, applied.rows.per_mask_cell
    hist: dict[int, int] = {}
    xs, xn = np.unique(cx[cx > 0], return_counts=True)
    ys, yn = np.unique(cy[cy > 0], return_counts=True)
    for a, na in zip(xs.tolist(), xn.tolist(), strict=True):
        for b, nb in zip(ys.tolist(), yn.tolist(), strict=True):
            hist[a * b] = hist.get(a * b, 0) + na * nb
    if not hist:
        return "no map cell centre falls inside the mask", {}
    common_x, common_y = int(xs[np.argmax(xn)]), int(ys[np.argmax(yn)])
    if len(hist) == 1:
        text = f"each mask cell covers {common_x} x {common_y} map cells"
    else:
        text = (
            f"a mask cell covers {min(hist)}..{max(hist)} map cells "
            f"(most {common_x} x {common_y}; {hist.get(common_x * common_y, 0)} of {sum(hist.values())} "
            "sampled mask cells)"
        )
    return text, {str(k): v for k, v in sorted(hist.items())}


def lattice_differences(mask: OccupancyMap, m: OccupancyMap) -> list[str]:
    """How the mask's lattice differs from the map's (a recommendation: Nav2 samples it anyway)."""
    out: list[str] = []
    if not math.isclose(mask.resolution, m.resolution, rel_tol=1e-9, abs_tol=0.0):
        out.append(f"resolution {mask.resolution:g} differs from the map's {m.resolution:g}")
        return out
    for axis, d in (("x", mask.origin[0] - m.origin[0]), ("y", mask.origin[1] - m.origin[1])):
        v = d / m.resolution
        if abs(v - round(v)) > LATTICE_TOLERANCE_CELLS:
            out.append(
                f"origin {axis} is off the map's cell lattice by {(v - round(v)) * m.resolution:+.4f} m "
                f"({v - round(v):+.3f} cells)"
            )
    return out


def _missing_sides(applied: AppliedMask) -> str:
    """Map columns/rows at each side that no mask cell reaches, e.g. '30 columns on the left (west)'."""
    parts = []
    sides = (
        (applied.cols, "columns", "on the left (west)", "on the right (east)"),
        (applied.rows, "rows", "at the bottom (south)", "at the top (north)"),
    )
    for axis, unit, first, last in sides:
        hit = np.flatnonzero(axis.sampled >= 0)
        n = axis.sampled.size
        before, after = (int(hit[0]), n - 1 - int(hit[-1])) if hit.size else (n, 0)
        parts += [f"{count} {unit} {side}" for count, side in ((before, first), (after, last)) if count]
    return ", ".join(parts)


_WINDOW_WHY = (
    " (their centres are inside the mask, but the filter's loop starts at the map cell holding the "
    "centre of the mask's first cell: keepout_filter.cpp:249-252)"
)
_UNKNOWN_WHY = (
    " (the filter skips NO_INFORMATION: keepout_filter.cpp:315; a warning, not a problem: hand-drawn "
    "masks have such cells on the anti-aliased edges of their zones)"
)


def _orientation(out: MaskCheck, mask: OccupancyMap, m: OccupancyMap, coverage: str) -> None:
    """Yaw (a problem when mask and map differ) and lattice (a recommendation) into ``out``."""
    if mask.origin[2] != m.origin[2]:
        out.problems.append(
            f"mask origin yaw {mask.origin[2]:g} differs from the map's {m.origin[2]:g}: Nav2 reads neither yaw "
            "(costmap_2d.cpp:71-72), so the mask is not turned the way its YAML says"
        )
    elif m.origin[2] != 0.0:
        out.warnings.append(f"origin yaw {m.origin[2]:g} (mask and map): Nav2 ignores it for both")
    out.lattice = lattice_differences(mask, m)
    for text in out.lattice:
        out.warnings.append(
            f"{text}: Nav2 samples the mask at each map cell's centre ({coverage}); "
            "a mask on the map's own lattice is recommended (keepout make / fit write one)"
        )


def _free_cells(out: MaskCheck, applied: AppliedMask, m: OccupancyMap) -> dict[str, Any]:
    """What the mask does to the map's free cells: counts (a fact), the unconstrained ones (problems)."""
    values = applied.values
    free = np.asarray(m.data == 0)
    outside = free & (values == OUTSIDE)
    outside_img = outside & ~(applied.rows.inside[:, None] & applied.cols.inside[None, :])
    sides = _missing_sides(applied)
    groups = (
        ("outside", "outside the mask", outside_img, "", f"; the mask misses {sides} of the map" if sides else ""),
        ("skipped_by_window", "skipped by KeepoutFilter's window", outside & ~outside_img, _WINDOW_WHY, ""),
        ("under_unknown", "under unknown mask cells", free & (values == -1), _UNKNOWN_WHY, ""),
    )
    loose: dict[str, Any] = {}
    for key, name, cells, why, extra in groups:
        count = int(np.count_nonzero(cells))
        box = _box(cells, m)
        loose[key] = {"cells": count, "extent": box}
        if count:
            bucket = out.warnings if key == "under_unknown" else out.problems
            bucket.append(f"{count} free map cells are {name}{_where(box)}: Nav2 leaves them unconstrained{why}{extra}")
    counts = {
        "total": int(np.count_nonzero(free)),
        "keepout": int(np.count_nonzero(free & (values == KEEPOUT))),
        "cost": int(np.count_nonzero(free & (values > 0) & (values < KEEPOUT))),
        "allowed": int(np.count_nonzero(free & (values == 0))),
        "unconstrained": sum(int(v["cells"]) for v in loose.values()),
    }
    out.facts.append(
        f"free map cells {counts['total']}: keepout {counts['keepout']}, cost {counts['cost']}, "
        f"allowed {counts['allowed']}, unconstrained {counts['unconstrained']}"
    )
    return {"free_map_cells": counts, "unconstrained": loose}


def check_applied(mask: OccupancyMap, m: OccupancyMap) -> MaskCheck:
    """Check ``mask`` on map ``m`` as KeepoutFilter applies it.

    Problems (a check failure): free map cells the mask does not reach (outside it, or skipped by
    the filter's window), and a mask turned differently from the map (Nav2 ignores both yaws, so
    the mask does not lie where its YAML says). Warnings: free map cells under unknown mask cells,
    a lattice other than the map's (recommended, not required), keepout mask cells no map cell
    samples, unknown map cells an allowed mask cell turns free, a yaw both share.
    """
    out = MaskCheck()
    applied = apply_mask(mask, m)
    coverage, hist = _coverage(applied)
    out.facts.append(f"as Nav2 applies it: {coverage}")
    _orientation(out, mask, m, coverage)
    free_doc = _free_cells(out, applied, m)
    unused = _unsampled(applied)
    unsampled = int(np.count_nonzero(unused)) if unused is not None else 0
    unsampled_keepout = int(np.count_nonzero(unused & (mask.data == KEEPOUT))) if unused is not None else 0
    if unsampled_keepout:
        out.warnings.append(
            f"{unsampled_keepout} keepout mask cells over the map are sampled by no map cell "
            "(the mask is finer than the map): Nav2 ignores them"
        )
    made_free = int(np.count_nonzero((m.data == -1) & (applied.values == 0)))
    if made_free:
        out.warnings.append(
            f"{made_free} unknown map cells lie under allowed mask cells: KeepoutFilter writes them as free "
            "(keepout_filter.cpp:318, when the costmap tracks unknown space)"
        )
    out.doc = {
        "map_cells_per_mask_cell": hist,
        "unsampled_mask_cells": unsampled,
        "unsampled_keepout_cells": unsampled_keepout,
        **free_doc,
        "unknown_made_free": made_free,
        "same_lattice": not lattice_differences(mask, m),
    }
    return out
