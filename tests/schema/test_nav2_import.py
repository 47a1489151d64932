"""`mapkeeper import --nav2 FILE`: a robot's own Nav2 parameter file becomes navigation.nav2_params.

The import reads the file as the Nav2 nodes do (rcl's reader, rclcpp's node matching) and its fragment,
put into a spec, renders a nav2.yaml that gives every node exactly what the original file gave it (read
back the same way), apart from what render owns: use_sim_time, the frames (from frames:) and the keepout
filter (from keepout:, the global costmap only).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from mapkeeper.render import context, render_generator
from mapkeeper.schema import parse_spec
from mapkeeper.schema.nav2_import import import_nav2_yaml
from mapkeeper.schema.nav2_nodes import NODES
from mapkeeper.schema.rosparams import read_param_file, resolve_node
from tests.helpers import run_cli
from tests.schema.patching import deep_merge, patched_spec_text
from tests.schema.test_nav2 import _navigation2

# The seed's config/nav2.yaml as the field report gives it (lines 454-470): the keepout filter on the global
# costmap, and the two keepout servers.
SEED_KEEPOUT = """
global_costmap:
  global_costmap:
    ros__parameters:
      filters: [keepout_filter] # room keepout (owner 2026-10-01): outside the room walls = lethal
      keepout_filter: {plugin: 'nav2_costmap_2d::KeepoutFilter', enabled: true, filter_info_topic: /costmap_filter_info}
filter_mask_server:
  ros__parameters:
    use_sim_time: False
    topic_name: keepout_filter_mask
    frame_id: map
costmap_filter_info_server:
  ros__parameters:
    use_sim_time: False
    type: 0
    filter_info_topic: /costmap_filter_info
    mask_topic: /keepout_filter_mask
    base: 0.0
    multiplier: 1.0
