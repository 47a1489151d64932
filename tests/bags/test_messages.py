"""`bag check` says what it compared with and why it refused, one line per failure (issue 13.7, 13.8)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mapkeeper.bags.checks import check_bag
from mapkeeper.bags.reader import BagReader, reason
from mapkeeper.bags.settings import CheckSettings
from mapkeeper.errors import BagError
from mapkeeper.schema.slam import table
from tests.bags.bagwriter import Drive, write_ros1_strings, write_service_event_bag
from tests.bags.conftest import MakeBag
from tests.helpers import REPO, run_cli, shared_path

STOCK_FRAMES = ("map", "odom", "base_footprint")


def _one_line_error(err: str) -> str:
    """The single ``error: ...`` line of a refusal (and nothing else on stderr)."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


# --- stock values: slam_toolbox 2.6.10's own, from the stock table --------------------------------------


def test_stock_expectations_are_slam_toolbox_2_6_10s() -> None:
    stock = CheckSettings.stock()
    values = table("2.6.10").stock_values()
    assert (stock.map_frame, stock.odom_frame, stock.base_frame) == (
        values["map_frame"],
        values["odom_frame"],
        values["base_frame"],
    )
    assert stock.map_odom_hz == pytest.approx(1.0 / values["transform_publish_period"])
    assert stock.motion_scan_topic == values["scan_topic"]
    # the table says what the stock file and the code say: base_footprint, not base_link
    ref = shared_path("reference/slam_toolbox-2.6.10")
    doc = yaml.safe_load((ref / "config/mapper_params_online_async.yaml").read_text())
    params = doc["slam_toolbox"]["ros__parameters"]
    assert params["base_frame"] == stock.base_frame == "base_footprint"
    assert params["transform_publish_period"] == pytest.approx(1.0 / (stock.map_odom_hz or 0))
    source = (ref / "source/src/slam_toolbox_common.cpp").read_text()
    assert re.search(r'base_frame_ = std::string\("base_footprint"\);', source)


def _constants(path: Path) -> list[object]:
    """Every constant of a module's code, docstrings left out."""
    import ast

    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef))
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    return [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and id(n) not in docstrings]


def test_no_stock_value_is_spelled_in_the_bag_code() -> None:
    # every stock expectation comes from the table: no frame names, scan topic or period in mapkeeper/bags
    for path in sorted((REPO / "mapkeeper" / "bags").glob("*.py")):
        values = _constants(path)
        for literal in ("base_link", "base_footprint", "odom", "map", "/scan", 0.02, 50.0):
            assert literal not in values, f"{path.name} spells the stock value {literal!r}"


def test_a_stock_robot_passes_without_a_spec(make_bag: MakeBag) -> None:
    bag = make_bag("stock-robot", frames=STOCK_FRAMES)
    r = run_cli("bag", "check", bag)
    assert r.code == 0, r.out
    first = r.out.splitlines()[0]
    assert "stock slam_toolbox 2.6.10 values (no spec): frames map/odom/base_footprint, scan /scan" in first
    assert "OK    tf odom -> base: odom -> base_footprint 50.0 Hz" in r.out
    assert "OK    frames: scan, odometry and TF frames match odom/base_footprint" in r.out
    doc = json.loads(run_cli("bag", "check", bag, "--json").out)
    assert doc["settings"]["base_frame"] == "base_footprint"
    assert doc["tf_chain"] == ["map", "odom", "base_footprint"]


def test_a_base_link_robot_fails_without_a_spec_and_says_against_what(make_bag: MakeBag) -> None:
    report = check_bag(make_bag("base-link-robot", duration_s=5.0), CheckSettings.stock())
    checks = {c.name: c for c in report.checks}
    assert checks["tf odom -> base"].status == "fail"
    assert checks["tf odom -> base"].detail == "no TF path odom -> base_footprint: base_footprint has no parent in TF"
    assert "stock odom -> base_footprint" in checks["frames"].detail
    assert "spec" not in checks["frames"].detail
    assert report.tf_chain == ["base_footprint"]  # map -> odom exists, but no path leads there from the base


