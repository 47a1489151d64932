"""The recorded TF tree: poses along static links, and whether two frames are connected."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import NamedTuple

__all__ = ["Planar", "StaticParent", "sensor_mount", "share_root"]

Planar = tuple[float, float, float]
"""A planar pose or transform: x, y, yaw."""


class StaticParent(NamedTuple):
    """A frame's parent on /tf_static and the frame's pose in it."""

    parent: str
    pose: Planar


def _pose_in_root(frame: str, parents: Mapping[str, StaticParent]) -> tuple[str, Planar]:
    """Walk static links up from ``frame``; return the root frame and ``frame``'s pose in it."""
    x, y, yaw = 0.0, 0.0, 0.0
    seen = {frame}
    while frame in parents:
        parent, (px, py, pyaw) = parents[frame]
        c, s = math.cos(pyaw), math.sin(pyaw)
        x, y, yaw = px + c * x - s * y, py + s * x + c * y, pyaw + yaw
        frame = parent
        if frame in seen:
            break
        seen.add(frame)
    return frame, (x, y, yaw)


def sensor_mount(base: str, sensor: str, parents: Mapping[str, StaticParent]) -> Planar | None:
    """The sensor frame's pose in the base frame from static links, or None when they are not connected."""
    root_b, pb = _pose_in_root(base, parents)
    root_s, ps = _pose_in_root(sensor, parents)
    if root_b != root_s:
        return None
    c, s = math.cos(pb[2]), math.sin(pb[2])
    dx, dy = ps[0] - pb[0], ps[1] - pb[1]
    return c * dx + s * dy, -s * dx + c * dy, ps[2] - pb[2]


def share_root(a: str, b: str, links: Iterable[tuple[str, str]]) -> bool:
    """Whether frames ``a`` and ``b`` share a root in the recorded TF tree (``links``: parent, child)."""
    parent_of = {child: parent for (parent, child) in links}

    def root(f: str) -> str:
        seen = {f}
        while f in parent_of and parent_of[f] not in seen:
            f = parent_of[f]
            seen.add(f)
        return f

    return root(a) == root(b)
