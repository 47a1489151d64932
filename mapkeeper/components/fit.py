"""How well one laser scan fits the map at a pose: the "scan confirms the pose" score of the seed.

slam_toolbox publishes a pose per processed scan but no score the supervisor could trust, so the ROS 2
backend scores each scan itself: the share of the scan's endpoints (within range) that land on or next
to an occupied cell of the current map. 0.9 is a scan that sits on the walls, under 0.5 one that does
not (a wrong start pose, a kidnapped robot). The map's lookup is built once per *changed* map
(:class:`MapIndex`), never per /map message, which arrives every 5 s unchanged.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mapkeeper.components.backend import Pose

__all__ = ["MapIndex", "scan_fit"]


@dataclass(frozen=True)
class MapIndex:
    """Occupied cells dilated by one cell, as a boolean grid (row 0 = bottom), plus its geometry."""

    near_wall: npt.NDArray[np.bool_]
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
        return cls(near, float(resolution), origin, key)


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
    """Share of valid endpoints near a wall; None when the scan has no valid reading."""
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
    hits = np.zeros(r.size, dtype=bool)
    hits[inside] = index.near_wall[j[inside], i[inside]]
    return float(hits.mean())
