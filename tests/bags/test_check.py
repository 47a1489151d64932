"""`bag check` on drives with known truth (generated) and on real drives recorded by others."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.bags.checks import BagReport, CheckSettings, check_bag, transform_publish_period
from mapkeeper.schema import load_spec
from tests.bags.conftest import MakeBag
from tests.helpers import REPO, run_cli, shared_path

SPEC = REPO / "specs" / "rosorin.yaml"


def _settings() -> CheckSettings:
    return CheckSettings.from_spec(load_spec(SPEC).spec, str(SPEC))


def _status(report: BagReport) -> dict[str, str]:
    return {c.name: c.status for c in report.checks}


def _detail(report: BagReport, name: str) -> str:
    return next(c.detail for c in report.checks if c.name == name)


def test_clean_drive_passes_every_check(make_bag: MakeBag) -> None:
    bag = make_bag("clean", plugged=[(0.0, 3.0)], still=[(0.0, 4.0)])
    r = run_cli("bag", "check", bag, "--spec", SPEC, "--json")
    assert r.code == 0, r.out
    doc = json.loads(r.out)
    assert doc["ok"] is True
    status = {c["name"]: c["status"] for c in doc["checks"]}
    assert status == {
        "tf odom -> base": "ok",
        "tf map -> odom": "ok",
        "scan header limits": "ok",
        "scan readings": "ok",
        "frames": "ok",
        "phantom motion": "ok",
        "motion while plugged in": "ok",
    }
    assert doc["tf_chain"] == ["map", "odom", "base_link"]
    topics = {t["topic"]: t for t in doc["topics"]}
    assert topics["/scan"]["count"] == 300
    assert topics["/scan"]["rate_hz"] == pytest.approx(10.0, rel=1e-3)
    assert topics["/odom"]["rate_hz"] == pytest.approx(50.0, rel=1e-3)
    assert doc["duration_s"] == pytest.approx(30.0, abs=0.1)
    assert doc["phantom_comparisons"]["moved"] > 50
    assert doc["phantom_comparisons"]["phantom"] == 0


def test_stand_phantom_window_is_found(make_bag: MakeBag) -> None:
    bag = make_bag("stand", stand=[(10.0, 18.0)])
    r = run_cli("bag", "check", bag, "--spec", SPEC, "--json")
    assert r.code == 1
    doc = json.loads(r.out)
    (w,) = doc["phantom_windows"]
    assert 9.9 <= w["start_s"] <= 10.6
    assert 17.5 <= w["end_s"] <= 18.1
    assert w["claimed_m"] == pytest.approx(0.3 * (w["end_s"] - w["start_s"]), rel=0.1)
    assert {c["name"]: c["status"] for c in doc["checks"]}["phantom motion"] == "fail"


def test_standing_still_is_not_phantom(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("still", still=[(5.0, 20.0)]), _settings())
    assert report.phantom_windows == []
    assert _status(report)["phantom motion"] == "ok"


@pytest.mark.parametrize("via", ["driver", "battery"])
def test_motion_while_plugged_in(make_bag: MakeBag, via: str) -> None:
    report = check_bag(make_bag(f"plugged-{via}", plugged=[(12.0, 16.0)], plugged_via=via), _settings())
    assert _status(report)["motion while plugged in"] == "fail"
    (w,) = report.plugged_windows
    assert w.start_s == pytest.approx(12.0, abs=0.05)
    assert w.end_s == pytest.approx(16.0, abs=0.6)  # state arrives at 2 Hz
    assert w.claimed_m == pytest.approx(0.3 * (w.end_s - w.start_s), rel=0.05)
    assert report.phantom_windows == []


def test_plugged_in_standing_still_is_fine(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("plugged-still", plugged=[(5.0, 15.0)], still=[(4.0, 16.0)]), _settings())
    assert _status(report)["motion while plugged in"] == "ok"


def test_missing_odom_base_link_fails(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("no-odom-tf", odom_base_tf=False), _settings())
    assert _status(report)["tf odom -> base"] == "fail"
    assert "base_link has no parent" in _detail(report, "tf odom -> base")
    assert not report.ok


def test_missing_map_odom_is_a_warning(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("no-slam", map_odom_hz=None), _settings())
    assert _status(report)["tf map -> odom"] == "warn"
    assert report.ok


def test_wrong_map_odom_rate_fails_against_the_spec(make_bag: MakeBag, tmp_path: Path) -> None:
    bag = make_bag("slow-tf", map_odom_hz=10.0)
    report = check_bag(bag, _settings())
    assert _status(report)["tf map -> odom"] == "fail"
    assert "10.0 Hz, expected 50.0 Hz" in _detail(report, "tf map -> odom")
    # a spec that sets transform_publish_period 0.1 expects exactly that rate
    text = SPEC.read_text().replace(
        "  overrides:\n",
        "  overrides:\n    transform_publish_period:\n      value: 0.1\n      reason: slow TF test\n",
        1,
    )
    spec = tmp_path / "slow.yaml"
    spec.write_text(text)
    loaded = load_spec(spec)
    assert transform_publish_period(loaded.spec) == 0.1
    report = check_bag(bag, CheckSettings.from_spec(loaded.spec))
    assert _status(report)["tf map -> odom"] == "ok"


def test_header_range_limits_against_the_spec(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("range-12", range_max=12.0), _settings())
    assert _status(report)["scan header limits"] == "fail"
    assert "0.12..12 m, spec lidar 0.12..7.94 m" in _detail(report, "scan header limits")
    assert _status(report)["scan readings"] == "ok"


def test_readings_beyond_the_header_limit_are_counted_apart(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("beyond", beyond_share=0.05), _settings())
    status = _status(report)
    assert status["scan header limits"] == "ok"
    assert status["scan readings"] == "warn"
    (scan,) = report.scans
    assert scan.beyond_max_share == pytest.approx(0.05, abs=0.01)
    assert report.ok


def test_frames_mismatch(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("frames", frames=("map", "odom", "base_footprint"), scan_frame="lidar"), _settings())
    detail = _detail(report, "frames")
    assert _status(report)["frames"] == "fail"
    assert "odometry frames odom -> base_footprint" in detail
    assert "spec frame 'base_link' is not in TF" in detail
    assert _status(report)["tf odom -> base"] == "fail"


def test_scan_frame_not_in_tf(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("scan-frame", scan_frame="laser_frame", static_child="laser"), _settings())
    assert _status(report)["frames"] == "fail"
    assert _detail(report, "frames") == "/scan frame 'laser_frame' is not in TF"


def test_rotated_lidar_mount_is_taken_from_tf_static(make_bag: MakeBag) -> None:
    # a lidar mounted at 90 degrees (as on a TurtleBot 4): without the mount from /tf_static the
    # forward motion would be predicted sideways and real driving would look like phantom motion
    bag = make_bag("rotated", lidar_mount=(0.05, 0.0, 1.5707963), stand=[(10.0, 15.0)])
    report = check_bag(bag, _settings())
    (w,) = report.phantom_windows
    assert 9.9 <= w.start_s <= 10.6
    assert report.phantom_comparisons["phantom"] < 20


@pytest.mark.parametrize(("storage", "compression"), [("mcap", "none"), ("sqlite3", "message")])
def test_same_findings_in_every_storage(make_bag: MakeBag, storage: str, compression: str) -> None:
    bag = make_bag(f"stand-{storage}-{compression}", stand=[(10.0, 18.0)], storage=storage, compression=compression)
    report = check_bag(bag, _settings())
    (w,) = report.phantom_windows
    assert 9.9 <= w.start_s <= 10.6


def _real(name: str, *args: Any) -> dict[str, Any]:
    r = run_cli("bag", "check", shared_path(name), "--json", *args)
    doc: dict[str, Any] = json.loads(r.out)
    doc["exit"] = r.code
    return doc


def test_real_corridor_drive_has_no_phantom_motion() -> None:
    doc = _real("data/bags/comprobo22_macfirst_floor_take_2")
    status = {c["name"]: c["status"] for c in doc["checks"]}
    assert doc["phantom_windows"] == []
    assert doc["phantom_comparisons"]["moved"] > 50
    assert status["phantom motion"] == "ok"
    assert status["tf odom -> base"] == "ok"
    assert status["tf map -> odom"] == "warn"  # recorded without slam_toolbox
    # odometry is odom -> base_link, stock slam_toolbox reads odom -> base_footprint from TF: both are there
    assert status["frames"] == "warn"
    assert status["scan readings"] == "warn"  # the RPLIDAR reports beyond its own 12 m range_max
    (scan,) = doc["scans"]
    assert scan["frames"] == ["rplidar_link"]
    assert scan["header_limits"] == [[0.15, 12.0]]
    assert 0.005 < scan["beyond_max_of_finite_share"] < 0.03
    assert doc["exit"] == 0
    # in-process too, so that numpy warnings (inf readings) fail the test under -W error
    assert check_bag(shared_path("data/bags/comprobo22_macfirst_floor_take_2"), CheckSettings.stock()).ok


def test_real_drive_with_frozen_scans_is_found() -> None:
    doc = _real("data/bags/derived_comprobo22_take2_phantom_15-25s")
    (w,) = doc["phantom_windows"]
    assert 14.5 <= w["start_s"] <= 16.0
    assert 24.0 <= w["end_s"] <= 25.5
    assert w["claimed_m"] > 1.5
    assert doc["exit"] == 1


def test_real_ros1_and_ros2_copies_agree() -> None:
    ros1 = _real("data/ros1/fuse_turtlebot3.bag")
    ros2 = _real("data/bags/fuse_turtlebot3-converted_db3_zstd")
    mcap = _real("data/bags/fuse_turtlebot3-converted_mcap_zstd")
    for doc in (ros1, ros2, mcap):
        assert doc["phantom_windows"] == []
        assert doc["phantom_comparisons"] == ros1["phantom_comparisons"]
        assert doc["scans"] == ros1["scans"]
        # no TF recorded at all and odometry in base_footprint: the chain really is broken
        assert doc["exit"] == 1
    assert ros1["ros"] == 1
    assert mcap["storage"] == "mcap"


def test_human_output_and_exit_codes(make_bag: MakeBag) -> None:
    r = run_cli("bag", "check", make_bag("stand", stand=[(10.0, 18.0)]))
    assert r.code == 1
    assert "FAIL  phantom motion" in r.out
    assert "bag check: FAILED" in r.out
    r = run_cli("bag", "check", "/nonexistent/bag")
    assert r.code == 2
    assert r.out == ""
    assert "no such bag" in r.err


def test_bag_commands_keep_rosbags_out_of_validate() -> None:
    import subprocess
    import sys

    code = (
        "import sys, mapkeeper.cli; mapkeeper.cli.build_parser(); "
        "print('rosbags' in sys.modules, 'numpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    assert out.split() == ["False", "False"]


@pytest.mark.parametrize("doors", [False, True])
def test_straight_corridor_is_no_false_alarm(tmp_path: Path, doors: bool) -> None:
    from tests.bags.bagwriter import Drive, Room, write_drive

    # a 2 m wide corridor whose ends are out of range: scan after scan looks the same, yet the
    # robot drives 9 m; with door frames every 3 m the scans show the motion
    r = 1000.0  # a circle this large is a straight line over 9 m (start at x = r, heading +y)
    segs = [(r - 1.0, -60.0, r - 1.0, 60.0), (r + 1.0, -60.0, r + 1.0, 60.0)]
    if doors:
        segs += [(r + 1.0, y, r + 0.7, y) for y in range(-3, 15, 3)]
    bag = write_drive(tmp_path / "corridor", Drive(duration_s=30.0, radius=r, map_odom_hz=None), Room(tuple(segs)))
    report = check_bag(bag, _settings())
    assert report.phantom_windows == []
    assert _status(report)["phantom motion"] == "ok"
    if doors:
        assert report.phantom_comparisons["moved"] > 20
    else:
        assert report.phantom_comparisons["moved"] + report.phantom_comparisons["phantom"] < 5
