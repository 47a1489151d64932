"""Direct readers for the few CDR messages a bag check needs (LaserScan, Odometry, TFMessage).

A 1 GB drive is mostly LaserScan. Building a Python object per message (rosbags' deserializer)
costs more than the check itself, so these functions read just the fields the checks use
straight from the little-endian CDR bytes: header stamps and frame ids with ``struct``, the
ranges array as a zero-copy ``numpy.frombuffer`` view. The layouts are the fixed ROS 2 Humble
ones (REP-2003 CDR: 4-byte encapsulation header, then fields aligned to their size relative to
the end of that header). Anything else (big-endian data, ROS 1 bags) returns ``None`` and the
caller falls back to rosbags' deserializer, so a surprise costs speed, never correctness; the
tests compare every field with rosbags' own deserialization.
"""

from __future__ import annotations

import math
import struct
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

__all__ = [
    "Pose2D",
    "ScanView",
    "TfEdge",
    "is_cdr_le",
    "read_odometry",
    "read_scan",
    "read_tf",
    "usable_pose",
    "yaw_of",
]

QUATERNION_NORMALIZATION_TOLERANCE = 10e-3  # tf2 buffer_core.cpp line 63
MAX_POSITION_M = 1e7  # a planar position beyond 10,000 km is no robot's

_U32 = struct.Struct("<I")
_STAMP_LEN = struct.Struct("<iII")  # header.stamp.sec, .nanosec, frame_id length
_SCAN_FIELDS = struct.Struct("<7fI")  # angle_min .. range_max, len(ranges)
_POSE = struct.Struct("<7d")  # position x y z, orientation x y z w


class ScanView(NamedTuple):
    """The LaserScan fields the checks read; ``ranges`` is a read-only view into the message bytes."""

    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_max: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: npt.NDArray[np.float32]


class Pose2D(NamedTuple):
    """A planar pose read from Odometry or a transform: header stamp, frames, x, y, yaw (see :func:`usable_pose`)."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    x: float
    y: float
    yaw: float
    usable: bool = True


class TfEdge(NamedTuple):
    """One transform of a TFMessage, reduced to the plane."""

    stamp_ns: int
    parent: str
    child: str
    x: float
    y: float
    yaw: float
    usable: bool = True  # False: tf2 would ignore it (see usable_pose)


def is_cdr_le(raw: bytes | memoryview) -> bool:
    """Whether ``raw`` starts with the little-endian plain CDR encapsulation header (00 01)."""
    return len(raw) >= 4 and raw[0] == 0 and raw[1] == 1


def usable_pose(position: tuple[float, float, float], rotation: tuple[float, float, float, float]) -> bool:
    """Whether a pose is one tf2 would take: no NaN, a quaternion of norm 1 within 10e-3.

    tf2's BufferCore::setTransform ignores a transform with a NaN value ("TF_NAN_INPUT") or a
    denormalized quaternion ("TF_DENORMALIZED_QUATERNION"), geometry2 tf2/src/buffer_core.cpp lines
    232-262. Positions must also be finite and within MAX_POSITION_M here, since the motion checks
    compute with them (tf2 itself lets an infinite translation through).
    """
    return _usable(position[0], position[1], sum(position) + sum(rotation), sum(q * q for q in rotation))


def _usable(x: float, y: float, total: float, norm2: float) -> bool:
    # total: the sum of the seven values, NaN or inf exactly when one of them is (or it overflows,
    # which only values far beyond MAX_POSITION_M or a unit quaternion do); norm2: |q|^2
    return (
        total - total == 0.0
        and -MAX_POSITION_M <= x <= MAX_POSITION_M
        and -MAX_POSITION_M <= y <= MAX_POSITION_M
        and abs(norm2 - 1.0) < QUATERNION_NORMALIZATION_TOLERANCE
    )


def yaw_of(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw (rotation about z) of a quaternion, radians."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _align(pos: int, n: int) -> int:
    # CDR alignment counts from the end of the 4-byte encapsulation header.
    return 4 + ((pos - 4 + n - 1) & ~(n - 1))


def _header(raw: bytes, pos: int) -> tuple[int, str, int]:
    sec, nsec, slen = _STAMP_LEN.unpack_from(raw, pos)
    start = pos + 12
    frame = raw[start : start + slen - 1].decode() if slen else ""
    return sec * 1_000_000_000 + nsec, frame, start + slen


def read_scan(raw: bytes) -> ScanView | None:
    """Read a sensor_msgs/msg/LaserScan; ``None`` when the bytes are not little-endian CDR."""
    if not is_cdr_le(raw):
        return None
    stamp, frame, pos = _header(raw, 4)
    pos = _align(pos, 4)
    a_min, a_max, a_inc, _t_inc, _scan_t, r_min, r_max, n = _SCAN_FIELDS.unpack_from(raw, pos)
    start = pos + _SCAN_FIELDS.size
    if start + 4 * n > len(raw):  # never trust a length field the bytes cannot hold
        raise ValueError(f"it declares {n} ranges, its {len(raw)} bytes hold at most {max(len(raw) - start, 0) // 4}")
    ranges = np.frombuffer(raw, dtype="<f4", count=n, offset=start)
    return ScanView(stamp, frame, a_min, a_max, a_inc, r_min, r_max, ranges)


def read_odometry(raw: bytes) -> Pose2D | None:
    """Read the header, child frame and planar pose of a nav_msgs/msg/Odometry."""
    if not is_cdr_le(raw):
        return None
    stamp, frame, pos = _header(raw, 4)
    pos = _align(pos, 4)
    (clen,) = _U32.unpack_from(raw, pos)
    child = raw[pos + 4 : pos + 3 + clen].decode() if clen else ""
    pos = _align(pos + 4 + clen, 8)
    x, y, z, qx, qy, qz, qw = _POSE.unpack_from(raw, pos)
    ok = _usable(x, y, x + y + z + qx + qy + qz + qw, qx * qx + qy * qy + qz * qz + qw * qw)
    return Pose2D(stamp, frame, child, x, y, yaw_of(qx, qy, qz, qw), ok)


def read_tf(raw: bytes) -> list[TfEdge] | None:
    """Read every transform of a tf2_msgs/msg/TFMessage, reduced to the plane."""
    if not is_cdr_le(raw):
        return None
    (count,) = _U32.unpack_from(raw, 4)
    pos = 8
    edges: list[TfEdge] = []
    stamp_len, u32, pose = _STAMP_LEN.unpack_from, _U32.unpack_from, _POSE.unpack_from
    for _ in range(count):
        pos = 4 + ((pos + 3 - 4) & ~3)
        sec, nsec, plen = stamp_len(raw, pos)
        start = pos + 12
        parent = raw[start : start + plen - 1].decode() if plen else ""
        pos = 4 + ((start + plen + 3 - 4) & ~3)
        (clen,) = u32(raw, pos)
        child = raw[pos + 4 : pos + 3 + clen].decode() if clen else ""
        pos = 4 + ((pos + 4 + clen + 7 - 4) & ~7)
        x, y, z, qx, qy, qz, qw = pose(raw, pos)
        pos += 56
        ok = _usable(x, y, x + y + z + qx + qy + qz + qw, qx * qx + qy * qy + qz * qz + qw * qw)
        edges.append(TfEdge(sec * 1_000_000_000 + nsec, parent, child, x, y, yaw_of(qx, qy, qz, qw), ok))
    return edges
