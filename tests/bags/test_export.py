"""`bag map`: the OccupancyGrid in a bag becomes the map_server map it came from, byte for byte."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mapkeeper.bags.export import export_map, parse_at
from mapkeeper.errors import BagError, UsageError
from mapkeeper.maps import load_map
from tests.bags.bagwriter import START_NS, occupancy_grid, write_map_bag
from tests.helpers import run_cli, shared_path


def test_real_map_topic_exports_the_original_pgm(tmp_path: Path) -> None:
    bag = shared_path("data/bags/derived_ir2121_slam_toolbox_map_topic")
    original = shared_path("data/maps/ir2121_diegomarzaa/slam_toolbox_map.pgm")
    r = run_cli("bag", "map", bag, "-o", tmp_path / "room", "--json")
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert (doc["width"], doc["height"], doc["resolution"]) == (292, 426, 0.05)
    assert (tmp_path / "room.pgm").read_bytes() == original.read_bytes()
    # the YAML differs from map_saver's on purpose only in free_thresh (0.196: 205 stays unknown)
    exported = load_map(tmp_path / "room.yaml")
    source = load_map(original.with_suffix(".yaml"))
    assert exported.origin == source.origin == (-7.38, -10.9, 0.0)
    assert exported.resolution == source.resolution
    assert exported.free_thresh == 0.196
    assert int(np.count_nonzero(exported.data == -1)) == 46777
    assert r.err == ""


def test_map_written_into_a_bag_exports_byte_identical(tmp_path: Path) -> None:
    image = shared_path("data/maps/ir2121_diegomarzaa/slam_toolbox_map.pgm")
    stock = shared_path("data/maps/ir2121_diegomarzaa/slam_toolbox_map.yaml").read_text()
    # map_server as map_saver left it (free_thresh 0.25) publishes every unknown 205 as free; with
    # 0.196 it publishes what slam_toolbox published. Only the latter survives the round trip.
    for free, identical in (("0.196", True), ("0.25", False)):
        folder = tmp_path / free
        folder.mkdir()
        (folder / image.name).write_bytes(image.read_bytes())
        (folder / "map.yaml").write_text(stock.replace("free_thresh: 0.25", f"free_thresh: {free}"))
        served = load_map(folder / "map.yaml")
        grid = occupancy_grid(served.data, served.resolution, served.origin, START_NS)
        bag = write_map_bag(folder / "bag", [(START_NS, grid)], storage="sqlite3")
        result = export_map(bag, folder / "exported")
        assert (result.image_path.read_bytes() == image.read_bytes()) is identical
        assert np.array_equal(load_map(result.yaml_path).data, served.data)


def test_at_picks_the_map_of_that_time(tmp_path: Path) -> None:
    grids = []
    for k in range(3):
        data = np.full((4, 5), -1, dtype=np.int8)
        data[0, k] = 100
        grids.append((START_NS + k * 5_000_000_000, occupancy_grid(data, 0.05, (1.0 * k, 0.0, 0.0), START_NS)))
    bag = write_map_bag(tmp_path / "bag", grids, storage="mcap")
    last = export_map(bag, tmp_path / "last")
    assert (last.index, last.count, last.origin) == (2, 3, (2.0, 0.0, 0.0))
    mid = export_map(bag, tmp_path / "mid", at=parse_at("7.5"))
    assert (mid.index, mid.offset_s) == (1, 5.0)
    assert load_map(mid.yaml_path).data[0, 1] == 100
    with pytest.raises(BagError, match="no topic /costmap"):
        export_map(bag, tmp_path / "x", topic="/costmap")
    with pytest.raises(UsageError):
        parse_at("soon")


def test_map_errors_are_exit_2(tmp_path: Path) -> None:
    bag = shared_path("data/bags/comprobo22_macfirst_floor_take_2")
    r = run_cli("bag", "map", bag, "-o", tmp_path / "m")
    assert r.code == 2
    assert "no topic /map" in r.err
    r = run_cli("bag", "map", bag, "--topic", "/scan", "-o", tmp_path / "m")
    assert r.code == 2
    assert "not nav_msgs/msg/OccupancyGrid" in r.err
    assert list(tmp_path.iterdir()) == []
    # the CLI's output-path rule (README conventions): missing folders are created
    r = run_cli("bag", "map", shared_path("data/bags/derived_ir2121_slam_toolbox_map_topic"), "-o", tmp_path / "no/m")
    assert r.code == 0, r.err
    assert sorted(p.name for p in (tmp_path / "no").iterdir()) == ["m.pgm", "m.yaml"]


def test_at_accepts_absolute_bag_time(tmp_path: Path) -> None:
    data = np.zeros((2, 2), dtype=np.int8)
    grids = [(START_NS + k * 10**9, occupancy_grid(data, 0.1, (float(k), 0.0, 0.0), START_NS)) for k in range(3)]
    bag = write_map_bag(tmp_path / "bag", grids)
    r = run_cli("bag", "map", bag, "--at", str(START_NS / 1e9 + 1.5), "-o", tmp_path / "m.yaml", "--json")
    assert r.code == 0, r.err
    assert json.loads(r.out)["index"] == 1
    assert (tmp_path / "m.yaml").is_file()
    assert (tmp_path / "m.pgm").is_file()
    r = run_cli("bag", "map", bag, "--at", "later", "-o", tmp_path / "n")
    assert r.code == 2
    assert "--at 'later'" in r.err
