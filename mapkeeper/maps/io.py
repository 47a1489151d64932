"""Map files (map_server YAML + image) read and written exactly as nav2_map_server humble does.

Loading follows ``nav2_map_server/src/map_io.cpp`` (1.1.20): the YAML keys and their checks
(:func:`read_map_yaml`), then per pixel ``shade = mean(R, G, B[, alpha in trinary when the image
has alpha]) / 65535`` on GraphicsMagick Q16 quanta, ``occ = shade`` (negate) or ``1 - shade``,
and the trinary / scale / raw rules with their strict comparisons. The per-pixel arithmetic is
evaluated once per distinct sample value (a lookup table, in float64 with the same operation order
as the C++), so the result is bit-for-bit Nav2's while the image is touched by numpy only.

Saving follows map_saver (``tryWriteMapToFile``): trinary 254 / 0 / 205, scale (grey levels,
unknown transparent), raw, a PGM header of exactly three lines, and a YAML with the same keys in
the same order. Two deliberate, visible differences, both options: ``free_thresh`` defaults to
0.196 (map_saver writes 0.25, under which 205 reloads as free), and the origin is written with
full precision (map_saver's yaml-cpp emitter keeps 3 significant digits).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import (
    NotRegularFile,
    atomic_write_bytes,
    atomic_write_text,
    check_output_path,
    make_parent_folders,
    open_regular,
)
from mapkeeper.maps.images import QUANTUM_MAX, Raster, read_raster, scale_to_quantum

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

MapMode = Literal["trinary", "scale", "raw"]
LoadStatus = Literal["MAP_DOES_NOT_EXIST", "INVALID_MAP_METADATA", "INVALID_MAP_DATA"]
KNOWN_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")

# yaml-cpp's convert<double>: a decimal number (stream extraction consuming the whole scalar) or
# one of YAML's special values.
_FLOAT = re.compile(r"\A[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?\Z")
_INF = {".inf", ".Inf", ".INF", "+.inf", "+.Inf", "+.INF"}
_NINF = {"-.inf", "-.Inf", "-.INF"}
_NAN = {".nan", ".NaN", ".NAN"}
_TRUE = {"y", "Y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"}
_FALSE = {"n", "N", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"}


@dataclass(frozen=True, eq=False)
class MapYaml:
    """The parsed map_server YAML (``LoadParameters``) plus what mapkeeper reports about it."""

    path: Path
    image: Path  # resolved like Nav2: relative to the YAML's folder, no ~ expansion
    image_text: str
    resolution: float
    origin: tuple[float, float, float]
    origin_text: tuple[str, str, str]
    negate: bool
    occupied_thresh: float
    free_thresh: float
    mode: MapMode
    unknown_keys: tuple[str, ...] = ()
    # keys given more than once, with every line they are on: map_server uses the first
    repeated_keys: tuple[tuple[str, tuple[int, ...]], ...] = ()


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


def _err(path: Path, key: str, reason: str) -> MapFileError:
    return MapFileError(f"{key}: {reason}", path=path)


class _Compound:
    """A YAML sequence or mapping where map_server wants a scalar (never built further)."""

    def __init__(self, kind: str) -> None:
        self.kind = kind


# A YAML value as map_server sees it: a scalar's text, None for a null, a list of such values
# (one level, for `origin`), or a _Compound. Nothing deeper is ever constructed, so an alias bomb
# in a map YAML costs what its text costs.
_Value = str | list["str | _Compound | None"] | _Compound | None
_NULL_TAG = "tag:mapkeeper,2024:null"


def _yaml_loader() -> type:
    """PyYAML's base loader (libyaml's when present) that marks yaml-cpp's nulls.

    yaml-cpp 0.7 reads an untagged plain scalar that is empty, ``~``, ``null``, ``Null`` or
    ``NULL`` as a Null node (src/singledocparser.cpp:97-101, src/null.cpp:5-8), and ``as<T>()``
    of a Null fails for every T map_server asks for; everything else stays text.
    """
    import yaml

    base = getattr(yaml, "CBaseLoader", yaml.BaseLoader)

    class Loader(base):  # type: ignore[misc, valid-type]
        pass

    Loader.add_implicit_resolver(_NULL_TAG, re.compile(r"^(?:~|null|Null|NULL|)$"), ["~", "n", "N", ""])
    return Loader


def _shallow(node: Any) -> _Value:
    import yaml

    if isinstance(node, yaml.ScalarNode):
        return None if node.tag == _NULL_TAG else str(node.value)
    if isinstance(node, yaml.SequenceNode):
        return [
            (None if item.tag == _NULL_TAG else str(item.value))
            if isinstance(item, yaml.ScalarNode)
            else _Compound("list" if isinstance(item, yaml.SequenceNode) else "mapping")
            for item in node.value
        ]
    return _Compound("mapping")


def _kind(value: _Value) -> str:
    if value is None:
        return "null"
    if isinstance(value, list):
        return "list"
    return value.kind if isinstance(value, _Compound) else "scalar"


def _top_level(text: str, path: Path) -> tuple[dict[str, _Value], dict[str, list[int]], list[str]]:
    """The map YAML's top-level keys the way yaml-cpp 0.7 indexes them, without building values.

    Returns (first value of each key, key -> every line it appears on when more than once,
    keys that are not scalars). yaml-cpp keeps every pair of a mapping in order
    (src/node_data.cpp:192-206, 282-283: ``insert_map_pair`` appends) and ``node[key]`` returns
    the FIRST pair whose key equals (include/yaml-cpp/node/detail/impl.h:118-140 const,
    142-170 non-const: ``std::find_if`` from the front): map_server uses a repeated key's first
    value, and so does mapkeeper, with a warning (checked against libyaml-cpp 0.7.0 itself).
    """
    import yaml

    try:
        root = yaml.compose(text, Loader=_yaml_loader())
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise MapFileError(f"not valid YAML: {getattr(exc, 'problem', exc)}", path=path, line=line) from None
    if not isinstance(root, yaml.MappingNode):
        raise MapFileError("a map YAML must be a mapping with image, resolution, origin, ...", path=path)
    doc: dict[str, _Value] = {}
    lines: dict[str, list[int]] = {}
    odd: list[str] = []
    for key_node, value_node in root.value:
        line = key_node.start_mark.line + 1
        if not isinstance(key_node, yaml.ScalarNode) or key_node.tag == _NULL_TAG:
            odd.append(f"(a {_kind(_shallow(key_node))} as a key, line {line})")
            continue
        key = str(key_node.value)
        lines.setdefault(key, []).append(line)
        if key not in doc:
            doc[key] = _shallow(value_node)
    return doc, {k: v for k, v in lines.items() if len(v) > 1}, odd


def _as_string(doc: dict[str, _Value], key: str, path: Path) -> str:
    if key not in doc:
        raise _err(path, key, "missing (map_server requires it)")
    value = doc[key]
    if not isinstance(value, str):
        raise _err(path, key, f"must be a scalar, not a {_kind(value)}")
    return value


def _as_double(doc: dict[str, _Value], key: str, path: Path) -> float:
    return _scalar_double(_as_string(doc, key, path), key, path)


def _scalar_double(text: str, key: str, path: Path) -> float:
    if _FLOAT.match(text):
        return float(text)
    if text in _INF:
        return math.inf
    if text in _NINF:
        return -math.inf
    if text in _NAN:
        return math.nan
    raise _err(path, key, f"{_show(text)} is not a number")


def _show(text: str, limit: int = 40) -> str:
    """A scalar quoted for an error line, cut when it is long (a 5000-digit value stays one line)."""
    if len(text) <= limit:
        return repr(text)
    return f"{text[:limit]!r}... ({len(text)} characters)"


_INT32 = (-(2**31), 2**31 - 1)
# yaml-cpp's convert<int> (include/yaml-cpp/node/convert.h:140-176): istream >> int with the
# base unset (0x.. hex, 0.. octal, else decimal), the whole scalar consumed but trailing blanks.
_CPP_INT = re.compile(r"\A([-+]?)(0[xX][0-9a-fA-F]+|0[0-7]*|[1-9][0-9]*)[ \t\n\v\f\r]*\Z")


def _cpp_int(text: str) -> int | None:
    """``as<int>()`` of ``text`` as yaml-cpp 0.7 / libstdc++ read it; None when it fails."""
    m = _CPP_INT.match(text)
    if m is None:
        return None
    sign, digits = m.groups()
    if len(digits.lstrip("0xX")) > 11:  # beyond int32 in any base; never int() thousands of digits
        return None
    if digits[:2] in ("0x", "0X"):
        value = int(digits[2:], 16)
    elif digits.startswith("0"):
        value = int(digits, 8)
    else:
        value = int(digits)
    value = -value if sign == "-" else value
    return value if _INT32[0] <= value <= _INT32[1] else None


def _read_text(path: Path) -> str:
    """The map YAML's text; refuses what is not a regular file (a FIFO would hang the reader)."""
    try:
        with open_regular(path) as f:
            data = f.read()
    except FileNotFoundError:
        raise MapFileError("map YAML does not exist", path=path) from None
    except NotRegularFile as exc:
        if exc.kind == "folder":
            raise MapFileError("is a folder, not a map YAML", path=path) from None
        raise MapFileError(f"map YAML {exc.strerror}", path=path) from None
    except OSError as exc:
        raise MapFileError(f"cannot read map YAML: {exc.strerror or exc}", path=path) from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        reason = f"not UTF-8 text ({exc.reason} at byte {exc.start})"
        raise MapFileError(f"cannot read map YAML: {reason}", path=path) from None


