"""`mapkeeper bag map`: an OccupancyGrid recorded in a bag, written as a map_server map.

The grid is written through :func:`mapkeeper.maps.save_map`, i.e. exactly as Nav2's map_saver
writes it (trinary: 254 free, 0 occupied, 205 unknown; row 0 of the grid is the bottom image row),
with the safe free_thresh 0.196 by default so that map_server reloads unknown cells as unknown.
The bag is streamed and only the raw bytes of the newest eligible grid are kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from mapkeeper.bags._cdr import yaw_of
from mapkeeper.bags.reader import BagReader
from mapkeeper.errors import BagError, UsageError

if TYPE_CHECKING:
    from mapkeeper.maps import OccupancyMap

__all__ = ["MapExport", "export_map", "parse_at"]

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
ABSOLUTE_AFTER_S = 1e9


@dataclass(frozen=True)
class MapExport:
    """What `bag map` wrote and which grid it took."""

    yaml_path: Path
    image_path: Path
    width: int
    height: int
    resolution: float
    origin: tuple[float, float, float]
    bag_time_ns: int
    offset_s: float
    index: int
    count: int
    warnings: tuple[str, ...] = ()  # what save_map says about the written files

    def to_json(self) -> dict[str, Any]:
        """The export as a JSON-ready document."""
        return {
            "yaml": str(self.yaml_path),
            "image": str(self.image_path),
            "width": self.width,
            "height": self.height,
            "resolution": self.resolution,
            "origin": list(self.origin),
            "bag_time_ns": self.bag_time_ns,
            "offset_s": self.offset_s,
            "index": self.index,
            "count": self.count,
            "warnings": list(self.warnings),
        }


def parse_at(text: str) -> float | None:
    """``last`` -> None, else seconds from the bag start (>= 0); UsageError otherwise."""
    if text == "last":
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--at {text!r}: expected 'last' or seconds from the bag start") from None
    if not math.isfinite(value) or value < 0:
        raise UsageError(f"--at {text!r}: seconds from the bag start must be finite and >= 0")
    return value


def _float32_value(x: float) -> float:
    """The shortest decimal that is the same float32 (MapMetaData.resolution is float32: 0.05, not 0.0500000007)."""
    import numpy as np

    return float(np.format_float_positional(np.float32(x), unique=True, trim="-"))


def export_map(
    bag_path: Path,
    out: Path,
    *,
    topic: str = "/map",
    at: float | None = None,
    image_format: Literal["pgm", "png"] = "pgm",
    mode: Literal["trinary", "scale", "raw"] = "trinary",
    free_thresh: float = 0.196,
    occupied_thresh: float = 0.65,
) -> MapExport:
    """Write the newest grid on ``topic`` (at or before ``at`` seconds from the bag start) as ``out``.yaml + image.

    The grid is checked before anything is written: a resolution that is not finite and > 0, an
    origin that is not finite, or data that does not hold width x height cells refuse the export
    (BagError naming the message and the field), as map_server could not load such a map.
    """
    from mapkeeper.maps import save_map

    if out.suffix in (".yaml", ".yml", ".pgm", ".png"):
        out = out.with_suffix("")
    with BagReader(bag_path) as bag:
        pick = _pick(bag, topic, at)
        msg = bag.deserialize(pick.raw, OCCUPANCY_GRID)
        offset_s = round((pick.ns - bag.start_ns) / 1e9, 3)
    label = f"{topic} message {pick.index + 1} of {pick.count} (at {offset_s:.3f} s)"
    grid = _grid(msg, label, bag_path)
    yaml_path, image_path, warnings = save_map(
        grid,
        out,
        image_format=image_format,
        mode=mode,
        free_thresh=free_thresh,
        occupied_thresh=occupied_thresh,
        make_parents=True,  # the CLI's output-path rule (fsutil)
    )
    height, width = grid.data.shape
    return MapExport(
        yaml_path,
        image_path,
        width,
        height,
        grid.resolution,
        grid.origin,
        pick.ns,
        offset_s,
        pick.index,
        pick.count,
        warnings,
    )


@dataclass(frozen=True)
class _Pick:
    """The chosen grid message: bag time, raw bytes, its index among the topic's messages, and their count."""

    ns: int
    raw: bytes
    index: int
    count: int


def _pick(bag: BagReader, topic: str, at: float | None) -> _Pick:
    """The newest message on ``topic`` at or before ``at`` (None: the last one)."""
    infos = {t.topic: t for t in bag.topics()}
    grids = sorted(t for t, i in infos.items() if i.msgtype == OCCUPANCY_GRID)
    info = infos.get(topic)
    if info is None:
        have = ", ".join(grids) if grids else "none"
        raise BagError(f"no topic {topic} in this bag (OccupancyGrid topics: {have})", path=bag.path)
    if info.msgtype != OCCUPANCY_GRID:
        raise BagError(f"{topic} is {info.msgtype}, not {OCCUPANCY_GRID}", path=bag.path)
    if not info.known:
        why = f": {info.problem}" if info.problem else ""
        raise BagError(f"{topic}: type {info.msgtype} is unknown to this bag and the Humble typestore{why}")
    # an --at beyond 1e9 s (2001) is an absolute bag time (epoch seconds), else seconds from the start
    limit = None if at is None else round(at * 1e9) + (0 if at >= ABSOLUTE_AFTER_S else bag.start_ns)
    chosen: tuple[int, bytes] | None = None
    index = count = 0
    first_ns: int | None = None
    for _topic, _type, ns, raw in bag.messages({topic}):
        first_ns = ns if first_ns is None else first_ns
        count += 1
        if limit is None or ns <= limit:
            chosen, index = (ns, raw), count - 1
    if chosen is None:
        if first_ns is None or at is None:
            raise BagError(f"{topic} has no messages", path=bag.path)
        raise BagError(
            f"no map on {topic} at or before {at:g} s; the first is at {(first_ns - bag.start_ns) / 1e9:.3f} s",
            path=bag.path,
        )
    return _Pick(chosen[0], chosen[1], index, count)


def _grid(msg: Any, label: str, path: Path) -> OccupancyMap:
    """The message's grid in Nav2 order, refused (BagError naming ``label`` and the field) when unusable."""
    import numpy as np

    from mapkeeper.maps import OccupancyMap

    width, height = int(msg.info.width), int(msg.info.height)
    data = np.asarray(msg.data, dtype=np.int8)
    if width <= 0 or height <= 0 or data.size != width * height:
        raise BagError(f"{label}: grid data has {data.size} cells, info says {width} x {height}", path=path)
    resolution = _float32_value(float(msg.info.resolution))
    if not math.isfinite(resolution) or resolution <= 0:
        raise BagError(f"{label}: info.resolution is {resolution}: a map needs a finite cell size > 0 m", path=path)
    o, q = msg.info.origin.position, msg.info.origin.orientation
    for name, value in (("x", o.x), ("y", o.y)):
        if not math.isfinite(value):
            raise BagError(f"{label}: info.origin.position.{name} is {value}: not a finite position", path=path)
    yaw = yaw_of(q.x, q.y, q.z, q.w)
    if not math.isfinite(yaw):
        raise BagError(f"{label}: info.origin.orientation {q.x, q.y, q.z, q.w} is not a finite rotation", path=path)
    return OccupancyMap(data=data.reshape(height, width), resolution=resolution, origin=(o.x, o.y, yaw))
