"""Fixtures of the component tests: a test spec, a maps directory holding a first map."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import pytest
import yaml

from mapkeeper.components.sim import SimParams, SimRobot, SimSlamToolbox
from mapkeeper.store import MapStore
from tests.helpers import REPO


def write_spec(tmp_path: Path, maps_dir: Path, **keeping: Any) -> Path:
    """specs/rosorin.yaml with the maps directory in tmp and the keeping policy overridden."""
    doc = yaml.safe_load((REPO / "specs" / "rosorin.yaml").read_text())
    doc["maps"]["directory"] = str(maps_dir)
    doc["services"]["supervisor_backend"] = "sim"
    for key, value in keeping.items():
        if key == "stood_s":
            doc["keeping"]["save_after_drive"]["stood_s"] = value
        elif key == "start_order":
            doc["slam"]["start_order"] = value
        else:
            doc["keeping"][key] = value
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def store_of(maps_dir: Path) -> MapStore:
    return MapStore(maps_dir, original="room_20260928", live_formats=("pgm", "png"))


def mapped_node() -> SimSlamToolbox:
    """An async mapping node that drove two laps of the room."""
    robot = SimRobot()
    node = SimSlamToolbox(robot, SimParams(), node="async")
    for _ in range(2):
        for _ in range(4):
            for _ in range(100):
                robot.move(0.2, 0.0, 0.1)
                node.process_scan()
            for _ in range(20):
                robot.move(0.0, (math.pi / 2) / 2.0, 0.1)
                node.process_scan()
    return node


def make_first_map(maps_dir: Path) -> MapStore:
    """A first room map the way the mapper makes it (async node, one lap), installed as the kept graph."""
    from mapkeeper.components.mapper import save_first_map

    maps_dir.mkdir(parents=True, exist_ok=True)
    store = store_of(maps_dir)
    first = save_first_map(store, mapped_node())
    assert first.original and first.installed
    return store


@pytest.fixture
def maps_dir(tmp_path: Path) -> Path:
    d = tmp_path / "maps"
    make_first_map(d)
    return d
