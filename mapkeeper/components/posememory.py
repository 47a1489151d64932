"""Pose memory: last_pose.json (rewritten while the pose is confirmed) and home_pose.json (set by hand).

The start pose is the last confirmed pose, else home, else (0.0, 0.0, 0.0): the seed's rule, because
a wrong start pose spoils the graph (doubled walls) and the last confirmed pose is the best guess of
where a robot that was switched off still stands. Files are written atomically (a torn last_pose.json
would lose the start pose on the next boot).

File format (both files; readers also accept ``{"pose": [x, y, yaw]}``)::

    {"x": -0.261, "y": 0.18, "yaw": 0.2461, "yaw_deg": 14.1, "fit": 0.82, "t": 1791301159.5, "frame": "map"}

``yaw`` is in radians; ``yaw_deg`` is only for people reading the file. ``map_identity`` (written by
the supervisor) names the map the pose was confirmed on; home_pose.json carries its identity in the
store's ``home_pose.json.mapid`` sidecar (``mapkeeper maps stamp``). A pose made for another map
identity is refused as a start pose: after a remap the map frame is new and the old pose would place
the robot wrongly, which is how a graph gets doubled walls. A pose without any identity (the seed's
hand-written home_pose.json) is still used, with a warning.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable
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


def _embedded_identity(path: Path) -> str | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    ident = data.get("map_identity") if isinstance(data, dict) else None
    return str(ident) if ident else None


def start_pose(
    maps_dir: Path,
    last_pose: str,
    home_pose: str,
    *,
    kept_identity: str | None = None,
    identity_of: Callable[[Path], str | None] | None = None,
) -> tuple[Pose, str]:
    """The start pose and where it came from: last_pose.json, then home_pose.json, then the origin.

    With ``kept_identity`` (the kept map's identity), a pose file whose identity (embedded
    ``map_identity``, else ``identity_of(path)``: the store's sidecar) names another map is skipped.
    """
    for name in (last_pose, home_pose):
        path = maps_dir / name
        p = read_pose_file(path)
        if p is None:
            continue
        if kept_identity is not None:
            ident = _embedded_identity(path) or (identity_of(path) if identity_of is not None else None)
            if ident is None:
                log.warning("%s: no map identity; used as made for the kept map %s", path, kept_identity)
            elif ident != kept_identity:
                log.warning(
                    "%s: made for map %s, but the kept map is %s (a new map has its own frame): not used as "
                    "the start pose",
                    path,
                    ident,
                    kept_identity,
                )
                continue
        return p, name
    return Pose(0.0, 0.0, 0.0), "default (0.0, 0.0, 0.0)"


def write_last_pose(path: Path, pose: Pose, *, fit: float, t: float, identity: str | None = None) -> None:
    """Rewrite last_pose.json atomically (with the kept map's identity when known)."""
    record = {
        "x": round(float(pose.x), 4),
        "y": round(float(pose.y), 4),
        "yaw": round(float(pose.yaw), 4),
        "yaw_deg": round(math.degrees(pose.yaw), 1),
        "fit": round(float(fit), 3),
        "t": round(float(t), 1),
        "frame": "map",
    }
    if identity:
        record["map_identity"] = identity
    atomic_write_text(path, json.dumps(record) + "\n")
