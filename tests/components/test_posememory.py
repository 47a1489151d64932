"""Pose memory: last_pose.json, then home_pose.json, then the origin; atomic rewrites."""

from __future__ import annotations

import json
import math
from pathlib import Path

from mapkeeper.components.backend import Pose
from mapkeeper.components.posememory import read_pose_file, start_pose, write_last_pose
from tests.helpers import build_file_tree


def test_start_pose_prefers_last_then_home_then_origin(tmp_path: Path) -> None:
    assert start_pose(tmp_path, "last_pose.json", "home_pose.json") == (Pose(0.0, 0.0, 0.0), "default (0.0, 0.0, 0.0)")
    build_file_tree(tmp_path, {"home_pose.json": '{"x": -0.17, "y": 0.07, "yaw": 0.0}'})
    assert start_pose(tmp_path, "last_pose.json", "home_pose.json") == (Pose(-0.17, 0.07, 0.0), "home_pose.json")
    write_last_pose(tmp_path / "last_pose.json", Pose(1.288, -0.742, math.radians(-157.2)), fit=0.86, t=1.0)
    pose, source = start_pose(tmp_path, "last_pose.json", "home_pose.json")
    assert source == "last_pose.json"
    assert pose.distance_to(Pose(1.288, -0.742, 0.0)) < 1e-9
    assert abs(math.degrees(pose.yaw) + 157.2) < 0.01


def test_the_start_pose_is_floats_even_from_integers(tmp_path: Path) -> None:
    build_file_tree(tmp_path, {"home_pose.json": "[0, 0, 0]"})
    pose, _ = start_pose(tmp_path, "last_pose.json", "home_pose.json")
    assert all(type(v) is float for v in pose.as_list()), "map_start_pose: [0, 0, 0] kills the node"


def test_a_corrupt_last_pose_falls_back_to_home(tmp_path: Path) -> None:
    build_file_tree(
        tmp_path,
        {"last_pose.json": '{"x": 1.0, "y":', "home_pose.json": '{"pose": [-0.17, 0.07, 0.1]}'},
    )
    assert start_pose(tmp_path, "last_pose.json", "home_pose.json")[1] == "home_pose.json"
    (tmp_path / "last_pose.json").write_text('{"x": NaN, "y": 0, "yaw": 0}')
    assert read_pose_file(tmp_path / "last_pose.json") is None


def test_write_is_atomic_and_leaves_no_temp_files(tmp_path: Path) -> None:
    target = tmp_path / "last_pose.json"
    for i in range(5):
        write_last_pose(target, Pose(float(i), 0.0, 0.0), fit=0.9, t=float(i))
    assert [p.name for p in tmp_path.iterdir()] == ["last_pose.json"]
    doc = json.loads(target.read_text())
    assert doc["x"] == 4.0 and doc["frame"] == "map" and doc["fit"] == 0.9


def test_a_pose_made_for_another_map_is_not_a_start_pose(tmp_path: Path) -> None:
    """After a remap the frame is new: the old last pose / home pose would place the robot wrongly."""
    write_last_pose(tmp_path / "last_pose.json", Pose(1.0, 2.0, 0.5), fit=0.9, t=1.0, identity="room_20260928@aaa")
    (tmp_path / "home_pose.json").write_text('{"x": -0.17, "y": 0.07, "yaw": 0.0}')
    sidecars = {tmp_path / "home_pose.json": "room_20260928@aaa"}

    same = start_pose(
        tmp_path, "last_pose.json", "home_pose.json", kept_identity="room_20260928@aaa", identity_of=sidecars.get
    )
    assert same == (Pose(1.0, 2.0, 0.5), "last_pose.json")

    # a new map: both files were made in the old frame, so the robot starts at the origin
    other = start_pose(
        tmp_path, "last_pose.json", "home_pose.json", kept_identity="remap_20261010@bbb", identity_of=sidecars.get
    )
    assert other == (Pose(0.0, 0.0, 0.0), "default (0.0, 0.0, 0.0)")

    # home re-stamped for the new map is used again; an unstamped home (the seed's) is used too
    sidecars[tmp_path / "home_pose.json"] = "remap_20261010@bbb"
    restamped = start_pose(
        tmp_path, "last_pose.json", "home_pose.json", kept_identity="remap_20261010@bbb", identity_of=sidecars.get
    )
    assert restamped[1] == "home_pose.json"
    sidecars.clear()
    unstamped = start_pose(
        tmp_path, "last_pose.json", "home_pose.json", kept_identity="remap_20261010@bbb", identity_of=sidecars.get
    )
    assert unstamped[1] == "home_pose.json"


def test_last_pose_records_the_map_identity(tmp_path: Path) -> None:
    write_last_pose(tmp_path / "last_pose.json", Pose(0.0, 0.0, 0.0), fit=0.8, t=2.0, identity="room@123")
    assert json.loads((tmp_path / "last_pose.json").read_text())["map_identity"] == "room@123"