"""


def _stock_file() -> Path:
    return _navigation2() / "nav2_bringup" / "params" / "nav2_params.yaml"


def _spec_with(fragment: dict[str, Any]) -> str:
    base = yaml.safe_load(patched_spec_text({}))
    base["navigation"]["nav2_params"] = {}
    return yaml.safe_dump(deep_merge(base, fragment), sort_keys=False)


def test_nav2_bringups_file_imports_and_renders_back_what_every_node_read(tmp_path: Path) -> None:
    src = _stock_file()
    result = import_nav2_yaml(src)
    assert result.ok, result.errors
    assert result.not_set == []
    assert result.frames == {"odom": "odom", "base": "base_link", "map": "map"}
    assert {d["name"] for d in result.dropped} == {
        "use_sim_time",
        "/amcl",
        "/map_server",
        "/map_saver",
        "/robot_state_publisher",
    }
    loaded = parse_spec(_spec_with(result.fragment()), tmp_path / "robot.yaml")
    assert loaded.warnings == []
    out = tmp_path / "nav2.yaml"
    out.write_text(render_generator("nav2", context(loaded))["config/nav2.yaml"], encoding="utf-8")
    _, original, _ = read_param_file(src)
    _, rendered, _ = read_param_file(out)
    for info in NODES:
        want = {n: (v.kind, v.value) for n, v in resolve_node(original, info.fqn, src).values.items()}
        got = {n: (v.kind, v.value) for n, v in resolve_node(rendered, info.fqn, out).values.items()}
        want["use_sim_time"] = ("bool", False)  # render's: the robot's own clock (the file said True)
        assert got == want, info.key


@pytest.mark.parametrize(
    "layout",
    [
        "controller_server:\n  ros__parameters:\n",
        "/controller_server:\n  ros__parameters:\n",
        "/**:\n  controller_server:\n    ros__parameters:\n",
        "$(var namespace)/controller_server:\n  ros__parameters:\n",
    ],
)
def test_every_layout_a_humble_node_accepts_imports_the_same(tmp_path: Path, layout: str) -> None:
    src = tmp_path / "nav2.yaml"
    indent = " " * (len(layout.splitlines()[-1]) - len(layout.splitlines()[-1].lstrip()) + 2)
    src.write_text(layout + f"{indent}controller_frequency: 10.0\n{indent}FollowPath:\n{indent}  max_vel_x: 0.2\n")
    result = import_nav2_yaml(src)
    assert result.ok, result.errors
    assert result.nodes == {"controller_server": {"controller_frequency": 10.0, "FollowPath.max_vel_x": 0.2}}
    assert result.fragment()["navigation"]["nav2_params"] == {
        "controller_server": {"controller_frequency": 10.0, "FollowPath": {"max_vel_x": 0.2}}
    }
    assert "global_costmap" in result.not_set


def test_the_seeds_keepout_lines_go_to_the_keepout_section(tmp_path: Path) -> None:
    src = tmp_path / "nav2.yaml"
    src.write_text(SEED_KEEPOUT)
    result = import_nav2_yaml(src)
    assert result.ok, result.errors
    assert result.nodes == {"global_costmap": {}}, "the filter and its list leave the robot's block"
    assert result.keepout == {"filter_info_topic": "/costmap_filter_info", "mask_topic": "/keepout_filter_mask"}
    routed = {r["field"]: r["to"] for r in result.routed}
    assert routed["global_costmap.keepout_filter.filter_info_topic"] == "keepout.filter_info_topic"
    assert routed["costmap_filter_info_server.mask_topic"] == "keepout.mask_topic"
    assert any("keepout servers are rendered from keepout:" in n["message"] for n in result.notes)
    loaded = parse_spec(_spec_with(result.fragment()), tmp_path / "robot.yaml")
    keepout = render_generator("keepout", context(loaded))["config/keepout.yaml"]
    costmap = yaml.safe_load(keepout)["global_costmap"]["global_costmap"]["ros__parameters"]
    assert costmap["filters"] == ["keepout_filter"]
    assert costmap["keepout_filter"]["filter_info_topic"] == "/costmap_filter_info"


def test_keepout_on_the_local_costmap_is_dropped_with_the_reason_and_other_filters_stay(tmp_path: Path) -> None:
    src = tmp_path / "nav2.yaml"
    src.write_text(
        "local_costmap:\n  local_costmap:\n    ros__parameters:\n      filters: [keepout_filter, speed_filter]\n"
        "      keepout_filter: {plugin: 'nav2_costmap_2d::KeepoutFilter', filter_info_topic: costmap_filter_info}\n"
        "      speed_filter: {plugin: 'nav2_costmap_2d::SpeedFilter'}\n"
    )
    result = import_nav2_yaml(src)
    assert result.ok, result.errors
    assert result.nodes["local_costmap"] == {
        "filters": ["speed_filter"],
        "speed_filter.plugin": "nav2_costmap_2d::SpeedFilter",
    }
    [why] = {d["message"] for d in result.dropped if d["field"].startswith("local_costmap.keepout_filter")}
    assert "keepout on the local costmap lands under the robot" in why


def test_a_value_a_node_would_refuse_refuses_the_import_naming_file_and_line(tmp_path: Path) -> None:
    src = tmp_path / "nav2.yaml"
    src.write_text("global_costmap:\n  global_costmap:\n    ros__parameters:\n      robot_radius: 1\n")
    r = run_cli("import", "--nav2", src)
    assert r.code == 2
    assert f"{src}:4: global_costmap.robot_radius: 1 is an integer, but Nav2 declares robot_radius a double" in r.err
    assert r.out == ""
    assert "Traceback" not in r.err


def test_frames_that_disagree_inside_the_file_are_refused(tmp_path: Path) -> None:
    src = tmp_path / "nav2.yaml"
    src.write_text(
        "global_costmap:\n  global_costmap:\n    ros__parameters:\n      robot_base_frame: base_link\n"
        "local_costmap:\n  local_costmap:\n    ros__parameters:\n      robot_base_frame: base_footprint\n"
    )
    result = import_nav2_yaml(src)
    assert not result.ok
    [error] = result.errors
    assert error["field"] == "global_costmap.robot_base_frame" and error["line"] == 4
    assert error["message"].startswith("'base_link' differs from 'base_footprint' set for frames.base elsewhere")


def test_the_cli_prints_a_fragment_that_validates_and_one_json_document(tmp_path: Path) -> None:
    src = tmp_path / "nav2.yaml"
    src.write_text(SEED_KEEPOUT + "velocity_smoother:\n  ros__parameters:\n    max_velocity: [0.2, 0.0, 1.0]\n")
    r = run_cli("import", "--nav2", src)
    assert r.code == 0, r.err
    fragment = yaml.safe_load(r.out)
    assert fragment["navigation"]["nav2_params"]["velocity_smoother"] == {"max_velocity": [0.2, 0.0, 1.0]}
    spec = tmp_path / "robot.yaml"
    spec.write_text(_spec_with(fragment))
    assert run_cli("validate", spec).code == 0
    assert "use_sim_time not imported (2 nodes)" not in r.err  # the keepout servers' blocks are not Nav2 nodes
    doc = json.loads(run_cli("import", "--nav2", src, "--json").out)
    assert doc["ok"] is True and doc["fragment"] == fragment


def test_both_files_give_one_fragment_and_their_frames_must_agree(tmp_path: Path) -> None:
    slam = tmp_path / "slam.yaml"
    slam.write_text("slam_toolbox:\n  ros__parameters:\n    base_frame: base_link\n")
    nav2 = tmp_path / "nav2.yaml"
    nav2.write_text("bt_navigator:\n  ros__parameters:\n    robot_base_frame: base_link\n    bt_loop_duration: 10\n")
    r = run_cli("import", slam, "--nav2", nav2)
    assert r.code == 0, r.err
    fragment = yaml.safe_load(r.out)
    assert fragment["frames"]["base"] == "base_link"
    assert fragment["navigation"]["nav2_params"] == {"bt_navigator": {"bt_loop_duration": 10}}
    assert "slam" in fragment
    doc = json.loads(run_cli("import", slam, "--nav2", nav2, "--json").out)
    assert set(doc) == {"ok", "slam", "nav2"} and doc["ok"] is True

    nav2.write_text("bt_navigator:\n  ros__parameters:\n    robot_base_frame: base_footprint\n")
    r = run_cli("import", slam, "--nav2", nav2)
    assert r.code == 2
    assert "frames.base: " in r.err and "'base_link'" in r.err and "'base_footprint'" in r.err


def test_import_needs_a_file() -> None:
    r = run_cli("import")
    assert r.code == 2
    assert "give the robot's slam_toolbox parameter file, its Nav2 parameter file (--nav2 FILE), or both" in r.err
