"""Broken and hostile bags: exit 2 with one line naming the message and the field, nothing written (issue 14)."""

from __future__ import annotations

import math
import resource
import shutil
import sqlite3
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mapkeeper.bags import _cdr
from mapkeeper.bags.collect import ScanStats
from mapkeeper.bags.decode import MAX_BEAMS
from tests.bags.bagwriter import START_NS, TS, Drive, occupancy_grid, write_drive, write_map_bag
from tests.bags.conftest import MakeBag
from tests.helpers import run_cli


def _one_line_error(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: ")
    return lines[0]


def _tampered(make_bag: MakeBag, tmp_path: Path, sql: str, *args: Any) -> Path:
    bag = tmp_path / "bag"
    shutil.copytree(make_bag("plain-short", duration_s=2.0), bag)
    with sqlite3.connect(next(bag.glob("*.db3"))) as con:
        con.execute(sql, args)
    return bag


# --- 14.10: a text timestamp in a sqlite row ---------------------------------------------------------


@pytest.mark.parametrize(("value", "shown"), [("abc", "str 'abc'"), (1.5, "float 1.5")])
def test_a_timestamp_that_is_no_integer_is_named(make_bag: MakeBag, tmp_path: Path, value: object, shown: str) -> None:
    bag = _tampered(make_bag, tmp_path, "UPDATE messages SET timestamp=? WHERE id=5", value)
    for target in (bag, next(bag.glob("*.db3"))):
        r = run_cli("bag", "check", target)
        assert r.code == 2, r.err
        line = _one_line_error(r.err)
        assert f"message's timestamp is {shown} (the sqlite3 messages.timestamp column)" in line


def test_every_timestamp_text_is_named_at_open(make_bag: MakeBag, tmp_path: Path) -> None:
    # rosbags fails while opening (start time = int - str); the cause is looked up in the file
    bag = _tampered(make_bag, tmp_path, "UPDATE messages SET timestamp='abc'")
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    line = _one_line_error(r.err)
    assert "cannot read this bag: " in line
    assert "messages row 1: timestamp is text 'abc', not an integer (bag time, ns)" in line


def test_message_data_that_is_text_is_named(make_bag: MakeBag, tmp_path: Path) -> None:
    bag = _tampered(make_bag, tmp_path, "UPDATE messages SET data='hello' WHERE id=5")
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    assert "message's data is str 'hello' (the sqlite3 messages.data column)" in _one_line_error(r.err)


# --- 14.10: a LaserScan of 30 M beams ----------------------------------------------------------------


def _scan(beams: int) -> Any:
    t = TS.types
    return t["sensor_msgs/msg/LaserScan"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=1, nanosec=0), frame_id="laser"),
        angle_min=-math.pi,
        angle_max=math.pi,
        angle_increment=2 * math.pi / beams,
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.1,
        range_max=10.0,
        ranges=np.ones(beams, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def _limit_memory() -> None:
    # 28.6 GiB was asked for before: with the address space capped a regression fails loudly
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))


