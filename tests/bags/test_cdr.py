"""The direct CDR readers agree with rosbags' deserializer field by field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mapkeeper.bags import _cdr
from mapkeeper.bags.reader import BagReader
from tests.bags.conftest import MakeBag
from tests.helpers import shared_path


def _compare(bag_path: Path) -> int:
    checked = 0
    with BagReader(bag_path) as bag:
        for _topic, msgtype, _ns, raw in bag.messages():
            if msgtype == "sensor_msgs/msg/LaserScan":
                m = bag.deserialize(raw, msgtype)
                v = _cdr.read_scan(raw)
                assert v is not None
                assert v.stamp_ns == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                assert v.frame_id == m.header.frame_id
                assert (v.angle_min, v.angle_increment) == (m.angle_min, m.angle_increment)
                assert (v.range_min, v.range_max) == (m.range_min, m.range_max)
                np.testing.assert_array_equal(v.ranges, m.ranges)
            elif msgtype == "nav_msgs/msg/Odometry":
                m = bag.deserialize(raw, msgtype)
                o = _cdr.read_odometry(raw)
                assert o is not None
                assert (o.frame_id, o.child_frame_id) == (m.header.frame_id, m.child_frame_id)
                assert (o.x, o.y) == (m.pose.pose.position.x, m.pose.pose.position.y)
            elif msgtype == "tf2_msgs/msg/TFMessage":
                m = bag.deserialize(raw, msgtype)
                edges = _cdr.read_tf(raw)
                assert edges is not None
                want = [(t.header.frame_id, t.child_frame_id, t.transform.translation.y) for t in m.transforms]
                assert [(e.parent, e.child, e.y) for e in edges] == want
            else:
                continue
            checked += 1
    return checked


def test_generated_bag_fields_match_rosbags(make_bag: MakeBag) -> None:
    bag = make_bag("cdr", duration_s=3.0, frames=("world", "odometry_frame", "robot_base_link"), scan_frame="l")
    assert _compare(bag) > 300


@pytest.mark.parametrize("name", ["comprobo22_macfirst_floor_take_2", "fuse_turtlebot3-converted_mcap_zstd"])
def test_real_bag_fields_match_rosbags(name: str) -> None:
    assert _compare(shared_path(f"data/bags/{name}")) > 1000


def test_yaw_from_quaternion() -> None:
    raw = bytearray(b"\x00\x01\x00\x00") + bytes(200)
    # header stamp 0, frame "" (len 1), child "" (len 1), pose at offset aligned to 8
    raw[12:16] = (1).to_bytes(4, "little")
    raw[20:24] = (1).to_bytes(4, "little")
    pose = np.array([1.5, -2.0, 0.0, 0.0, 0.0, np.sin(0.4), np.cos(0.4)], dtype="<f8").tobytes()
    raw[28:84] = pose
    o = _cdr.read_odometry(bytes(raw))
    assert o is not None
    assert (o.x, o.y) == (1.5, -2.0)
    assert o.yaw == pytest.approx(0.8)


def test_big_endian_falls_back() -> None:
    assert _cdr.read_scan(b"\x00\x00\x00\x00" + bytes(64)) is None
    assert _cdr.read_odometry(b"\x00\x00\x00\x00" + bytes(64)) is None
    assert _cdr.read_tf(b"\x00\x00\x00\x00" + bytes(64)) is None


@pytest.mark.parametrize(
    ("position", "rotation", "usable"),
    [
        ((1.0, 2.0, 0.0), (0.0, 0.0, 0.0, 1.0), True),
        ((1.0, 2.0, 0.0), (0.0, 0.0, 0.7071, 0.7071), True),  # |q|^2 = 0.99998, within tf2's 10e-3
        ((math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), False),  # TF_NAN_INPUT
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, math.nan), False),
        ((math.inf, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), False),
        ((0.0, 0.0, -math.inf), (0.0, 0.0, 0.0, 1.0), False),
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0), False),  # TF_DENORMALIZED_QUATERNION
        ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.02), False),
        ((2e7, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), False),  # beyond MAX_POSITION_M
        ((0.0, -1e300, 0.0), (0.0, 0.0, 0.0, 1.0), False),
    ],
)
def test_usable_pose_follows_tf2(
    position: tuple[float, float, float], rotation: tuple[float, float, float, float], usable: bool
) -> None:
    assert _cdr.usable_pose(position, rotation) is usable