def read_map_yaml(yaml_path: Path | str) -> MapYaml:
    """Parse and check a map_server YAML the way ``loadMapYaml`` does (plus three sanity checks).

    Every scalar is read as text and converted like yaml-cpp's ``as<T>()``, so
    ``resolution: 5e-2`` or ``negate: yes`` mean what they mean to Nav2, a key given twice
    means its first value (see :func:`_top_level`), and a null (``~``, empty) is refused where
    map_server needs a value. Beyond Nav2, a non-finite or non-positive resolution, non-finite
    origin, thresholds outside 0..1 or ``free_thresh`` above ``occupied_thresh`` are rejected:
    map_server would load such a map and publish nonsense; and an image name with a NUL
    character is refused (no file can have that name; map_server would open the name cut there).
    """
    if str(yaml_path) == "":
        raise MapFileError("map YAML file name is empty")
    path = Path(yaml_path)
    doc, repeated, odd_keys = _top_level(_read_text(path), path)

    image_text = _as_string(doc, "image", path)
    if image_text == "":
        raise _err(path, "image", "the image tag is empty")
    if "\0" in image_text:
        raise _err(path, "image", f"{_show(image_text)} contains a NUL character: no file has that name")
    image = Path(image_text) if image_text.startswith("/") else path.parent / image_text

    resolution = _as_double(doc, "resolution", path)
    if not math.isfinite(resolution) or resolution <= 0.0:
        raise _err(path, "resolution", f"{resolution} must be a positive number of metres per cell")

    if "origin" not in doc:
        raise _err(path, "origin", "missing (map_server requires it)")
    origin_raw = doc["origin"]
    if not isinstance(origin_raw, list) or not all(isinstance(v, str) for v in origin_raw):
        raise _err(path, "origin", "must be a list of 3 numbers [x, y, yaw]")
    texts = [v for v in origin_raw if isinstance(v, str)]
    if len(texts) != 3:
        raise _err(path, "origin", f"value of the 'origin' tag should have 3 elements, not {len(texts)}")
    origin = tuple(_scalar_double(v, "origin", path) for v in texts)
    if not all(math.isfinite(v) for v in origin):
        raise _err(path, "origin", f"{list(origin)} must be finite numbers")

    free_thresh = _as_double(doc, "free_thresh", path)
    occupied_thresh = _as_double(doc, "occupied_thresh", path)

    mode: MapMode
    if "mode" not in doc:  # map_io.cpp:176-178: an absent mode is trinary (a null one is not)
        mode = "trinary"
    else:
        mode_text = _as_string(doc, "mode", path)
        if mode_text not in ("trinary", "scale", "raw"):
            raise _err(path, "mode", f"{_show(mode_text)} is not one of trinary, scale, raw (map_server refuses it)")
        mode = mode_text  # type: ignore[assignment]

    negate_text = _as_string(doc, "negate", path)
    number = _cpp_int(negate_text)
    if number is not None:  # map_io.cpp:182-186: as<int>, then as<bool>
        negate = number != 0
    elif negate_text in _TRUE:
        negate = True
    elif negate_text in _FALSE:
        negate = False
    else:
        raise _err(path, "negate", f"{_show(negate_text)} is neither a 32-bit integer nor a boolean")

    for key, value in (("free_thresh", free_thresh), ("occupied_thresh", occupied_thresh)):
        if not 0.0 <= value <= 1.0:
            raise _err(path, key, f"{value} is outside 0..1")
    if free_thresh > occupied_thresh or (mode == "scale" and free_thresh == occupied_thresh):
        raise _err(
            path,
            "free_thresh",
            f"{free_thresh} must be below occupied_thresh {occupied_thresh} (thresholds out of order)",
        )

    unknown = tuple(k for k in doc if k not in KNOWN_KEYS) + tuple(odd_keys)
    return MapYaml(
        path=path,
        image=image,
        image_text=image_text,
        resolution=resolution,
        origin=(origin[0], origin[1], origin[2]),
        origin_text=(texts[0], texts[1], texts[2]),
        negate=negate,
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        mode=mode,
        unknown_keys=unknown,
        repeated_keys=tuple((k, tuple(v)) for k, v in repeated.items()),
    )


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