def test_a_scan_of_30_million_beams_is_refused_in_bounded_memory(tmp_path: Path) -> None:
    import subprocess
    import sys

    from rosbags.rosbag2 import Writer

    from tests.helpers import REPO

    bag = tmp_path / "huge"
    with Writer(bag, version=8) as writer:
        conn = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=TS)
        writer.write(conn, START_NS, TS.serialize_cdr(_scan(30_000_000), "sensor_msgs/msg/LaserScan"))
    proc = subprocess.run(
        [sys.executable, "-m", "mapkeeper", "bag", "check", str(bag)],
        capture_output=True,
        text=True,
        cwd=REPO,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"},
        preexec_fn=_limit_memory,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    line = _one_line_error(proc.stderr)
    assert (
        f"/scan message 1 at 0.000 s: a LaserScan of 30000000 beams: no lidar gives that many (read up to {MAX_BEAMS})"
        in line
    )


def test_a_beam_count_the_bytes_cannot_hold_is_refused(make_bag: MakeBag, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(make_bag("plain-short", duration_s=2.0), bag)
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:
        rid, raw = con.execute(
            "SELECT messages.id, data FROM messages JOIN topics ON topic_id=topics.id WHERE name='/scan' LIMIT 1"
        ).fetchone()
        _stamp, _frame, pos = _cdr._header(raw, 4)
        count_at = _cdr._align(pos, 4) + 28  # after angle_min .. range_max
        inflated = bytearray(raw)
        struct.pack_into("<I", inflated, count_at, 30_000_000)
        con.execute("UPDATE messages SET data=? WHERE id=?", (bytes(inflated), rid))
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    line = _one_line_error(r.err)
    assert "/scan message 1 at 0.000 s: cannot decode a sensor_msgs/msg/LaserScan message:" in line
    assert f"it declares 30000000 ranges, its {len(raw)} bytes hold at most" in line


def test_scan_blocks_stay_small_for_many_beams() -> None:
    stats = ScanStats()
    for beams in (360, MAX_BEAMS):
        view = _cdr.read_scan(bytes(TS.serialize_cdr(_scan(beams), "sensor_msgs/msg/LaserScan")))
        assert view is not None
        stats.add(view)
        assert stats._buf.nbytes <= max(ScanStats.BLOCK_BYTES, ScanStats.BLOCK * 4 * 360)
    summary = stats.summary("/scan")
    assert summary.readings == 360 + MAX_BEAMS
    assert summary.count == 2


def test_a_frame_id_that_is_not_utf8_is_named(make_bag: MakeBag, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    shutil.copytree(make_bag("plain-short", duration_s=2.0), bag)
    with sqlite3.connect(next(bag.glob("*.db3"))) as con:
        rid, raw = con.execute(
            "SELECT messages.id, data FROM messages JOIN topics ON topic_id=topics.id WHERE name='/odom' LIMIT 1"
        ).fetchone()
        broken = bytearray(raw)
        broken[16] = 0xFF  # first byte of header.frame_id ("odom")
        con.execute("UPDATE messages SET data=? WHERE id=?", (bytes(broken), rid))
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    assert "/odom message 1 at 0.000 s: cannot decode a nav_msgs/msg/Odometry message: 'utf-8' codec" in (
        _one_line_error(r.err)
    )


# --- 14.11: bag map refuses a grid map_server could not load ----------------------------------------


@pytest.mark.parametrize(
    ("resolution", "origin", "field"),
    [
        (float("nan"), (0.0, 0.0, 0.0), "info.resolution is nan"),
        (-0.05, (0.0, 0.0, 0.0), "info.resolution is -0.05"),
        (0.0, (0.0, 0.0, 0.0), "info.resolution is 0.0"),
        (float("inf"), (0.0, 0.0, 0.0), "info.resolution is inf"),
        (0.05, (float("nan"), 0.0, 0.0), "info.origin.position.x is nan"),
        (0.05, (0.0, float("inf"), 0.0), "info.origin.position.y is inf"),
    ],
)
def test_bag_map_refuses_an_unusable_grid(
    tmp_path: Path, resolution: float, origin: tuple[float, float, float], field: str
) -> None:
    grids = [
        (START_NS + k * 10**9, occupancy_grid(np.zeros((4, 5), np.int8), 0.05, (0, 0, 0), START_NS)) for k in (0, 1)
    ]
    grids.append((START_NS + 2 * 10**9, occupancy_grid(np.zeros((4, 5), np.int8), resolution, origin, START_NS)))
    bag = write_map_bag(tmp_path / "bag", grids)
    r = run_cli("bag", "map", bag, "-o", tmp_path / "out" / "m")
    assert r.code == 2
    line = _one_line_error(r.err)
    assert f"/map message 3 of 3 (at 2.000 s): {field}" in line
    assert not list(tmp_path.glob("out/*"))  # nothing written


def test_bag_map_refuses_a_nan_rotation(tmp_path: Path) -> None:
    grid = occupancy_grid(np.zeros((4, 5), np.int8), 0.05, (0.0, 0.0, 0.0), START_NS)
    grid.info.origin.orientation.w = float("nan")
    bag = write_map_bag(tmp_path / "bag", [(START_NS, grid)])
    r = run_cli("bag", "map", bag, "-o", tmp_path / "m")
    assert r.code == 2
    assert "info.origin.orientation (0.0, 0.0, 0.0, nan) is not a finite rotation" in _one_line_error(r.err)
    assert not list(tmp_path.glob("m.*"))


@pytest.mark.parametrize(("width", "height"), [(5, 5), (3, 4), (0, 20), (2**32 - 1, 2**32 - 1), (1, 2**32 - 1)])
def test_bag_map_refuses_a_size_the_data_does_not_fill(tmp_path: Path, width: int, height: int) -> None:
    grid = occupancy_grid(np.zeros((4, 5), np.int8), 0.05, (0.0, 0.0, 0.0), START_NS)
    grid.info.width, grid.info.height = width, height
    bag = write_map_bag(tmp_path / "bag", [(START_NS, grid)])
    r = run_cli("bag", "map", bag, "-o", tmp_path / "m")
    assert r.code == 2
    assert f"grid data has 20 cells, info says {width} x {height}" in _one_line_error(r.err)
    assert not list(tmp_path.glob("m.*"))


def test_a_good_grid_still_exports(tmp_path: Path) -> None:
    bag = write_map_bag(
        tmp_path / "bag", [(START_NS, occupancy_grid(np.zeros((4, 5), np.int8), 0.05, (1.0, 2.0, 0.0), START_NS))]
    )
    r = run_cli("bag", "map", bag, "-o", tmp_path / "m")
    assert r.code == 0, r.err
    assert "resolution: 0.05" in (tmp_path / "m.yaml").read_text()


def test_generated_drives_still_read(tmp_path: Path) -> None:
    # the guards above cost nothing on a good bag
    bag = write_drive(tmp_path / "ok", Drive(duration_s=2.0, frames=("map", "odom", "base_footprint")))
    assert run_cli("bag", "check", bag).code == 0


# --- values tf2 would ignore, and values no motion can be computed with ----------------------------------


def _patch_message(bag: Path, topic: str, edit: Any) -> None:
    with sqlite3.connect(next(bag.glob("*.db3"))) as con:
        rid, raw = con.execute(
            "SELECT messages.id, data FROM messages JOIN topics ON topic_id=topics.id WHERE name=? LIMIT 1", (topic,)
        ).fetchone()
        con.execute("UPDATE messages SET data=? WHERE id=?", (edit(bytearray(raw)), rid))


def _nan_tail(raw: bytearray) -> bytes:
    raw[-4:] = b"\xff\xff\xff\xff"  # the high half of the last double (rotation w): NaN
    return bytes(raw)


@pytest.mark.parametrize("topic", ["/tf_static", "/tf", "/odom"])
def test_nan_poses_are_left_out_as_tf2_does(make_bag: MakeBag, tmp_path: Path, topic: str) -> None:
    from mapkeeper.bags.checks import check_bag
    from mapkeeper.bags.settings import CheckSettings

    bag = tmp_path / "bag"
    shutil.copytree(make_bag("plain-short", duration_s=2.0), bag)
    if topic == "/odom":
        # Odometry ends in the twist covariance: put NaN into the pose's orientation w instead
        def edit(raw: bytearray) -> bytes:
            _stamp, _frame, pos = _cdr._header(bytes(raw), 4)
            pos = _cdr._align(pos, 4)
            (child_len,) = struct.unpack_from("<I", raw, pos)
            pose_at = _cdr._align(pos + 4 + child_len, 8)  # position x y z, orientation x y z w
            struct.pack_into("<d", raw, pose_at + 48, math.nan)
            return bytes(raw)

        _patch_message(bag, topic, edit)
    else:
        _patch_message(bag, topic, _nan_tail)
    report = check_bag(bag, CheckSettings.stock())  # in-process: a numpy warning would fail the test
    checks = {c.name: c for c in report.checks}
    kind = "odometry pose(s)" if topic == "/odom" else "transform(s)"
    assert checks["unusable messages"].status == "warn"
    assert checks["unusable messages"].detail.startswith(f"1 {kind} left out")
