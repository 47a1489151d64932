"""Decoders for the messages `bag check` reads, bound to one open bag.

ROS 2 payloads go through the CDR fast path of :mod:`._cdr` (no Python object per message);
ROS 1 bags and anything the fast path does not recognise (big-endian CDR) fall back to rosbags'
deserializer through :meth:`BagReader.deserialize`, so a surprise costs speed, never correctness.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np

from mapkeeper.bags import _cdr
from mapkeeper.bags.reader import BagReader
from mapkeeper.errors import BagError

__all__ = [
    "BATTERY",
    "LASER_SCAN",
    "MAX_BEAMS",
    "ODOMETRY",
    "STRING",
    "TF_MESSAGE",
    "TF_TYPES",
    "Decoders",
]

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TYPES = {TF_MESSAGE, "tf/msg/tfMessage"}  # the second: ROS 1 bags recorded before tf2
STRING = "std_msgs/msg/String"
BATTERY = "sensor_msgs/msg/BatteryState"

MAX_BEAMS = 100_000
"""Beams per LaserScan read at most. Real 2D lidars give a few thousand (an RPLIDAR A1 360, an
Hokuyo UST-10LX 1081, a SICK LMS4000 4320); a scan of more is a broken or hostile bag, and refusing
it keeps memory bounded (the scan statistics hold blocks of scans)."""

_MALFORMED = (struct.error, ValueError, IndexError, OverflowError)  # UnicodeDecodeError is a ValueError


def _stamp_ns(header: Any) -> int:
    stamp = header.stamp
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


class Decoders:
    """The checks' view of each message type they read, for one open bag."""

    def __init__(self, bag: BagReader) -> None:
        self._bag = bag
        self._cdr = bag.ros2

    def _malformed(self, msgtype: str, exc: Exception) -> BagError:
        return BagError(f"cannot decode a {msgtype} message: {exc or type(exc).__name__}", path=self._bag.path)

    def scan(self, raw: bytes) -> _cdr.ScanView:
        """A sensor_msgs/msg/LaserScan: header, angles, limits and the ranges (at most MAX_BEAMS)."""
        try:
            view = _cdr.read_scan(raw) if self._cdr else None
        except _MALFORMED as exc:
            raise self._malformed(LASER_SCAN, exc) from None
        if view is None:
            view = self._scan_of(self._bag.deserialize(raw, LASER_SCAN))
        if view.ranges.shape[0] > MAX_BEAMS:
            raise BagError(
                f"a LaserScan of {view.ranges.shape[0]} beams: no lidar gives that many (read up to {MAX_BEAMS})",
                path=self._bag.path,
            )
        return view

    @staticmethod
    def _scan_of(m: Any) -> _cdr.ScanView:
        """The checks' view of a LaserScan rosbags deserialized."""
        return _cdr.ScanView(
            _stamp_ns(m.header),
            m.header.frame_id,
            m.angle_min,
            m.angle_max,
            m.angle_increment,
            m.range_min,
            m.range_max,
            np.asarray(m.ranges, dtype=np.float32),
        )

    def odometry(self, raw: bytes) -> _cdr.Pose2D:
        """A nav_msgs/msg/Odometry reduced to its frames and planar pose."""
        try:
            pose = _cdr.read_odometry(raw) if self._cdr else None
        except _MALFORMED as exc:
            raise self._malformed(ODOMETRY, exc) from None
        if pose is not None:
            return pose
        m = self._bag.deserialize(raw, ODOMETRY)
        p, q = m.pose.pose.position, m.pose.pose.orientation
        usable = _cdr.usable_pose((p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
        yaw = _cdr.yaw_of(q.x, q.y, q.z, q.w)
        return _cdr.Pose2D(_stamp_ns(m.header), m.header.frame_id, m.child_frame_id, p.x, p.y, yaw, usable)

    def tf(self, raw: bytes, msgtype: str) -> list[_cdr.TfEdge]:
        """Every transform of a TF message (tf2 or ROS 1 tf), reduced to the plane."""
        try:
            edges = _cdr.read_tf(raw) if self._cdr and msgtype == TF_MESSAGE else None
        except _MALFORMED as exc:
            raise self._malformed(msgtype, exc) from None
        if edges is not None:
            return edges
        out = []
        for t in self._bag.deserialize(raw, msgtype).transforms:
            tr, q = t.transform.translation, t.transform.rotation
            yaw = _cdr.yaw_of(q.x, q.y, q.z, q.w)
            ok = _cdr.usable_pose((tr.x, tr.y, tr.z), (q.x, q.y, q.z, q.w))
            out.append(_cdr.TfEdge(_stamp_ns(t.header), t.header.frame_id, t.child_frame_id, tr.x, tr.y, yaw, ok))
        return out

    def string(self, raw: bytes) -> str:
        """The text of a std_msgs/msg/String."""
        return str(self._bag.deserialize(raw, STRING).data)

    def battery_status(self, raw: bytes) -> int:
        """power_supply_status of a sensor_msgs/msg/BatteryState."""
        return int(self._bag.deserialize(raw, BATTERY).power_supply_status)
