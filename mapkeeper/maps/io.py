"""Map files (map_server YAML + image) read and written exactly as nav2_map_server humble does.

Loading follows ``nav2_map_server/src/map_io.cpp`` (1.1.20): the YAML keys and their checks
(:func:`mapkeeper.maps.mapyaml.read_map_yaml`, re-exported here), then per pixel
``shade = mean(R, G, B[, alpha in trinary when the image has alpha]) / 65535`` on
GraphicsMagick Q16 quanta, ``occ = shade`` (negate) or ``1 - shade``, and the trinary / scale /
raw rules with their strict comparisons. The per-pixel arithmetic is evaluated once per distinct
sample value (a lookup table, in float64 with the same operation order as the C++), so the
result is bit-for-bit Nav2's while the image is touched by numpy only.

Saving follows map_saver (``tryWriteMapToFile``): trinary 254 / 0 / 205, scale (grey levels,
unknown transparent), raw, a PGM header of exactly three lines, and a YAML with the same keys in
the same order. Two deliberate, visible differences, both options: ``free_thresh`` defaults to
0.196 (map_saver writes 0.25, under which 205 reloads as free), and the origin is written with
full precision (map_saver's yaml-cpp emitter keeps 3 significant digits).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import atomic_write_bytes, atomic_write_text, check_output_path, make_parent_folders
from mapkeeper.maps.images import QUANTUM_MAX, Raster, read_raster, scale_to_quantum
from mapkeeper.maps.mapyaml import KNOWN_KEYS, MapMode, MapYaml, read_map_yaml

__all__ = [
    "KNOWN_KEYS",
    "LoadStatus",
    "MapLoadError",
    "MapMode",
    "MapYaml",
    "OccupancyMap",
    "SavedMap",
    "cells_from_raster",
    "encode_image",
    "format_yaml",
    "load_map",
    "read_map_yaml",
    "save_map",
]

LoadStatus = Literal["MAP_DOES_NOT_EXIST", "INVALID_MAP_METADATA", "INVALID_MAP_DATA"]


@dataclass(frozen=True, eq=False)
class OccupancyMap:
    """An occupancy grid exactly as map_server publishes it.

    ``data`` is int8 (height, width) with ROW 0 = BOTTOM image row; 0..100 occupancy, -1 unknown.
    Loaded maps hold it as a flipped view of the image-order cells (negative row stride, no copy);
    treat it as read-only and use ``np.ascontiguousarray`` where a C-order buffer is needed.
    ``origin`` is (x, y, yaw) of cell (0, 0)'s lower-left corner in the map frame. The other
    fields say where the map came from; a map built in memory (from /map) leaves them default.
    ``pixels`` is the image's 8-bit grey level in IMAGE order (row 0 = top): the samples
    themselves for 8-bit gray images, otherwise the mean of R, G, B scaled to 0..255 (rounded).
    """

    data: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    yaml_path: Path | None = None
    image_path: Path | None = None
    mode: MapMode = "trinary"
    negate: bool = False
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    pixels: np.ndarray | None = None
    image_kind: str = ""
    has_alpha: bool = False
    unknown_keys: tuple[str, ...] = ()
    origin_text: tuple[str, str, str] | None = None
    repeated_keys: tuple[tuple[str, tuple[int, ...]], ...] = ()

    @property
    def width(self) -> int:
        """Cells per row (image columns)."""
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        """Rows (image rows)."""
        return int(self.data.shape[0])

    def image_order(self) -> np.ndarray:
        """``data`` flipped to image order (row 0 = top), a view."""
        return self.data[::-1]

    def world_to_cell(self, x: float, y: float) -> tuple[int, int] | None:
        """The grid cell (row from the bottom, column) holding map-frame point (x, y), or None if outside.

        Uses the seed's arithmetic, ``int((x - ox) / r)``, which equals floor inside the map.
        Ignores yaw (callers check yaw 0 first).
        """
        fx = (x - self.origin[0]) / self.resolution
        fy = (y - self.origin[1]) / self.resolution
        if not (0.0 <= fx < self.width and 0.0 <= fy < self.height):
            return None
        return int(fy), int(fx)

    def cell_center(self, row: int, col: int) -> tuple[float, float]:
        """Map-frame centre of grid cell (row from the bottom, column), yaw 0."""
        return (
            self.origin[0] + (col + 0.5) * self.resolution,
            self.origin[1] + (row + 0.5) * self.resolution,
        )


class MapLoadError(MapFileError):
    """A map that map_server would refuse, with the LOAD_MAP_STATUS ``loadMapFromYaml`` returns for it."""

    def __init__(
        self, message: str, *, status: LoadStatus, path: Path | str | None = None, line: int | None = None
    ) -> None:
        self.status: LoadStatus = status
        super().__init__(message, path=path, line=line)


def _cells_from_qsum(
    qsum: np.ndarray, n: int, *, mode: MapMode, negate: bool, occ_t: float, free_t: float
) -> np.ndarray:
    """map_io.cpp's per-pixel rule on the sum of ``n`` channel quanta (vectorised, float64)."""
    shade = (qsum.astype(np.float64) / float(n)) / float(QUANTUM_MAX)
    if mode == "raw":
        x = shade * 255.0
        fl = np.floor(x)
        pct = np.where(x - fl >= 0.5, fl + 1.0, fl)  # std::round: halves away from zero
        return np.where((pct >= 0.0) & (pct <= 100.0), pct, -1.0).astype(np.int8)
    occ = shade if negate else 1.0 - shade
    out = np.full(occ.shape, -1, dtype=np.int8)
    if mode == "scale":
        with np.errstate(invalid="ignore", divide="ignore"):
            between = np.rint((occ - free_t) / (occ_t - free_t) * 100.0)
        mid = ~((occ_t < occ) | (occ < free_t))
        out[mid] = between[mid].astype(np.int8)
    out[occ < free_t] = 0
    out[occ_t < occ] = 100
    return out


