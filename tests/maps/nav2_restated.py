"""A deliberately plain, per-pixel re-statement of nav2_map_server humble map_io.cpp for tests.

It shares nothing with mapkeeper.maps: it reads pixels one by one with Pillow's getpixel (or a
hand-parsed PGM), uses Q16 quanta (8-bit v -> 257 v) and the C++ operation order. Slow on
purpose; tests use it on small images only.
"""

from __future__ import annotations

import math

from PIL import Image


def q16(v: int, maxval: int) -> int:
    if maxval == 255:
        return 257 * v
    if maxval == 65535:
        return v
    return int(65535.0 * v / maxval + 0.5)


def cell(  # noqa: PLR0917 - mirrors the C++ loop body
    channels: list[int], alpha: int | None, mode: str, negate: bool, occ_t: float, free_t: float
) -> int:
    """One pixel (quanta) -> one cell, exactly as loadMapFromFile's loop body."""
    chans = list(channels)
    if mode == "trinary" and alpha is not None:
        chans.append(alpha)
    total = 0.0
    for c in chans:
        total += c
    shade = (total / len(chans)) / 65535.0
    occ = shade if negate else 1.0 - shade
    if mode == "trinary":
        if occ_t < occ:
            return 100
        if occ < free_t:
            return 0
        return -1
    if mode == "scale":
        if alpha is not None and alpha != 65535:
            return -1
        if occ_t < occ:
            return 100
        if occ < free_t:
            return 0
        x = (occ - free_t) / (occ_t - free_t) * 100.0
        return round(x)  # Python's round on floats is round-half-even, like std::rint
    x = shade * 255
    pct = math.floor(x) + (1 if x - math.floor(x) >= 0.5 else 0)  # std::round for x >= 0
    return pct if 0 <= pct <= 100 else -1


def grid_from_pillow(path: str, mode: str, negate: bool, occ_t: float, free_t: float) -> list[list[int]]:
    """Rows bottom-first, like OccupancyGrid.data."""
    im = Image.open(path)
    im.load()
    matte = im.mode in ("RGBA", "LA", "PA") or "transparency" in im.info
    rgba = im.convert("RGBA")
    w, h = im.size
    rows = []
    for y in range(h):
        row = []
        for x in range(w):
            r, g, b, a = rgba.getpixel((x, y))  # type: ignore[misc]
            row.append(cell([257 * r, 257 * g, 257 * b], 257 * a if matte else None, mode, negate, occ_t, free_t))
        rows.append(row)
    return rows[::-1]


def grid_from_values(  # noqa: PLR0917
    values: list[list[list[int]]],
    maxval: int,
    alpha: list[list[int]] | None,
    mode: str,
    negate: bool,
    occ_t: float,
    free_t: float,
) -> list[list[int]]:
    """Rows bottom-first from image-order samples [row][col][channel] (1 or 3 channels)."""
    rows = []
    for y, line in enumerate(values):
        row = []
        for x, px in enumerate(line):
            chans = [q16(v, maxval) for v in (px * 3 if len(px) == 1 else px)]
            a = q16(alpha[y][x], maxval) if alpha is not None else None
            row.append(cell(chans, a, mode, negate, occ_t, free_t))
        rows.append(row)
    return rows[::-1]
