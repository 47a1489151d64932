"""Keepout masks: make one by flood fill, check one against a map, fit one onto a grown map.

A keepout mask is a map_server map served to Nav2's KeepoutFilter: mask cells that load as 100
become lethal, 0 changes nothing, unknown is skipped, and map cells outside the mask image are
left unconstrained (FIELD_NOTES "Nav2 humble keepout filter"). Masks written here are the seed's:
PGM, 0 = keepout, 254 = allowed, YAML mode scale, negate 0, occupied_thresh 0.65,
free_thresh 0.25, the map's resolution and origin.

The seed's flood fill (run on the owner's Mac on 2026-10-01) is reproduced exactly:

* free means pixel >= 250 in the image (``free_rule="pixel"``, ``free_min=250``), or Nav2-free
  under the map's own YAML (``free_rule="nav2"``);
* the seed cell is the seed's arithmetic, in image order (row 0 = top):
  ``(h - 1 - int((y - oy) / r), int((x - ox) / r))`` (``int`` truncates; for a point inside the
  map that is the floor, and points outside the map are refused instead of being wrapped);
* 4-connected (the seed's neighbours), 8 as an option;
* allowed = the connected free component holding the seed cell, computed with
  ``scipy.ndimage.label`` instead of the seed's per-cell deque loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, cast

import numpy as np

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import atomic_write_bytes, atomic_write_text, check_output_path, make_parent_folders
from mapkeeper.mapfolder import keepout_mask_name
from mapkeeper.maps.io import OccupancyMap, format_yaml
from mapkeeper.maps.maskfilter import check_applied, lattice_differences

__all__ = [
    "KeepoutResult",
    "MaskFit",
    "MaskOptions",
    "check_mask",
    "fit_mask",
    "flood_fill",
    "free_cells",
    "installed_mask_name",
    "lattice_problems",
    "make_keepout",
    "mask_paths",
    "mask_pixels",
    "nearest_free",
    "seed_cell",
    "write_mask",
]

FreeRule = Literal["pixel", "nav2"]
KEEPOUT_PIXEL = 0
ALLOWED_PIXEL = 254


@dataclass(frozen=True)
class MaskOptions:
    """How a mask is made and what its YAML says (the spec's ``keepout`` section)."""

    free_rule: FreeRule = "pixel"
    free_min: int = 250
    connectivity: Literal[4, 8] = 4
    mode: Literal["scale", "trinary", "raw"] = "scale"
    negate: int = 0
    occupied_thresh: float = 0.65
    free_thresh: float = 0.25


@dataclass(frozen=True, eq=False)
class KeepoutResult:
    """The allowed area of a flood fill, in image order (row 0 = top), and what it says."""

    allowed: np.ndarray  # bool (h, w)
    seed: tuple[int, int]  # (image row, column)
    allowed_cells: int
    area_m2: float
    border_cells: int  # allowed cells on the map's outer rows/columns: the fill leaked out

    @property
    def touches_border(self) -> bool:
        """The allowed area reaches the map's edge (an open door, a gap in the walls)."""
        return self.border_cells > 0


def installed_mask_name(map_yaml: Path) -> Path:
    """navigation's rule (:func:`mapkeeper.mapfolder.keepout_mask_name`), next to the map."""
    return map_yaml.with_name(keepout_mask_name(map_yaml.name))


def mask_paths(map_yaml: Path) -> tuple[Path, Path]:
    """(mask YAML, mask PGM) for a map: room_live.yaml -> room_live_keepout.yaml + .pgm."""
    y = installed_mask_name(map_yaml)
    return y, y.with_name(y.name[: -len(".yaml")] + ".pgm")


def free_cells(m: OccupancyMap, rule: FreeRule = "pixel", free_min: int = 250) -> np.ndarray:
    """Free cells in image order: pixel >= free_min (the seed's rule) or Nav2-free (cell 0)."""
    if rule == "pixel":
        if m.pixels is None:
            raise MapFileError("free_rule 'pixel' needs the map's image; this map has none (use nav2)")
        return np.asarray(m.pixels >= free_min)
    return np.asarray(m.data[::-1] == 0)


def seed_cell(m: OccupancyMap, x: float, y: float) -> tuple[int, int] | None:
    """The seed's cell for map-frame point (x, y), (image row, column); None when outside the map."""
    cell = m.world_to_cell(x, y)
    if cell is None:
        return None
    return m.height - 1 - cell[0], cell[1]


def _structure(connectivity: int) -> np.ndarray:
    if connectivity == 4:
        return np.array([[0, 1, 0], [1, 1, 1], [0, 1, 0]], dtype=bool)
    if connectivity == 8:
        return np.ones((3, 3), dtype=bool)
    raise ValueError(f"connectivity must be 4 or 8, not {connectivity}")


def flood_fill(free: np.ndarray, seed: tuple[int, int], connectivity: int = 4) -> np.ndarray:
    """The connected component of ``free`` that holds ``seed`` (bool array, same shape)."""
    from scipy import ndimage

    structure = _structure(connectivity)
    try:
        # 2-byte labels keep the peak at about 4 bytes per cell; more than 65535 free
        # components (a very speckled map) needs 4-byte labels.
        labels, _ = ndimage.label(free, structure=structure, output=np.uint16)
    except RuntimeError:
        labels, _ = ndimage.label(free, structure=structure, output=np.int32)
    target = labels[seed]
    if target == 0:
        return np.zeros(free.shape, dtype=bool)
    out: np.ndarray = labels == target
    return out


def nearest_free(free: np.ndarray, row: int, col: int) -> tuple[int, int] | None:
    """The free cell nearest to (row, col) (clamped into the array), Euclidean; None if none is free.

    Searches growing windows so that a seed next to free space costs a few thousand cells, not
    the whole building.
    """
    from scipy import ndimage

    h, w = free.shape
    r = min(max(row, 0), h - 1)
    c = min(max(col, 0), w - 1)
    radius = 16
    while True:
        r0, r1 = max(0, r - radius), min(h, r + radius + 1)
        c0, c1 = max(0, c - radius), min(w, c + radius + 1)
        window = free[r0:r1, c0:c1]
        whole = r0 == 0 and c0 == 0 and r1 == h and c1 == w
        if window.any():
            idx = ndimage.distance_transform_edt(~window, return_distances=False, return_indices=True)
            nr, nc = int(idx[0, r - r0, c - c0]) + r0, int(idx[1, r - r0, c - c0]) + c0
            if whole or math.hypot(nr - r, nc - c) <= radius:
                return nr, nc
        elif whole:
            return None
        radius *= 4


def _where(m: OccupancyMap, img_row: int, col: int) -> str:
    x, y = m.cell_center(m.height - 1 - img_row, col)
    return f"cell (row {img_row} from the top, column {col}) at x {x:.3f} y {y:.3f}"


def make_keepout(m: OccupancyMap, x: float, y: float, options: MaskOptions | None = None) -> KeepoutResult:
    """Flood-fill the free space of ``m`` from map-frame point (x, y), the seed's way.

    MapFileError when the point is outside the map or not free, naming the nearest free cell.
    """
    opts = options or MaskOptions()
    if m.origin[2] != 0.0:
        raise MapFileError(
            f"origin yaw {m.origin[2]:g} is not 0: a keepout mask must share the map's unrotated cell lattice",
            path=m.yaml_path,
        )
    free = free_cells(m, opts.free_rule, opts.free_min)
    seed = seed_cell(m, x, y)
    rule = f"pixel >= {opts.free_min}" if opts.free_rule == "pixel" else "Nav2-free under the map's YAML"
    if seed is None or not free[seed]:
        fx = (x - m.origin[0]) / m.resolution
        fy = (y - m.origin[1]) / m.resolution
        guess = (m.height - 1 - math.floor(fy), math.floor(fx)) if seed is None else seed
        near = nearest_free(free, guess[0], guess[1])
        where = "is outside the map" if seed is None else f"falls on {_where(m, *seed)}, which is not free ({rule})"
        hint = f"; nearest free {_where(m, *near)}" if near is not None else "; the map has no free cell"
        raise MapFileError(f"seed point ({x:g}, {y:g}) {where}{hint}", path=m.yaml_path)
    allowed = flood_fill(free, seed, opts.connectivity)
    del free
    n = int(np.count_nonzero(allowed))
    border = (
        int(np.count_nonzero(allowed[0]))
        + int(np.count_nonzero(allowed[-1]))
        + int(np.count_nonzero(allowed[1:-1, 0]))
        + int(np.count_nonzero(allowed[1:-1, -1]))
    )
    return KeepoutResult(allowed, seed, n, n * m.resolution * m.resolution, border)


def mask_pixels(options: MaskOptions) -> tuple[int, int]:
    """(keepout pixel, allowed pixel) that load as 100 and 0 under the mask's own YAML.

    scale / trinary: 0 and 254 (the seed's), swapped when negate is 1; raw: the cell values
    themselves, 100 and 0 (raw ignores negate).
    """
    if options.mode == "raw":
        return 100, 0
    if options.negate:
        return ALLOWED_PIXEL, KEEPOUT_PIXEL
    return KEEPOUT_PIXEL, ALLOWED_PIXEL


def _mask_pgm(allowed: np.ndarray, keepout_px: int, allowed_px: int) -> bytearray:
    """PGM bytes (three-line header), written in place: no per-cell temporary beyond the output."""
    h, w = allowed.shape
    header = b"P5\n%d %d\n255\n" % (w, h)
    buf = bytearray(len(header) + w * h)
    buf[: len(header)] = header
    out = np.frombuffer(buf, dtype=np.uint8, offset=len(header)).reshape(h, w)
    # uint8 arithmetic modulo 256: allowed * (allowed_px - keepout_px) + keepout_px
    np.multiply(allowed.view(np.uint8), np.uint8((allowed_px - keepout_px) % 256), out=out)
    if keepout_px:
        np.add(out, np.uint8(keepout_px), out=out)
    return buf


def write_mask(
    allowed: np.ndarray,
    m: OccupancyMap,
    yaml_path: Path,
    *,
    options: MaskOptions | None = None,
    comment: str = "",
    make_parents: bool = False,
) -> tuple[Path, Path]:
    """Write the mask PGM + YAML (atomically) for map ``m``; the image is named after the YAML.

    Output paths are checked before anything is written; ``make_parents`` creates missing folders
    (the CLI's output-path rule), else a missing folder is refused.
    """
    opts = options or MaskOptions()
    if allowed.shape != m.data.shape:
        raise ValueError(f"mask shape {allowed.shape} is not the map's {m.data.shape}")
    yaml_path = Path(yaml_path)
    stem = yaml_path.name[: -len(".yaml")] if yaml_path.name.endswith(".yaml") else yaml_path.name
    pgm_path = yaml_path.with_name(stem + ".pgm")
    header = "".join(f"# {line}\n" for line in comment.splitlines() if line.strip())
    text = format_yaml(
        pgm_path.name,
        mode=opts.mode,
        resolution=m.resolution,
        origin=m.origin,
        occupied_thresh=opts.occupied_thresh,
        free_thresh=opts.free_thresh,
        header=header,
    )
    if opts.negate:
        text = text.replace("\nnegate: 0\n", "\nnegate: 1\n")
    for target in (pgm_path, yaml_path):
        check_output_path(target, make_parents=make_parents)
    image = _mask_pgm(allowed, *mask_pixels(opts))
    if make_parents:
        make_parent_folders(pgm_path)
    # atomic_write_bytes only takes a memoryview of the buffer: no 1-byte-per-cell copy to bytes
    atomic_write_bytes(pgm_path, cast(bytes, image))
    atomic_write_text(yaml_path, text + "\n")
    return yaml_path, pgm_path


# --- check and fit ------------------------------------------------------------------------------


def _lattice_offset(mask: OccupancyMap, m: OccupancyMap) -> tuple[float, float]:
    """Mask origin minus map origin, in map cells (x columns, y rows from the bottom)."""
    return (
        (mask.origin[0] - m.origin[0]) / m.resolution,
        (mask.origin[1] - m.origin[1]) / m.resolution,
    )


def check_mask(mask: OccupancyMap, m: OccupancyMap) -> list[str]:
    """Every reason ``mask`` fails map ``m`` as Nav2's KeepoutFilter applies it; empty when it does its job.

    The full report (coverage, warnings such as a lattice other than the map's, which Nav2
    samples anyway) is :func:`mapkeeper.maps.maskfilter.check_applied`; these are its problems.
    """
    return check_applied(mask, m).problems


def lattice_problems(mask: OccupancyMap, m: OccupancyMap) -> list[str]:
    """Why ``mask`` is not on ``m``'s unrotated cell lattice: what carrying it cell by cell (fit) needs."""
    yaws = (("mask", mask.origin[2]), ("map", m.origin[2]))
    problems = [f"{which} origin yaw {yaw:g} is not 0" for which, yaw in yaws if yaw != 0.0]
    return problems + lattice_differences(mask, m)


@dataclass(frozen=True, eq=False)
class MaskFit:
    """A mask carried onto a grown map: allowed cells in the map's image order, with counts."""

    allowed: np.ndarray
    kept_allowed: int  # allowed by the old mask and still allowed
    beyond_keepout: int  # map cells outside the old mask, now keepout
    refilled: int  # cells beyond (or unknown in) the old mask made allowed by --refill


def _old_allowed_on_map(mask: OccupancyMap, m: OccupancyMap) -> tuple[np.ndarray, np.ndarray]:
    """(allowed, inside): the old mask's allowed cells and its extent, both on the map's grid (grid order)."""
    problems = lattice_problems(mask, m)
    if problems:
        raise MapFileError(
            "cannot carry the mask onto this map cell by cell: " + "; ".join(problems), path=mask.yaml_path
        )
    dx, dy = (round(v) for v in _lattice_offset(mask, m))
    allowed = np.zeros(m.data.shape, dtype=bool)
    inside = np.zeros(m.data.shape, dtype=bool)
    r0, r1 = max(0, dy), min(m.height, dy + mask.height)
    c0, c1 = max(0, dx), min(m.width, dx + mask.width)
    if r0 < r1 and c0 < c1:
        part = mask.data[r0 - dy : r1 - dy, c0 - dx : c1 - dx]
        # lethal only where the mask loads as 100; free, partial and unknown mask cells stay allowed
        allowed[r0:r1, c0:c1] = part != 100
        inside[r0:r1, c0:c1] = True
    return allowed, inside


def fit_mask(
    mask: OccupancyMap,
    m: OccupancyMap,
    *,
    refill_from: tuple[float, float] | None = None,
    options: MaskOptions | None = None,
) -> MaskFit:
    """Carry ``mask`` (made for an older, smaller map of the same frame) onto map ``m``.

    Every cell the old mask allowed stays allowed; cells beyond the old mask become keepout,
    unless ``refill_from`` is given: then the new map's free space is flooded from that seed with
    the old mask's keepout cells as walls, and what it reaches is allowed too.
    """
    opts = options or MaskOptions()
    allowed_g, inside_g = _old_allowed_on_map(mask, m)
    kept = int(np.count_nonzero(allowed_g))
    beyond = int(np.count_nonzero(~inside_g))
    allowed = np.ascontiguousarray(allowed_g[::-1])
    refilled = 0
    if refill_from is not None:
        free = free_cells(m, opts.free_rule, opts.free_min)
        walls = np.ascontiguousarray(inside_g[::-1]) & ~allowed
        passable = free & ~walls
        seed = seed_cell(m, *refill_from)
        if seed is None or not passable[seed]:
            raise MapFileError(
                f"refill seed ({refill_from[0]:g}, {refill_from[1]:g}) is outside the map, not free, or inside "
                "the old mask's keepout",
                path=m.yaml_path,
            )
        reached = flood_fill(passable, seed, opts.connectivity)
        refilled = int(np.count_nonzero(reached & ~allowed))
        allowed |= reached
    return MaskFit(allowed, kept, beyond, refilled)