def apply_table8(v: np.ndarray, lut: np.ndarray, buffer: bytes | None = None) -> np.ndarray:
    """``lut[v]`` for uint8 ``v`` and a 256-entry int8 table, without numpy's slow fancy indexing.

    Tables of up to three runs of equal values (every trinary map, and raw / scale tables that
    happen to be that simple) become two comparisons combined in modular uint8 arithmetic:
    with runs ``a`` on [0, t1), ``b`` on [t1, t2), ``c`` on [t2, 256),
    ``lut[v] = c + (b - c) [v < t2] + (a - b) [v < t1]  (mod 256)``, about four SIMD passes.
    Any other table goes through ``bytes.translate`` (one scalar C pass).
    """
    table = lut.view(np.uint8)
    starts = (np.flatnonzero(table[1:] != table[:-1]) + 1).tolist()
    if len(starts) > 2:
        src = buffer if buffer is not None else np.ascontiguousarray(v).tobytes()
        return np.frombuffer(src.translate(table.tobytes()), dtype=np.int8).reshape(v.shape)
    bounds = [0, *starts]
    values = [int(table[b]) for b in bounds]
    # terms (threshold t, coefficient k): k * [v < t], from the innermost run outwards
    terms = [(bounds[i + 1], (values[i] - values[i + 1]) % 256) for i in range(len(values) - 1)]
    base = values[-1]
    acc: np.ndarray | None = None
    for t, k in terms:
        m = np.less(v, t).view(np.uint8)
        if k == 255 and acc is not None:
            np.subtract(acc, m, out=acc)
            continue
        if k == 255:
            np.negative(m, out=m)
        elif k != 1:
            np.multiply(m, k, out=m)
        if acc is None:
            acc = m
        else:
            np.add(acc, m, out=acc)
    if acc is None:
        acc = np.full(v.shape, base, dtype=np.uint8)
    elif base:
        np.add(acc, base, out=acc)
    return acc.view(np.int8)


