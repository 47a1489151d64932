"""nav.launch.py serves a keepout mask only when it was made for the kept map (issue 10.10).

The rendered launch file's own check runs against a maps folder the store made (first map installed,
mask stamped, remap committed through mapkeeper.store), so the launch side and the store agree on where
each identity is written: the kept version's manifest.json and the mask's ``.mapid`` sidecar. Navigation
then starts without the mask, and says why on stderr (the unit's journal); `mapkeeper maps list` says
so too.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.render import render
from mapkeeper.schema import LoadedSpec
from mapkeeper.store import MapStore
from tests.helpers import run_cli
from tests.render.test_launch import KEEPOUT_NODES, _Node, install_standins, load_launch
from tests.store.storekit import make_store, write_first_map, write_image, write_spec

CONFIG = "/home/burgerbarn/ros2_ws/src/rosorin_base/config"


@pytest.fixture
def robot(tmp_path: Path, spec_with: Callable[[dict[str, Any]], LoadedSpec]) -> tuple[Path, str]:
    """A maps folder and the rendered nav.launch.py loaded as a module (stand-ins for launch/launch_ros)."""
    maps = tmp_path / "maps"
    maps.mkdir()
    text = render(spec_with({"maps": {"directory": str(maps)}}))["launch/nav.launch.py"]
    return maps, text


def _launch(text: str, monkeypatch: pytest.MonkeyPatch) -> dict[str, Any]:
    install_standins(monkeypatch)
    return load_launch(text)


def _mask(maps: Path) -> Path:
    mask = maps / "room_live_keepout.yaml"
    write_image(maps / "room_live_keepout")
    return mask


def _store_with_first_map(maps: Path) -> MapStore:
    write_first_map(maps)
    store = make_store(maps)
    assert store.install_first("room_20260928")
    return store


def _served(ns: dict[str, Any]) -> tuple[bool, str, dict[str, dict[str, Any]]]:
    serve, why = ns["keepout_check"]()
    nodes = {a.kwargs["name"]: a.kwargs for a in ns["generate_launch_description"]().actions if isinstance(a, _Node)}
    return serve, why, nodes


def test_a_mask_stamped_for_the_kept_map_is_served(
    robot: tuple[Path, str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    maps, text = robot
    store = _store_with_first_map(maps)
    mask = _mask(maps)
    identity = store.stamp_identity(mask)
    serve, why, nodes = _served(_launch(text, monkeypatch))
    assert serve, why
    assert why == f"serving {mask} (made for the kept map {identity})"
    assert set(nodes) >= KEEPOUT_NODES
    # the filter reaches the global costmap only: keepout.yaml goes to the planner_server's process alone
    assert nodes["planner_server"]["parameters"] == [f"{CONFIG}/nav2.yaml", f"{CONFIG}/keepout.yaml"]
    assert nodes["controller_server"]["parameters"] == [f"{CONFIG}/nav2.yaml"]
    assert nodes["filter_mask_server"]["parameters"] == [f"{CONFIG}/keepout.yaml"]
    assert f"nav.launch.py: keepout: serving {mask}" in capsys.readouterr().err


def test_a_mask_made_for_the_old_map_is_not_served_after_a_remap(
    robot: tuple[Path, str], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    maps, text = robot
    store = _store_with_first_map(maps)
    mask = _mask(maps)
    old = store.stamp_identity(mask)
    remap = maps.parent / "remap"
    remap.mkdir()
    write_first_map(remap, "room", graph=50_000)
    (remap / "room.posegraph").write_bytes(b"another graph" * 4000)
    result = store.commit_remap(remap)
    assert result.stale == [mask], "the store too says the mask no longer fits"
    new = store.identity()
    assert new != old
    serve, why, nodes = _served(_launch(text, monkeypatch))
    assert not serve
    assert f"was made for map {old}, but the kept map is {new}" in why
    assert not KEEPOUT_NODES & set(nodes)
    assert nodes["planner_server"]["parameters"] == [f"{CONFIG}/nav2.yaml"], "no keepout filter either"
    assert "nav.launch.py: navigation starts WITHOUT the keepout mask: the mask" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("setup", "reason"),
    [
        ("no mask", "no mask "),
        ("no sidecar", "has no map identity"),
        ("unreadable sidecar", "has no map identity"),
        ("no kept map", "no kept map identity (store pointer "),
    ],
)
def test_a_mask_without_the_kept_identity_is_not_served(
    robot: tuple[Path, str], monkeypatch: pytest.MonkeyPatch, setup: str, reason: str
) -> None:
    maps, text = robot
    if setup != "no kept map":
        _store_with_first_map(maps)
    if setup != "no mask":
        mask = _mask(maps)
        (maps / "room_live_keepout.yaml.mapid").write_text(json.dumps({"map_identity": "room_20260928@000000000000"}))
        if setup == "no sidecar":
            (maps / "room_live_keepout.yaml.mapid").unlink()
        if setup == "unreadable sidecar":
            (maps / "room_live_keepout.yaml.mapid").write_text("{not json")
        assert mask.exists()
    serve, why, nodes = _served(_launch(text, monkeypatch))
    assert not serve
    assert reason in why
    assert not KEEPOUT_NODES & set(nodes)


def test_keepout_disabled_in_the_spec_serves_nothing(
    tmp_path: Path, spec_with: Callable[[dict[str, Any]], LoadedSpec], monkeypatch: pytest.MonkeyPatch
) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    store = _store_with_first_map(maps)
    store.stamp_identity(_mask(maps))
    text = render(spec_with({"maps": {"directory": str(maps)}, "keepout": {"enabled": False}}))["launch/nav.launch.py"]
    serve, why, nodes = _served(_launch(text, monkeypatch))
    assert (serve, why) == (False, "keepout.enabled is false in the spec")
    assert not KEEPOUT_NODES & set(nodes)


def test_maps_list_says_navigation_starts_without_a_mask_of_another_map(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    store = _store_with_first_map(maps)
    mask = _mask(maps)
    spec = write_spec(tmp_path / "robot.yaml", maps)
    (maps / "room_live_keepout.yaml.mapid").write_text(json.dumps({"map_identity": "room_20260101@0123456789ab"}))
    r = run_cli("maps", "list", "--spec", spec)
    assert r.code == 0, r.err
    assert f"{mask} was made for map room_20260101@0123456789ab, not the kept map {store.identity()}" in r.err
    assert "navigation starts without it" in r.err
    doc = json.loads(run_cli("maps", "list", "--spec", spec, "--json").out)
    assert doc["keepout"] == {
        "mask": str(mask),
        "served": False,
        "made_for": "room_20260101@0123456789ab",
        "kept": store.identity(),
    }
    store.stamp_identity(mask)
    doc = json.loads(run_cli("maps", "list", "--spec", spec, "--json").out)
    assert doc["keepout"]["served"] is True
    assert "navigation starts without it" not in run_cli("maps", "list", "--spec", spec).err
