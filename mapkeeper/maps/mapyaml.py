"""The map_server YAML read as nav2_map_server humble's ``loadMapYaml`` reads it (yaml-cpp 0.7).

map_io.cpp:143-186 loads the file with ``YAML::LoadFile`` and reads each key with
``node[key].as<T>()``. What that means, and what is done here the same way: every scalar is text
converted like yaml-cpp's ``convert<T>`` (a double through istream, an int with base prefixes, a
flexible-case boolean), a null (``~``, empty) is no value, a key given twice means its first value,
and no value deeper than ``origin``'s list is ever built (an alias bomb costs what its text costs).
"""

from __future__ import annotations

import functools
import math
import re
import unicodedata
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from mapkeeper.errors import MapFileError
from mapkeeper.fsutil import NotRegularFile, open_regular

__all__ = ["KNOWN_KEYS", "MapMode", "MapYaml", "read_map_yaml"]

MapMode = Literal["trinary", "scale", "raw"]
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


@functools.cache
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
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())  # one line, whatever the error
        raise MapFileError(f"not valid YAML: {problem}", path=path, line=line) from None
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


def _image(doc: dict[str, _Value], path: Path) -> tuple[str, Path]:
    """(text, path resolved like map_io.cpp:150-157: relative to the YAML's folder, no ~ expansion)."""
    image_text = _as_string(doc, "image", path)
    if image_text == "":
        raise _err(path, "image", "the image tag is empty")
    if "\0" in image_text:
        raise _err(path, "image", f"{_show(image_text)} contains a NUL character: no file has that name")
    control = next((c for c in image_text if unicodedata.category(c) == "Cc"), None)
    if control is not None:
        # a file may have such a name, but it would break every one-line report that names it
        raise _err(path, "image", f"{_show(image_text)} contains the control character U+{ord(control):04X}")
    return image_text, Path(image_text) if image_text.startswith("/") else path.parent / image_text


def _origin(doc: dict[str, _Value], path: Path) -> tuple[tuple[float, float, float], tuple[str, str, str]]:
    """(values, texts) of ``origin``: exactly 3 finite numbers (map_io.cpp:163-168)."""
    if "origin" not in doc:
        raise _err(path, "origin", "missing (map_server requires it)")
    origin_raw = doc["origin"]
    if not isinstance(origin_raw, list) or not all(isinstance(v, str) for v in origin_raw):
        raise _err(path, "origin", "must be a list of 3 numbers [x, y, yaw]")
    texts = [v for v in origin_raw if isinstance(v, str)]
    if len(texts) != 3:
        raise _err(path, "origin", f"value of the 'origin' tag should have 3 elements, not {len(texts)}")
    x, y, yaw = (_scalar_double(v, "origin", path) for v in texts)
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise _err(path, "origin", f"{[x, y, yaw]} must be finite numbers")
    return (x, y, yaw), (texts[0], texts[1], texts[2])


_MODES: dict[str, MapMode] = {"trinary": "trinary", "scale": "scale", "raw": "raw"}


def _mode(doc: dict[str, _Value], path: Path) -> MapMode:
    if "mode" not in doc:  # map_io.cpp:176-178: an absent mode is trinary (a null one is not)
        return "trinary"
    mode_text = _as_string(doc, "mode", path)
    mode = _MODES.get(mode_text)  # map_mode_from_string (map_mode.cpp): exactly these three
    if mode is not None:
        return mode
    raise _err(path, "mode", f"{_show(mode_text)} is not one of trinary, scale, raw (map_server refuses it)")


def _negate(doc: dict[str, _Value], path: Path) -> bool:
    """map_io.cpp:182-186: ``as<int>``, then ``as<bool>``."""
    negate_text = _as_string(doc, "negate", path)
    number = _cpp_int(negate_text)
    if number is not None:
        return number != 0
    if negate_text in _TRUE:
        return True
    if negate_text in _FALSE:
        return False
    raise _err(path, "negate", f"{_show(negate_text)} is neither a 32-bit integer nor a boolean")


def _thresholds(doc: dict[str, _Value], path: Path, mode: MapMode) -> tuple[float, float]:
    """(free_thresh, occupied_thresh), each within 0..1 and in order (beyond Nav2: it would load them)."""
    free_thresh = _as_double(doc, "free_thresh", path)
    occupied_thresh = _as_double(doc, "occupied_thresh", path)
    for key, value in (("free_thresh", free_thresh), ("occupied_thresh", occupied_thresh)):
        if not 0.0 <= value <= 1.0:
            raise _err(path, key, f"{value} is outside 0..1")
    if free_thresh > occupied_thresh or (mode == "scale" and free_thresh == occupied_thresh):
        raise _err(
            path,
            "free_thresh",
            f"{free_thresh} must be below occupied_thresh {occupied_thresh} (thresholds out of order)",
        )
    return free_thresh, occupied_thresh


def read_map_yaml(yaml_path: Path | str) -> MapYaml:
    """Parse and check a map_server YAML the way ``loadMapYaml`` does (plus three sanity checks).

    Every scalar is read as text and converted like yaml-cpp's ``as<T>()``, so
    ``resolution: 5e-2`` or ``negate: yes`` mean what they mean to Nav2, a key given twice
    means its first value (see :func:`_top_level`), and a null (``~``, empty) is refused where
    map_server needs a value. Beyond Nav2, a non-finite or non-positive resolution, non-finite
    origin, thresholds outside 0..1 or ``free_thresh`` above ``occupied_thresh`` are rejected:
    map_server would load such a map and publish nonsense; and an image name with a NUL
    character (no file can have that name; map_server would open the name cut there) or another
    control character (it would inject lines into every report naming the file) is refused.
    The keys are checked in map_io.cpp's order, so the first problem named is Nav2's.
    """
    if str(yaml_path) == "":
        raise MapFileError("map YAML file name is empty")
    path = Path(yaml_path)
    doc, repeated, odd_keys = _top_level(_read_text(path), path)
    image_text, image = _image(doc, path)
    resolution = _as_double(doc, "resolution", path)
    if not math.isfinite(resolution) or resolution <= 0.0:
        raise _err(path, "resolution", f"{resolution} must be a positive number of metres per cell")
    origin, origin_text = _origin(doc, path)
    _as_double(doc, "free_thresh", path)  # map_io.cpp:170-171 reads both before the mode
    _as_double(doc, "occupied_thresh", path)
    mode = _mode(doc, path)
    negate = _negate(doc, path)
    free_thresh, occupied_thresh = _thresholds(doc, path, mode)
    return MapYaml(
        path=path,
        image=image,
        image_text=image_text,
        resolution=resolution,
        origin=origin,
        origin_text=origin_text,
        negate=negate,
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        mode=mode,
        unknown_keys=tuple(k for k in doc if k not in KNOWN_KEYS) + tuple(odd_keys),
        repeated_keys=tuple((k, tuple(v)) for k, v in repeated.items()),
    )
