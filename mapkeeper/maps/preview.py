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


def _classes(m: OccupancyMap) -> np.ndarray:
    """Per cell in image order: 0 free, 1 occupied, 2 unknown, 3.. partial (kept as grey)."""
    d = m.image_order()
    out = np.full(d.shape, 2, dtype=np.uint8)
    out[d == 0] = 0
    out[d == 100] = 1
    return out


def _reduce(flags: np.ndarray, f: int) -> np.ndarray:
    """Block-any of a bool array by integer factor f (pads with False)."""
    h, w = flags.shape
    hp, wp = -(-h // f) * f, -(-w // f) * f
    if (hp, wp) != (h, w):
        padded = np.zeros((hp, wp), dtype=bool)
        padded[:h, :w] = flags
        flags = padded
    return np.asarray(flags.reshape(hp // f, f, wp // f, f).any(axis=(1, 3)))


def _mask_on_map(mask: OccupancyMap, m: OccupancyMap) -> tuple[np.ndarray, np.ndarray]:
    """(lethal, unconstrained free) map cells in image order, the mask applied as KeepoutFilter does.

    Any mask is drawn (another resolution or an offset lattice too): what is red is what Nav2
    makes lethal, what is amber is free map space the mask says nothing about.
    """
    from mapkeeper.maps.maskfilter import apply_mask

    applied = apply_mask(mask, m)
    lethal = applied.keepout()[::-1]
    loose = (applied.unconstrained() & (m.data == 0))[::-1]
    return np.ascontiguousarray(lethal), np.ascontiguousarray(loose)


def _cells_rgb(m: OccupancyMap, mask: OccupancyMap | None, down: int) -> np.ndarray:
    """One float RGB pixel per cell (per ``down`` x ``down`` block when reduced), mask tints applied."""
    cls = _classes(m)
    keep = loose = np.zeros((0, 0), dtype=bool)
    if down > 1:
        occ = _reduce(cls == 1, down)
        free = _reduce(cls == 0, down) & ~occ
        grey = np.full(occ.shape, COLORS["unknown"][0], dtype=np.uint8)
        grey[free] = COLORS["free"][0]
        grey[occ] = COLORS["occupied"][0]
        if mask is not None:
            keep, loose = (_reduce(a, down) for a in _mask_on_map(mask, m))
            loose &= ~keep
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