def cells_from_raster(
    raster: Raster, mode: MapMode, negate: bool, occupied_thresh: float, free_thresh: float
) -> np.ndarray:
    """Nav2's cell values for ``raster``, in IMAGE order (row 0 = top), int8.

    Alpha joins the mean as a fourth channel only in trinary mode; in scale mode any pixel whose
    alpha is not the maximum is unknown; raw ignores alpha (map_io.cpp).
    """
    qlut = scale_to_quantum(raster.maxval)
    with_alpha = raster.alpha is not None and mode == "trinary"
    n = 4 if with_alpha else 3

    def rule(qsum: np.ndarray) -> np.ndarray:
        return _cells_from_qsum(qsum, n, mode=mode, negate=negate, occ_t=occupied_thresh, free_t=free_thresh)

    color, alpha = raster.color, raster.alpha
    if raster.is_gray and alpha is None and raster.maxval <= 255:
        lut = np.full(256, -1, dtype=np.int8)
        lut[: raster.maxval + 1] = rule(3 * qlut)
        return apply_table8(color, lut, raster.buffer)
    if raster.is_gray and not with_alpha:
        cells = np.asarray(rule(3 * qlut)[color])
    elif raster.is_gray and alpha is not None and raster.maxval <= 255:
        lut2 = rule(3 * qlut[:, None] + qlut[None, :])
        cells = lut2[color, alpha]
    elif raster.maxval == 255:
        s = color.sum(axis=2, dtype=np.uint16)
        if with_alpha and alpha is not None:
            s += alpha
        cells = rule(257 * np.arange(255 * n + 1, dtype=np.int64))[s]
    else:
        q = qlut[color]
        qsum = q if raster.is_gray else q.sum(axis=2)
        qsum = 3 * qsum if raster.is_gray else qsum
        if with_alpha and alpha is not None:
            qsum = qsum + qlut[alpha]
        cells = rule(qsum)
    if mode == "scale" and alpha is not None:
        cells[alpha != raster.maxval] = -1
    return cells


def _gray8(raster: Raster) -> np.ndarray:
    """The image's 8-bit grey level per pixel (image order)."""
    if raster.is_gray and raster.maxval == 255:
        return raster.color
    q = scale_to_quantum(raster.maxval)[raster.color]
    mean = q if raster.is_gray else q.sum(axis=2) / 3.0
    return np.asarray(np.rint(mean / 257.0).astype(np.uint8))


def load_map(yaml_path: Path | str) -> OccupancyMap:
    """Load a map_server map (YAML + image) exactly as nav2_map_server humble does.

    Raises MapLoadError (a MapFileError) naming the file, the key and the reason, with the status
    Nav2's ``loadMapFromYaml`` returns for the same input (exit code 2 at the CLI).
    """
    if str(yaml_path) == "":
        raise MapLoadError("map YAML file name is empty", status="MAP_DOES_NOT_EXIST")
    try:
        meta = read_map_yaml(yaml_path)
    except MapFileError as exc:
        raise MapLoadError(exc.message, path=exc.path, line=exc.line, status="INVALID_MAP_METADATA") from None
    try:
        raster = read_raster(meta.image)
    except MapFileError as exc:
        raise MapLoadError(exc.message, path=exc.path, line=exc.line, status="INVALID_MAP_DATA") from None
    cells = cells_from_raster(raster, meta.mode, meta.negate, meta.occupied_thresh, meta.free_thresh)
    data = cells[::-1]  # a flipped view: grid row 0 = bottom image row, no copy
    return OccupancyMap(
        data=data,
        resolution=meta.resolution,
        origin=meta.origin,
        yaml_path=meta.path,
        image_path=meta.image,
        mode=meta.mode,
        negate=meta.negate,
        occupied_thresh=meta.occupied_thresh,
        free_thresh=meta.free_thresh,
        pixels=_gray8(raster),
        image_kind=raster.kind,
        has_alpha=raster.alpha is not None,
        unknown_keys=meta.unknown_keys,
        origin_text=meta.origin_text,
        repeated_keys=meta.repeated_keys,
    )


# --- saving ---------------------------------------------------------------------------------


def _fmt_number(x: float, digits: int | None) -> str:
    """A YAML number as yaml-cpp writes it (``digits`` significant) or the shortest exact repr."""
    if digits is not None:
        s = format(x, f".{digits}g")
    else:
        s = repr(float(x))
        if s.endswith(".0"):
            s = s[:-2]
    if s == "-0":
        s = "0"
    if "e" in s and "." not in s.split("e")[0] and digits is None:
        # PyYAML (YAML 1.1) reads 1e-05 as a string; keep it a float for every reader.
        mant, exp = s.split("e")
        s = f"{mant}.0e{exp}"
    return s