# --- stdout closed by its reader ------------------------------------------------------------------------


@pytest.mark.parametrize("json_flag", [False, True])
def test_closed_stdout_is_a_quiet_exit(make_bag: MakeBag, json_flag: bool) -> None:
    bag = make_bag("stock-robot", frames=STOCK_FRAMES)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    args = [sys.executable, "-m", "mapkeeper", "bag", "check", str(bag), *(["--json"] if json_flag else [])]
    for _ in range(3):
        # the reader is gone before anything is written: what `| head -1` leaves after it exited
        read_end, write_end = os.pipe()
        os.close(read_end)
        try:
            proc = subprocess.run(
                args, check=False, stdout=write_end, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO
            )
        finally:
            os.close(write_end)
        assert proc.stderr == ""
        assert proc.returncode == 141  # as a SIGPIPE-killed tool (the CLI's one rule, mapkeeper/cli.py)
    # and a reader that takes one line, then closes, as head -1 does
    proc2 = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, cwd=REPO)
    assert proc2.stdout is not None and proc2.stderr is not None
    assert proc2.stdout.readline()
    proc2.stdout.close()
    with proc2.stderr:
        err = proc2.stderr.read()
    assert proc2.wait(timeout=120) in (0, 141)
    assert b"Traceback" not in err


# --- bags rosbags cannot read: the cause, in one line ---------------------------------------------------


def test_ros1_bag_rosbags_cannot_index_names_the_cause(tmp_path: Path) -> None:
    plain = write_ros1_strings(tmp_path / "plain.bag")
    with BagReader(plain) as reader:
        assert [t for t, *_ in reader.messages()] == ["/chatter"] * 5
    bag = write_ros1_strings(tmp_path / "wide-index.bag", index_field=True)
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    line = _one_line_error(r.err)
    assert line.startswith(f"error: {bag}: cannot read this bag: rosbags cannot read it: its index records")
    assert "read_index_data" in line


def test_service_event_topics_do_not_refuse_an_mcap_drive(tmp_path: Path) -> None:
    bag = write_service_event_bag(tmp_path / "svc", Drive(duration_s=4.0, storage="mcap", frames=STOCK_FRAMES))
    r = run_cli("bag", "check", bag, "--json")
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    topics = {t["topic"]: t for t in doc["topics"]}
    event = topics["/add_two_ints/_service_event"]
    assert event["known_type"] is False
    assert event["count"] == 1
    assert topics["/scan"]["known_type"] is True
    with BagReader(bag) as reader:
        info = {t.topic: t for t in reader.topics()}
    assert info["/add_two_ints/_service_event"].problem == (
        "its recorded definition is a service definition, not a message definition"
    )


def test_a_checked_topic_whose_definition_cannot_be_parsed_is_named(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tests.bags.bagwriter import typestore

    ts = typestore()
    bag = tmp_path / "broken-def"
    with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        ok = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        broken = "float32 ranges[\nthis is not a .msg file\n"
        scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", msgdef=broken, rihs01="RIHS01_" + "0" * 64)
        hello = ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="x"), "std_msgs/msg/String")
        writer.write(ok, 10**9, bytes(hello))
        writer.write(scan, 10**9 + 1, bytes(8))
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    line = _one_line_error(r.err)
    assert "/scan (sensor_msgs/msg/LaserScan: its recorded definition cannot be parsed" in line


def test_reasons_are_one_line() -> None:
    dump = "Could not parse:\n'MSG: pkg/srv/X_Event\\n' \n===\nSRV: pkg/srv/X\nint64 a\n---\nint64 b\n"
    assert reason(ValueError(dump)) == (
        "the message definition of pkg/srv/X_Event in the bag cannot be parsed by rosbags "
        "(it is a service definition, which rosbags cannot use)"
    )
    assert reason(ValueError("Bag index looks damaged: ('Header could not be read from file.',)")) == (
        "Bag index looks damaged: Header could not be read from file."
    )
    assert reason(ValueError("first line\nsecond line")) == "first line ..."
    assert len(reason(ValueError("x" * 5000))) <= 240
    try:
        raise AssertionError
    except AssertionError as exc:
        text = reason(exc)
    assert text.startswith("rosbags cannot read it:")
    assert "test_reasons_are_one_line" in text


