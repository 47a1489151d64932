"""How well one laser scan fits the map at a pose: the "scan confirms the pose" score of the seed.

slam_toolbox publishes a pose per processed scan but no score the supervisor could trust, so the ROS 2
backend scores each scan itself: of the scan's endpoints (within range) that land on a cell the map
knows, the share on or next to an occupied cell. 0.9 is a scan that sits on the walls, under 0.5 one
that does not (a wrong start pose, a kidnapped robot: its endpoints land on known free floor).
Endpoints on unknown cells say nothing either way: while mapping, the robot sees walls /map shows only
after its next update (every map_update_interval), and counting them as misses called a good pose lost
on the real TurtleBot4 drive. Fewer than :data:`MIN_KNOWN` known endpoints (and under a fifth of the
valid ones) is no score at all. The map's lookup is built once per *changed* map (:class:`MapIndex`),
never per /map message, which arrives every 5 s unchanged.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mapkeeper.components.backend import Pose

__all__ = ["MIN_KNOWN", "MapIndex", "scan_fit"]

MIN_KNOWN = 20


@dataclass(frozen=True)
class MapIndex:
    """Occupied cells dilated by one cell, and the known cells, as boolean grids (row 0 = bottom)."""

    near_wall: npt.NDArray[np.bool_]
    known: npt.NDArray[np.bool_]
    resolution: float
    origin: tuple[float, float, float]
    key: tuple[object, ...]

    @staticmethod
    def key_of(
        width: int, height: int, resolution: float, origin: tuple[float, float, float], data: bytes
    ) -> tuple[object, ...]:
        """A cheap identity of a map message (geometry + crc32 of the cells): equal key, same map."""
        return (width, height, resolution, origin, zlib.crc32(data))

    @classmethod
    def build(
        cls,
        data: npt.NDArray[np.int8],
        resolution: float,
        origin: tuple[float, float, float],
        key: tuple[object, ...] = (),
    ) -> MapIndex:
        """Index an occupancy grid (int8, 0..100, -1 unknown)."""
        occ = data >= 65
        near = occ.copy()
        near[1:, :] |= occ[:-1, :]
        near[:-1, :] |= occ[1:, :]
        near[:, 1:] |= occ[:, :-1]
        near[:, :-1] |= occ[:, 1:]
        return cls(near, (data >= 0) | near, float(resolution), origin, key)


def scan_fit(
    index: MapIndex,
    pose: Pose,
    ranges: Sequence[float] | npt.NDArray[np.float32],
    *,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
) -> float | None:
    """Share of the endpoints on known cells that are near a wall; None when too few are on known cells."""
    r = np.asarray(ranges, dtype=np.float64)
    ang = angle_min + angle_increment * np.arange(r.size)
    ok = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    if not ok.any():
        return None
    r, ang = r[ok], ang[ok] + pose.yaw
    ox, oy, oyaw = index.origin
    wx = pose.x + r * np.cos(ang) - ox
    wy = pose.y + r * np.sin(ang) - oy
    if oyaw:
        c, s = math.cos(-oyaw), math.sin(-oyaw)
        wx, wy = c * wx - s * wy, s * wx + c * wy
    i = np.floor(wx / index.resolution).astype(np.int64)
    j = np.floor(wy / index.resolution).astype(np.int64)
    h, w = index.near_wall.shape
    inside = (i >= 0) & (i < w) & (j >= 0) & (j < h)
    ii, jj = i[inside], j[inside]
    known = index.known[jj, ii]
    n_known = int(known.sum())
    if n_known < MIN_KNOWN and n_known < 0.2 * r.size:
        return None
    return float(index.near_wall[jj, ii][known].sum()) / n_known
