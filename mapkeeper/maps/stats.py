"""Map statistics and the warnings `mapkeeper map info` prints.

The one-line summary keeps the seed's format
(``map 90x140 cells = 4.5 x 7.0 m, res 0.05, origin -1.36 -3.11; occupied 1371 free 6262``),
with the unknown count appended.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from mapkeeper.maps.io import OccupancyMap, _cells_from_qsum

__all__ = ["MapStats", "format_summary", "human", "map_stats", "map_warnings"]

UNKNOWN_205_OCC = 1.0 - 205.0 / 255.0  # what map_server computes for map_saver's unknown grey


@dataclass(frozen=True)
class MapStats:
    """Counts and size of one map, plus its image's pixel histogram summary."""

    width: int
    height: int
    resolution: float
    origin: tuple[float, float, float]
    width_m: float
    height_m: float
    free: int  # cells == 0
    occupied: int  # cells == 100
    unknown: int  # cells == -1
    partial: int  # cells 1..99 (scale / raw maps)
    cells: int
    mode: str
    pixel_values: int  # distinct 8-bit grey levels in the image
    pixel_top: list[tuple[int, int]] = field(default_factory=list)  # (grey level, count), most common first
    pixel_min: int | None = None
    pixel_max: int | None = None

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        d = asdict(self)
        d["origin"] = list(self.origin)
        d["pixel_top"] = [list(p) for p in self.pixel_top]
        return d


def map_stats(m: OccupancyMap) -> MapStats:
    """Free / occupied / unknown counts, size in cells and metres, histogram of the image."""
    d = m.data
    free = int(np.count_nonzero(d == 0))
    occupied = int(np.count_nonzero(d == 100))
    unknown = int(np.count_nonzero(d == -1))
    partial = d.size - free - occupied - unknown - int(np.count_nonzero((d < -1) | (d > 100)))
    top: list[tuple[int, int]] = []
    pmin = pmax = None
    nvals = 0
    if m.pixels is not None:
        hist = _histogram(m.pixels)
        nz = np.flatnonzero(hist)
        nvals = int(nz.size)
        if nz.size:
            pmin, pmax = int(nz[0]), int(nz[-1])
        order = nz[np.argsort(-hist[nz], kind="stable")][:5]
        top = [(int(v), int(hist[v])) for v in order]
    return MapStats(
        width=m.width,
        height=m.height,
        resolution=m.resolution,
        origin=m.origin,
        width_m=m.width * m.resolution,
        height_m=m.height * m.resolution,
        free=free,
        occupied=occupied,
        unknown=unknown,
        partial=partial,
        cells=m.width * m.height,
        mode=m.mode,
        pixel_values=nvals,
        pixel_top=top,
        pixel_min=pmin,
        pixel_max=pmax,
    )


def _histogram(pixels: np.ndarray) -> np.ndarray:
    """256-bin histogram of uint8 pixels (Pillow's C histogram; numpy's bincount would widen to int64)."""
    from PIL import Image

    h, w = pixels.shape
    img = Image.frombuffer("L", (w, h), np.ascontiguousarray(pixels), "raw", "L", 0, 1)
    return np.asarray(img.histogram(), dtype=np.int64)


def human(v: float, decimals: int = 2) -> str:
    """A measured number for people: rounded to ``decimals``, no trailing zeros (35300.46, 19.36, 20).

    Areas (m2) and lengths (m) in human output go through here; JSON keeps the exact values.
    """
    s = f"{v:.{decimals}f}"
    if "." in s:
        s = s.rstrip("0").rstrip(".")
    return "0" if s == "-0" else s


def _printable(text: str, limit: int = 60) -> str:
    """A YAML key as it can be shown on one line: as it is when printable, else quoted, cut when long."""
    shown = text if text.isprintable() else repr(text)
    return shown if len(shown) <= limit else shown[:limit] + "..."


def _metres(v: float) -> str:
    s = f"{v:.2f}".rstrip("0")
    return s + "0" if s.endswith(".") else s


def _short(v: float) -> str:
    return f"{round(v, 2):g}"


def format_summary(s: MapStats) -> str:
    """The seed's one-line format, plus the unknown count (and partial cells when any)."""
    line = (
        f"map {s.width}x{s.height} cells = {_metres(s.width_m)} x {_metres(s.height_m)} m, "
        f"res {s.resolution:g}, origin {_short(s.origin[0])} {_short(s.origin[1])}; "
        f"occupied {s.occupied} free {s.free} unknown {s.unknown}"
    )
    if s.partial:
        line += f" partial {s.partial}"
    return line


def map_warnings(m: OccupancyMap) -> list[str]:
    """What a map's YAML and image hide: 205 read as free, origin precision, yaw, unknown keys."""
    out: list[str] = []
    if m.pixels is not None and m.mode == "trinary" and not m.has_alpha:  # scale greys are meant as costs
        n205 = int(np.count_nonzero(m.pixels == 205))
        # what map_server makes of map_saver's 'unknown' grey under this YAML (gray image: R = G = B)
        cell = int(
            _cells_from_qsum(
                np.array([3 * 205 * 257]),
                3,
                mode=m.mode,
                negate=m.negate,
                occ_t=m.occupied_thresh,
                free_t=m.free_thresh,
            )[0]
        )
        if n205 and cell != -1:
            as_what = {0: "FREE", 100: "OCCUPIED"}.get(cell, f"cost {cell}")
            out.append(
                f"{n205} pixels of 205 (map_saver's 'unknown') read as {as_what} under this YAML "
                f"(occ {UNKNOWN_205_OCC:.3f}, free_thresh {m.free_thresh:g}, negate {int(m.negate)}); "
                "free_thresh: 0.196 with negate: 0 keeps them unknown"
            )
    if m.origin_text is not None:
        for axis, text, value in zip("xy", m.origin_text[:2], m.origin[:2], strict=True):
            mantissa = text.lower().split("e")[0].lstrip("+-")
            digits = len(mantissa.replace(".", "").lstrip("0"))
            if abs(value) >= 10.0 and digits <= 3:
                half_ulp = 0.5 * 10.0 ** (math.floor(math.log10(abs(value))) - 2)
                out.append(
                    f"origin {axis} {text} has only {digits} significant digits (map_saver's yaml-cpp "
                    f"Precision(3)): the true origin may differ by up to {half_ulp:g} m = "
                    f"{half_ulp / m.resolution:.1f} cells"
                )
    if m.origin[2] != 0.0:
        out.append(
            f"origin yaw {m.origin[2]:g} rad is not 0: map_server ignores it for cell placement "
            "in costmaps, and keepout masks must use yaw 0"
        )
    if m.unknown_keys:
        out.append("unknown YAML keys (map_server ignores them): " + ", ".join(_printable(k) for k in m.unknown_keys))
    for key, lines in m.repeated_keys:
        where = ", ".join(str(n) for n in lines[:5]) + (", ..." if len(lines) > 5 else "")
        out.append(
            f"key {_printable(repr(key))} appears {len(lines)} times (lines {where}): map_server's yaml-cpp "
            f"uses the first (line {lines[0]}), and so does mapkeeper; delete the others"
        )
    return out