def test_every_bag_refusal_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "empty.bag").write_bytes(b"")
    (tmp_path / "magic.bag").write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    cases = [tmp_path / "notes.txt", tmp_path / "empty.bag", tmp_path / "magic.bag", tmp_path / "nope", tmp_path]
    for bag in cases:
        r = run_cli("bag", "check", bag)
        assert r.code == 2, (bag, r.err)
        line = _one_line_error(r.err)
        assert not line.endswith(": "), line  # a reason is given
    with pytest.raises(BagError, match=r"cannot read this bag: .+"):
        BagReader(tmp_path / "magic.bag").__enter__()


# --- wording (13.8) -------------------------------------------------------------------------------------


def test_phantom_motion_skip_says_what_is_missing(make_bag: MakeBag) -> None:
    no_scan = check_bag(make_bag("no-scan", duration_s=3.0, scan_hz=0.0, frames=STOCK_FRAMES), CheckSettings.stock())
    detail = {c.name: c.detail for c in no_scan.checks}
    assert detail["phantom motion"] == "no LaserScan recorded"
    two = check_bag(
        make_bag("two-lidars", duration_s=3.0, scan_topic="/front/scan", scan_copies=("/rear/scan",)),
        CheckSettings.stock(),
    )
    detail = {c.name: c.detail for c in two.checks}
    assert detail["phantom motion"] == (
        "no LaserScan on /scan, several others (/front/scan, /rear/scan): a spec's lidar.scan_topic names the lidar's"
    )


def test_names_from_the_bag_cannot_split_or_colour_the_output(make_bag: MakeBag, tmp_path: Path) -> None:
    import shutil
    import sqlite3

    bag = tmp_path / "bag"
    shutil.copytree(make_bag("plain-short", duration_s=2.0), bag)
    db = next(bag.glob("*.db3"))
    hostile = "/odom\n\x1b[31mFAIL"
    with sqlite3.connect(db) as con:
        con.execute("UPDATE topics SET name=? WHERE name='/odom'", (hostile,))
    r = run_cli("bag", "check", db)  # the bare .db3: its own topics table names the topic
    assert r.code in (0, 1), r.err
    assert "\x1b" not in r.out
    assert "/odom\\n\\x1b[31mFAIL" in r.out
    # an error quoting that name stays one line
    with sqlite3.connect(db) as con:
        con.execute(
            "UPDATE messages SET timestamp='x' WHERE id=(SELECT min(m.id) FROM messages m JOIN topics t "
            "ON m.topic_id=t.id WHERE t.name=?)",
            (hostile,),
        )
    r = run_cli("bag", "check", db)
    assert r.code == 2
    line = _one_line_error(r.err)
    assert "a /odom\\n\\x1b[31mFAIL message's timestamp is str 'x'" in line


def test_each_finding_is_its_own_line(make_bag: MakeBag) -> None:
    bag = make_bag("base-link-robot", duration_s=5.0)
    r = run_cli("bag", "check", bag)
    assert r.code == 1
    frames = [line for line in r.out.splitlines() if line.startswith("FAIL  frames: ")]
    assert frames == [
        "FAIL  frames: /scan frame 'laser' is not linked to 'base_footprint'",
        "FAIL  frames: odometry frames odom -> base_link (250 messages), stock odom -> base_footprint",
        "FAIL  frames: stock frame 'base_footprint' is not in TF",
    ]
    doc = json.loads(run_cli("bag", "check", bag, "--json").out)
    check = next(c for c in doc["checks"] if c["name"] == "frames")
    assert check["items"] == [line.removeprefix("FAIL  frames: ") for line in frames]
    assert check["detail"] == "; ".join(check["items"])
