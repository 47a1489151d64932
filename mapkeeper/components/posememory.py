"""Pose memory: last_pose.json (rewritten while the pose is confirmed) and home_pose.json (set by hand).

The start pose is the last confirmed pose, else home, else (0.0, 0.0, 0.0): the seed's rule, because
a wrong start pose spoils the graph (doubled walls) and the last confirmed pose is the best guess of
where a robot that was switched off still stands. Files are written atomically (a torn last_pose.json
would lose the start pose on the next boot).

File format (both files; readers also accept ``{"pose": [x, y, yaw]}``)::

    {"x": -0.261, "y": 0.18, "yaw": 0.2461, "yaw_deg": 14.1, "fit": 0.82, "t": 1791301159.5, "frame": "map"}

``yaw`` is in radians; ``yaw_deg`` is only for people reading the file.
"""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path

from mapkeeper.components.backend import Pose
from mapkeeper.fsutil import atomic_write_text

__all__ = ["read_pose_file", "start_pose", "write_last_pose"]

log = logging.getLogger(__name__)


def read_pose_file(path: Path) -> Pose | None:
    """The pose in ``path``, or None when it is absent or unreadable (a warning names the file and why)."""
    try:
        raw = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        log.warning("%s: cannot read: %s", path, exc)
        return None
    try:
        data = json.loads(raw)
        if isinstance(data, dict) and "pose" in data:
            x, y, yaw = (float(v) for v in data["pose"])
        elif isinstance(data, dict):
            x, y, yaw = float(data["x"]), float(data["y"]), float(data["yaw"])
        else:
            x, y, yaw = (float(v) for v in data)
    except (ValueError, KeyError, TypeError) as exc:
        log.warning("%s: not a pose (%s: %s); ignored", path, type(exc).__name__, exc)
        return None
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        log.warning("%s: pose has a non-finite value; ignored", path)
        return None
    return Pose(x, y, yaw)


def start_pose(maps_dir: Path, last_pose: str, home_pose: str) -> tuple[Pose, str]:
    """The start pose and where it came from: last_pose.json, then home_pose.json, then the origin."""
    for name in (last_pose, home_pose):
        p = read_pose_file(maps_dir / name)
        if p is not None:
            return p, name
    return Pose(0.0, 0.0, 0.0), "default (0.0, 0.0, 0.0)"


def write_last_pose(path: Path, pose: Pose, *, fit: float, t: float) -> None:
    """Rewrite last_pose.json atomically."""
    record = {
        "x": round(float(pose.x), 4),
        "y": round(float(pose.y), 4),
        "yaw": round(float(pose.yaw), 4),
        "yaw_deg": round(math.degrees(pose.yaw), 1),
        "fit": round(float(fit), 3),
        "t": round(float(t), 1),
        "frame": "map",
    }
    atomic_write_text(path, json.dumps(record) + "\n")