def format_yaml(
    image_name: str,
    *,
    mode: MapMode,
    resolution: float,
    origin: tuple[float, float, float],
    occupied_thresh: float,
    free_thresh: float,
    origin_digits: int | None = None,
    header: str = "",
) -> str:
    """The map YAML in map_saver's key order and layout (no trailing newline, like yaml-cpp)."""

    def num(v: float, digits: int | None = 3) -> str:
        return _fmt_number(v, digits)

    # map_saver writes every number with Precision(3); we do the same for resolution and the
    # thresholds when origin_digits asks for map_saver's output, else the exact value.
    d = origin_digits
    lines = [
        f"image: {image_name}",
        f"mode: {mode}",
        f"resolution: {num(resolution, d)}",
        f"origin: [{num(origin[0], d)}, {num(origin[1], d)}, {num(origin[2], d)}]",
        "negate: 0",
        f"occupied_thresh: {num(occupied_thresh, d)}",
        f"free_thresh: {num(free_thresh, d)}",
    ]
    return header + "\n".join(lines)


def encode_image(
    m: OccupancyMap,
    image_format: Literal["pgm", "png"],
    mode: MapMode,
    free_thresh: float,
    occupied_thresh: float,
) -> bytes:
    """The image bytes map_saver would write for ``m`` (PGM byte-exact; PNG pixel-exact)."""
    cells = m.image_order()
    c = np.arange(-128, 128, dtype=np.int64)  # every int8 value, LUT index = cell + 128
    unknown = (c < 0) | (c > 100)
    alpha: np.ndarray | None = None
    if mode == "trinary":
        free_i = int(np.rint(free_thresh * 100.0))
        occ_i = int(np.rint(occupied_thresh * 100.0))
        lut = np.where(unknown, 205, np.where(c <= free_i, 254, np.where(c >= occ_i, 0, 205)))
    elif mode == "scale":
        # ColorGray((100 - c) / 100): Quantum = trunc(x * 65535); 8-bit sample = Quantum / 257.
        q = np.trunc((100.0 - c.astype(np.float64)) / 100.0 * 65535.0).astype(np.int64)
        lut = np.where(unknown, int(np.trunc(0.5 * 65535.0)) // 257, q // 257)
        alpha = np.asarray(np.where((cells < 0) | (cells > 100), 0, 255).astype(np.uint8))
    else:
        q = np.trunc(c.astype(np.float64) / 255.0 * 65535.0).astype(np.int64)
        lut = np.where(unknown, 255, q // 257)
    table = np.roll(lut.astype(np.uint8), -128).tobytes()  # index = cell as an unsigned byte
    h, w = cells.shape
    gray = np.frombuffer(np.ascontiguousarray(cells).tobytes().translate(table), dtype=np.uint8).reshape(h, w)
    if image_format == "pgm":
        header = b"P5\n%d %d\n255\n" % (w, h)
        buf = bytearray(len(header) + w * h)
        buf[: len(header)] = header
        np.frombuffer(buf, dtype=np.uint8, offset=len(header)).reshape(h, w)[:] = gray
        return bytes(buf)
    import io as _io

    from PIL import Image

    if alpha is not None:
        rgba = np.empty((h, w, 4), dtype=np.uint8)
        rgba[..., 0] = rgba[..., 1] = rgba[..., 2] = gray
        rgba[..., 3] = alpha
        img = Image.fromarray(rgba, "RGBA")
    else:
        img = Image.fromarray(np.ascontiguousarray(gray), "L")
    out = _io.BytesIO()
    img.save(out, format="PNG", optimize=False)
    return out.getvalue()


def save_warnings(
    m: OccupancyMap, mode: MapMode, image_format: str, free_thresh: float, occupied_thresh: float = 0.65
) -> list[str]:
    """What is lost or misread when ``m`` is saved this way (the caller decides how to show it)."""
    out: list[str] = []
    d = m.data
    unknown = int(np.count_nonzero((d < 0) | (d > 100)))
    if mode == "trinary" and unknown and free_thresh > 1.0 - 205.0 / 255.0:
        out.append(
            f"free_thresh {free_thresh:g} with {unknown} unknown cells: map_server reloads the 205 "
            f"they are written as (occ {1 - 205 / 255:.3f} < {free_thresh:g}) as FREE; use 0.196"
        )
    partial = (d > 0) & (d < 100)
    n_partial = int(np.count_nonzero(partial))
    if mode == "trinary" and n_partial:
        # encode_image's trinary rule: <= free -> 254 (free), >= occupied -> 0, between -> 205
        as_free = int(np.count_nonzero(partial & (d <= int(np.rint(free_thresh * 100.0)))))
        as_occupied = int(np.count_nonzero(partial & (d >= int(np.rint(occupied_thresh * 100.0)))))
        out.append(
            f"{n_partial} cells hold values between 0 and 100 (a scale or raw map: costs, speed limits); "
            f"trinary collapses them to free ({as_free}), occupied ({as_occupied}) or unknown "
            f"({n_partial - as_free - as_occupied}); mode raw keeps every value (map convert --mode raw)"
        )
    if mode == "scale" and image_format == "pgm" and unknown:
        out.append("scale mode needs transparency for unknown cells, which PGM cannot hold; use png")
    return out


class SavedMap(NamedTuple):
    """What :func:`save_map` wrote, and what the caller should tell the user about it."""

    yaml_path: Path
    image_path: Path
    warnings: tuple[str, ...]


MAX_ORIGIN_DIGITS = 17  # a double's every significant digit


def save_map(
    m: OccupancyMap,
    base: Path,
    *,
    image_format: Literal["pgm", "png"] = "pgm",
    mode: MapMode = "trinary",
    free_thresh: float = 0.196,
    occupied_thresh: float = 0.65,
    origin_digits: int | None = None,
    make_parents: bool = False,
) -> SavedMap:
    """Write ``base.yaml`` + ``base.<image_format>`` like map_saver, each atomically.

    ``origin_digits=3`` reproduces map_saver's 3-significant-digit YAML numbers; the default
    writes the exact values. Prints nothing: warnings (205 read as free, partial cells collapsed
    by trinary, scale in PGM) come back in :attr:`SavedMap.warnings`, each prefixed with
    ``base``. Raises MapFileError, before writing anything, on thresholds map_saver refuses,
    a bad digit count, or output paths onto a folder or (unless ``make_parents``: then the missing
    folders are created just before the first write) into a missing folder.
    """
    base = Path(base)
    if image_format not in ("pgm", "png"):
        raise MapFileError(f"image format {image_format!r} is not pgm or png", path=base)
    if mode not in ("trinary", "scale", "raw"):
        raise MapFileError(f"map mode {mode!r} is not trinary, scale or raw", path=base)
    if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
        raise MapFileError(
            f"thresholds free {free_thresh:g} / occupied {occupied_thresh:g} must satisfy "
            "0 <= free < occupied <= 1 (map_saver refuses them)",
            path=base,
        )
    if origin_digits is not None and not 1 <= origin_digits <= MAX_ORIGIN_DIGITS:
        raise MapFileError(f"origin digits {origin_digits} must be 1..{MAX_ORIGIN_DIGITS}", path=base)
    image_path = base.with_name(base.name + "." + image_format)
    yaml_path = base.with_name(base.name + ".yaml")
    for target in (image_path, yaml_path):
        check_output_path(target, make_parents=make_parents)
    warnings = tuple(f"{base}: {text}" for text in save_warnings(m, mode, image_format, free_thresh, occupied_thresh))
    image_bytes = encode_image(m, image_format, mode, free_thresh, occupied_thresh)
    yaml_text = format_yaml(
        image_path.name,
        mode=mode,
        resolution=m.resolution,
        origin=m.origin,
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        origin_digits=origin_digits,
    )
    if make_parents:
        make_parent_folders(image_path)
    atomic_write_bytes(image_path, image_bytes)
    atomic_write_text(yaml_path, yaml_text)
    return SavedMap(yaml_path, image_path, warnings)
