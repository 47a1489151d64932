"""Map pictures: free / occupied / unknown in the usual greys, keepout in translucent red (as Nav2's
KeepoutFilter applies the mask: see maskfilter), free space the mask leaves unconstrained in
amber, poses as arrows, a 1 m scale bar and the map frame's origin axes.

Small maps are enlarged by an integer factor (nearest neighbour, every cell a crisp square);
large ones are reduced by an integer factor with "occupied wins, then free, then unknown" per
block, so one-cell walls of a 4000 x 4000 building survive the reduction (a plain average would
grey them out). Drawing uses Pillow's ImageDraw; everything else is numpy on whole arrays.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mapkeeper.fsutil import atomic_write_bytes, check_output_path, make_parent_folders
from mapkeeper.maps.io import OccupancyMap

__all__ = ["COLORS", "Rendering", "render_map", "render_map_png"]

COLORS = {
    "free": (254, 254, 254),
    "occupied": (0, 0, 0),
    "unknown": (205, 205, 205),
    "keepout": (220, 0, 0),
    "unconstrained": (255, 170, 0),  # free map cells a keepout mask says nothing about
    "home": (0, 160, 0),
    "pose": (0, 90, 255),
    "x_axis": (230, 0, 0),
    "y_axis": (0, 170, 0),
}
KEEPOUT_ALPHA = 0.45
LOOSE_ALPHA = 0.35
MAX_UPSCALE = 8


@dataclass(frozen=True)
class Rendering:
    """A rendered map and how map-frame metres land on its pixels."""

    image: object  # PIL.Image.Image (kept untyped here so mypy does not need Pillow's stubs at import)
    pixels_per_cell: float
    map_height_cells: int
    origin: tuple[float, float]
    resolution: float

    def to_pixel(self, x: float, y: float) -> tuple[float, float]:
        """Map-frame point (metres) -> picture pixel (column, row from the top)."""
        col = (x - self.origin[0]) / self.resolution
        row = self.map_height_cells - (y - self.origin[1]) / self.resolution
        return col * self.pixels_per_cell, row * self.pixels_per_cell


def _block_max(codes: np.ndarray, f: int) -> np.ndarray:
    """The highest code of each ``f`` x ``f`` block of a uint8 array (pads with 0).

    With codes ranked by priority (occupied 2 > free 1 > unknown 0; keepout 2 > unconstrained 1) one
    maximum is the reduction "occupied wins, then free, then unknown". It runs as ``f`` element-wise
    maxima over row slabs, then over columns: contiguous SIMD passes, a few ms for 4000 x 4000 cells
    (a reshape + ``any`` over two strided axes took 20 times longer, and needed one pass per class).
    """
    h, w = codes.shape
    hp, wp = -(-h // f) * f, -(-w // f) * f
    if (hp, wp) != (h, w):
        padded = np.zeros((hp, wp), dtype=np.uint8)
        padded[:h, :w] = codes
        codes = padded
    slabs = codes.reshape(hp // f, f, wp)
    rows = slabs[:, 0, :].copy()
    for i in range(1, f):
        np.maximum(rows, slabs[:, i, :], out=rows)
    cols = rows.reshape(hp // f, wp // f, f)
    out: np.ndarray = cols[:, :, 0].copy()
    for i in range(1, f):
        np.maximum(out, cols[:, :, i], out=out)
    return out


def _ranked(high: np.ndarray, low: np.ndarray) -> np.ndarray:
    """uint8 codes 2 where ``high``, else 1 where ``low``, else 0 (the ranks :func:`_block_max` keeps).

    ``high`` is a temporary bool array the caller hands over: its buffer becomes the codes, in place
    (a 16 MB temporary less per picture; a uint8 add is SIMD, a shift is not).
    """
    codes = high.view(np.uint8)
    np.add(codes, codes, out=codes)
    np.maximum(codes, low.view(np.uint8), out=codes)
    return codes


class _AppliedCache:
    """The last mask applied to a lattice: its lethal and unconstrained map cells (grid order, read-only).

    What Nav2 makes of a mask depends on the mask and the map's lattice (size, origin, resolution) only,
    not on the map's cells: a report drawing one mask on fifty versions of a map applies it once. One
    entry, holding the mask itself, so an identity check (``is``) cannot match another mask.
    """

    def __init__(self) -> None:
        self._entry: tuple[OccupancyMap, tuple[object, ...], np.ndarray, np.ndarray] | None = None

    def get(self, mask: OccupancyMap, m: OccupancyMap) -> tuple[np.ndarray, np.ndarray]:
        from mapkeeper.maps.maskfilter import apply_mask

        lattice = (m.width, m.height, m.origin, m.resolution)
        e = self._entry
        if e is None or e[0] is not mask or e[1] != lattice:
            applied = apply_mask(mask, m)
            lethal, loose = applied.keepout(), applied.unconstrained()
            lethal.flags.writeable = loose.flags.writeable = False
            e = self._entry = (mask, lattice, lethal, loose)
        return e[2], e[3]


_APPLIED = _AppliedCache()


def _mask_on_map(mask: OccupancyMap, m: OccupancyMap) -> tuple[np.ndarray, np.ndarray]:
    """(lethal, unconstrained free) map cells in image order, the mask applied as KeepoutFilter does.

    Any mask is drawn (another resolution or an offset lattice too): what is red is what Nav2
    makes lethal, what is amber is free map space the mask says nothing about. Both are new arrays
    (flipped views of them: indexing and the block maxima need no C-order copy).
    """
    lethal, unconstrained = _APPLIED.get(mask, m)
    loose = np.logical_and(unconstrained, m.data == 0)
    return lethal[::-1].copy(), loose[::-1]


def _cells_rgb(m: OccupancyMap, mask: OccupancyMap | None, down: int) -> np.ndarray:
    """One float RGB pixel per cell (per ``down`` x ``down`` block when reduced), mask tints applied."""
    keep = loose = np.zeros((0, 0), dtype=bool)
    if down > 1:  # per block: occupied wins, then free, then unknown (partial cells count as unknown)
        d = m.image_order()
        blocks = _block_max(_ranked(d == 100, d == 0), down)
        grey = np.full(blocks.shape, COLORS["unknown"][0], dtype=np.uint8)
        grey[blocks == 1] = COLORS["free"][0]
        grey[blocks == 2] = COLORS["occupied"][0]
        if mask is not None:  # keepout wins over unconstrained
            tints = _block_max(_ranked(*_mask_on_map(mask, m)), down)
            keep, loose = tints == 2, tints == 1
    else:
        lut = np.full(256, COLORS["unknown"][0], dtype=np.uint8)
        levels = np.arange(0, 101)
        lut[levels] = np.rint(254.0 * (1.0 - levels / 100.0)).astype(np.uint8)  # partial cells: grey ramp
        grey = lut[m.image_order().astype(np.uint8)]  # -1 wraps to 255 -> unknown grey
        if mask is not None:
            keep, loose = _mask_on_map(mask, m)
    rgb = np.repeat(grey[:, :, None], 3, axis=2).astype(np.float32)
    if mask is not None:
        for cells, name, alpha in ((keep, "keepout", KEEPOUT_ALPHA), (loose, "unconstrained", LOOSE_ALPHA)):
            tint = np.array(COLORS[name], dtype=np.float32)
            rgb[cells] = rgb[cells] * (1.0 - alpha) + tint * alpha
    return rgb


def render_map(
    m: OccupancyMap,
    *,
    mask: OccupancyMap | None = None,
    poses: Sequence[tuple[float, float, float]] = (),
    max_size: int = 1600,
    first_is_home: bool = True,
) -> Rendering:
    """Draw ``m``; the first pose is drawn as home (green), the others as robot poses (blue).

    ``first_is_home=False`` draws every pose as a robot pose (a map with a last pose but no home).
    """
    from PIL import Image, ImageDraw

    longest = max(m.width, m.height)
    if longest <= max_size:
        up = max(1, min(MAX_UPSCALE, max_size // longest))
        down = 1
    else:
        up = 1
        down = math.ceil(longest / max_size)
    rgb = _cells_rgb(m, mask, down)
    img8 = np.rint(rgb).astype(np.uint8)
    if up > 1:
        img8 = np.repeat(np.repeat(img8, up, axis=0), up, axis=1)
    img = Image.fromarray(img8, "RGB")
    ppc = up / down
    r = Rendering(img, ppc, m.height, (m.origin[0], m.origin[1]), m.resolution)
    draw = ImageDraw.Draw(img)
    width_px, height_px = img.size
    line_w = max(2, round(min(width_px, height_px) / 250))

    # origin axes of the map frame, 0.5 m long (at least 15 px)
    ax_len = max(15.0, 0.5 / m.resolution * ppc)
    ox, oy = r.to_pixel(0.0, 0.0)
    if -ax_len <= ox <= width_px + ax_len and -ax_len <= oy <= height_px + ax_len:
        draw.line([(ox, oy), (ox + ax_len, oy)], fill=COLORS["x_axis"], width=line_w)
        draw.line([(ox, oy), (ox, oy - ax_len)], fill=COLORS["y_axis"], width=line_w)

    # poses: a dot and an arrow along yaw, 0.4 m long (at least 14 px)
    arrow = max(14.0, 0.4 / m.resolution * ppc)
    for i, (x, y, yaw) in enumerate(poses):
        color = COLORS["home"] if i == 0 and first_is_home else COLORS["pose"]
        px, py = r.to_pixel(x, y)
        tip = (px + arrow * math.cos(yaw), py - arrow * math.sin(yaw))
        rad = max(3.0, arrow / 5)
        draw.ellipse([px - rad, py - rad, px + rad, py + rad], fill=color)
        draw.line([(px, py), tip], fill=color, width=line_w)
        for side in (+1, -1):
            a = yaw + math.pi + side * 0.45
            draw.line(
                [tip, (tip[0] + 0.35 * arrow * math.cos(a), tip[1] - 0.35 * arrow * math.sin(a))],
                fill=color,
                width=line_w,
            )

    # 1 m scale bar, bottom left, black on a white box
    bar = 1.0 / m.resolution * ppc
    if bar >= 4:
        margin = max(6, line_w * 3)
        x0, y1 = margin, height_px - margin
        thick = max(4, line_w * 2)
        draw.rectangle([x0 - 3, y1 - thick - 16, x0 + bar + 24, y1 + 3], fill=(255, 255, 255))
        draw.rectangle([x0, y1 - thick, x0 + bar, y1], fill=(0, 0, 0))
        draw.text((x0, y1 - thick - 14), "1 m", fill=(0, 0, 0))
    return r


def render_map_png(
    m: OccupancyMap,
    out: Path,
    *,
    mask: OccupancyMap | None = None,
    poses: Sequence[tuple[float, float, float]] = (),
    max_size: int = 1600,
    make_parents: bool = False,
) -> tuple[int, int]:
    """Render ``m`` (see :func:`render_map`) and write it to ``out`` as PNG; returns (width, height).

    ``make_parents`` creates the missing folders of ``out`` (the CLI's output-path rule).
    """
    check_output_path(Path(out), make_parents=make_parents)
    import io

    from PIL import Image

    r = render_map(m, mask=mask, poses=poses, max_size=max_size)
    assert isinstance(r.image, Image.Image)
    buf = io.BytesIO()
    r.image.save(buf, format="PNG")
    if make_parents:
        make_parent_folders(Path(out))
    atomic_write_bytes(Path(out), buf.getvalue(), durable=False)
    return r.image.size
