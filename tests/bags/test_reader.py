"""Every bag flavour the robots and others record opens and streams; bad input is exit 2."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from mapkeeper.bags.reader import BagReader
from mapkeeper.errors import BagError
from tests.bags.conftest import MakeBag
from tests.helpers import run_cli, shared_path

REAL = [
    # (path under ../shared/data, storage, messages)
    ("bags/comprobo22_macfirst_floor_take_2", "sqlite3", 2425),  # metadata v4, no definitions
    ("bags/fuse_turtlebot3-converted_db3_zstd", "sqlite3", 10527),  # whole-file zstd
    ("bags/fuse_turtlebot3-converted_mcap_zstd", "mcap", 10527),  # zstd chunks, definitions
    ("bags/rosbag2-humble_talker", "sqlite3", 20),  # old sqlite schema, QoS text differs
    ("bags/derived_ir2121_slam_toolbox_map_topic", "mcap", 1),
    ("ros1/fuse_turtlebot3.bag", "rosbag1", 10527),
]


@pytest.mark.parametrize(("rel", "storage", "count"), REAL)
def test_real_bags_stream_every_message(rel: str, storage: str, count: int) -> None:
    with BagReader(shared_path(f"data/{rel}")) as bag:
        assert bag.storage == storage
        assert bag.message_count == count
        assert sum(1 for _ in bag.messages()) == count
        assert all(t.known for t in bag.topics())


def test_talker_bag_yields_the_messages_rosbags_alone_drops() -> None:
    with BagReader(shared_path("data/bags/rosbag2-humble_talker")) as bag:
        topics = [t for t, *_ in bag.messages()]
        assert topics.count("/topic") == 10
        assert topics.count("/rosout") == 10
        first = next(raw for t, _m, _ns, raw in bag.messages({"/topic"}))
        assert bag.deserialize(first, "std_msgs/msg/String").data.startswith("Hello")


@pytest.mark.parametrize(("storage", "compression"), [("sqlite3", "message"), ("mcap", "none"), ("sqlite3", "file")])
def test_generated_formats(make_bag: MakeBag, storage: str, compression: str) -> None:
    bag = make_bag(f"fmt-{storage}-{compression}", duration_s=2.0, storage=storage, compression=compression)
    with BagReader(bag) as b:
        assert b.storage == storage
        assert sum(1 for _ in b.messages({"/scan"})) == 20


def test_missing_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="no such bag"):
        BagReader(tmp_path / "nope").__enter__()


def test_not_a_bag(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="cannot read this bag"):
        BagReader(tmp_path / "notes.txt").__enter__()
    with pytest.raises(BagError, match=r"metadata\.yaml is missing"):
        BagReader(tmp_path).__enter__()


def test_missing_storage_file_is_exit_2(tmp_path: Path) -> None:
    src = shared_path("data/bags/comprobo22_macfirst_floor_take_2")
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(src / "metadata.yaml", bag / "metadata.yaml")
    r = run_cli("bag", "check", bag)
    assert r.code == 2
    assert "missing" in r.err
    assert str(bag) in r.err
    assert "Traceback" not in r.err


def test_unknown_type_on_a_checked_topic_is_named(make_bag: MakeBag, tmp_path: Path) -> None:
    import sqlite3

    bag = tmp_path / "unknown"
    shutil.copytree(make_bag("plain-short", duration_s=2.0), bag)
    db = next(bag.glob("*.db3"))
    with sqlite3.connect(db) as con:
        con.execute("UPDATE topics SET type='acme_msgs/msg/Scan' WHERE name='/scan'")
        con.execute("DELETE FROM message_definitions")
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("sensor_msgs/msg/LaserScan", "acme_msgs/msg/Scan"))
    r = run_cli("bag", "check", bag)
    assert r.code == 2, r.err
    assert "/scan (acme_msgs/msg/Scan)" in r.err


def test_without_rosbags_the_error_says_how_to_install(tmp_path: Path) -> None:
    import subprocess
    import sys

    from tests.helpers import REPO

    code = (
        "import sys; sys.modules['rosbags'] = None; from mapkeeper.cli import main; "
        f"sys.exit(main(['bag', 'check', {str(tmp_path)!r}]))"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=False)
    assert r.returncode == 2
    assert "pip install 'mapkeeper[bags]'" in r.stderr
    assert "Traceback" not in r.stderr


def test_bag_without_a_verb_shows_help() -> None:
    r = run_cli("bag")
    assert r.code == 2
    assert "usage: mapkeeper bag" in r.err
    assert "check" in r.err
    assert "map" in r.err


def test_truncated_bags_are_exit_2(tmp_path: Path) -> None:
    src = shared_path("data/bags/comprobo22_macfirst_floor_take_2")
    bag = tmp_path / "bag"
    bag.mkdir()
    shutil.copy(src / "metadata.yaml", bag / "metadata.yaml")
    db = "macfirst_floor_take_2_0.db3"
    (bag / db).write_bytes((src / db).read_bytes()[:1_000_000])
    mcap = tmp_path / "map.mcap"
    mcap.write_bytes((shared_path("data/bags/derived_ir2121_slam_toolbox_map_topic") / "bag.mcap").read_bytes()[:3000])
    for args in (("bag", "check", bag), ("bag", "map", mcap, "-o", tmp_path / "m")):
        r = run_cli(*args)
        assert r.code == 2
        assert "cannot read this bag" in r.err
        assert "Traceback" not in r.err
    assert not (tmp_path / "m.yaml").exists()
