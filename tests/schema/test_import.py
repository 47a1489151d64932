"""`mapkeeper import`: a robot's slam_toolbox parameter file -> a spec fragment that validates and
renders the same parameters.

Every round trip here is: import -> merge the fragment into the seed spec -> `mapkeeper validate`
-> render -> read the rendered slam.yaml as the node reads it (rcl's parser, node /slam_toolbox) ->
every parameter of the input, as the node read it from the input, equal in type and value (or
routed to the kept-map node / dropped with a reason, each checked).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import yaml

from mapkeeper.cli import main
from mapkeeper.render import render
from mapkeeper.schema import load_spec
from mapkeeper.schema.rosparams import RosValue, read_param_file, resolve_node
from mapkeeper.schema.slam_import import import_slam_yaml
from tests.helpers import run_cli, shared_path
from tests.schema.patching import merged_spec, seed_slam_block, seed_slam_yaml

FIXTURES = Path(__file__).parent / "import_fixtures"
STOCK_FILES = (
    "mapper_params_online_async.yaml",
    "mapper_params_online_sync.yaml",
    "mapper_params_offline.yaml",
    "mapper_params_localization.yaml",
    "mapper_params_lifelong.yaml",
)
LIFELONG = {
    "lifelong_search_use_tree",
    "lifelong_minimum_score",
    "lifelong_iou_match",
    "lifelong_node_removal_score",
    "lifelong_overlap_score_scale",
    "lifelong_constraint_multiplier",
    "lifelong_nearby_penalty",
    "lifelong_candidates_scale",
}


def cli(capsys: pytest.CaptureFixture[str], *args: str | Path) -> tuple[int, str, str]:
    """Run the CLI in this process (the real-process runs are run_cli below)."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def node_values(path: Path, node: str = "/slam_toolbox", **launch_vars: str) -> dict[str, RosValue]:
    """What node ``node`` reads from ``path``."""
    _, blocks, _ = read_param_file(path, launch_vars)
    return resolve_node(blocks, node, path).values


def round_trip(
    capsys: pytest.CaptureFixture[str], src: Path, tmp_path: Path, *args: str, node: str = "/slam_toolbox"
) -> dict[str, Any]:
    """Import ``src``, merge, validate, render; assert every parameter comes back. Returns the --json doc."""
    code, out, err = cli(capsys, "import", src, *args)
    assert code == 0, err
    fragment = yaml.safe_load(out)
    code, out_json, _ = cli(capsys, "import", src, "--json", *args)
    assert code == 0
    doc: dict[str, Any] = json.loads(out_json)
    assert doc["ok"] is True
    assert doc["fragment"] == fragment

    spec_path = tmp_path / "imported_robot.yaml"
    spec_path.write_text(yaml.safe_dump(merged_spec(fragment), sort_keys=False), encoding="utf-8")
    code, out, err = cli(capsys, "validate", spec_path)
    assert code == 0, err
    loaded = load_spec(spec_path)
    slam_yaml = tmp_path / "slam.yaml"
    slam_yaml.write_text(render(loaded)["config/slam.yaml"], encoding="utf-8")
    rendered = node_values(slam_yaml)  # mapkeeper's launch files start the node as /slam_toolbox

    launch_vars = dict(args[i + 1].split("=", 1) for i, a in enumerate(args) if a == "--var")
    given = node_values(src, node, **launch_vars)
    dropped = {d["name"] for d in doc["dropped"]}
    kept = loaded.spec.resolved_slam.kept_map_parameters
    for name, v in given.items():
        if name in dropped:
            continue
        if name in kept:
            assert kept[name] == v.value, name
            assert name not in rendered or rendered[name].value != v.value  # not in slam.yaml's sense of it
            continue
        if name == "map_file_name":
            assert doc["fragment"]["slam"]["start_order"] == "safe"
            continue
        assert name in rendered, name
        assert (rendered[name].kind, rendered[name].value) == (v.kind, v.value), name
    return doc


# ----------------------------------------------------------------------------------- 13.9 layouts

LAYOUTS = {
    # fixture -> (extra CLI args, node the file configured, parameters dropped with a reason)
    "wildcards_separated.yaml": ((), "/slam_toolbox", set()),
    "wildcard_star_node.yaml": ((), "/slam_toolbox", set()),
    "launch_var_namespace.yaml": ((), "/slam_toolbox", set()),
    "absolute_node.yaml": ((), "/slam_toolbox", set()),
    "all_nodes.yaml": ((), "/slam_toolbox", {"use_sim_time"}),
    "merged_blocks.yaml": ((), "/slam_toolbox", {"use_sim_time"}),
    "namespaced_keys.yaml": (("--node", "/robot1/slam_toolbox"), "/robot1/slam_toolbox", set()),
}


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_each_layout_imports_validates_and_renders_back(
    name: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    args, node, dropped = LAYOUTS[name]
    doc = round_trip(capsys, FIXTURES / name, tmp_path, *args, node=node)
    assert {d["name"] for d in doc["dropped"]} == dropped
    assert doc["node"] == node


def test_the_separated_wildcard_is_one_block_for_the_node() -> None:
    r = import_slam_yaml(FIXTURES / "wildcards_separated.yaml")
    assert [b["name"] for b in r.blocks] == ["/**/slam_toolbox"]
    assert r.frames == {"map": "map", "odom": "odom", "base": "base_link"}
    assert r.lidar == {"scan_topic": "/scan", "range_min": 0.15, "range_max": 12.0}
    assert r.overrides["base_frame"] == {"reason": "no base_footprint frame"}
    assert r.overrides["minimum_travel_distance"] == {"value": 0.3, "reason": "small rooms"}
    assert import_slam_yaml(FIXTURES / "wildcard_star_node.yaml").blocks[0]["name"] == "/**/*"


def test_namespaced_keys_pick_the_block_of_the_given_node(capsys: pytest.CaptureFixture[str]) -> None:
    src = FIXTURES / "namespaced_keys.yaml"
    assert import_slam_yaml(src, node="/robot1/slam_toolbox").lidar["range_max"] == 12.0
    r2 = import_slam_yaml(src, node="/robot2/slam_toolbox")
    assert [b["name"] for b in r2.blocks] == ["robot2/slam_toolbox"]
    assert r2.frames["base"] == "robot2/base_link"
    code, _, err = cli(capsys, "import", src)  # neither block is /slam_toolbox's
    assert code == 2
    assert "no block applies to node /slam_toolbox" in err
    assert "'robot1/slam_toolbox' (line 4)" in err and "--node" in err


def test_a_launch_var_namespace_follows_the_given_value(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    src = FIXTURES / "launch_var_namespace.yaml"
    r = import_slam_yaml(src)
    assert [b["name"] for b in r.blocks] == ["/slam_toolbox"]
    assert any("$(var namespace) read as ''" in n["message"] for n in r.notes)
    r1 = import_slam_yaml(src, node="/robot1/slam_toolbox", launch_vars={"namespace": "robot1"})
    assert [b["name"] for b in r1.blocks] == ["robot1/slam_toolbox"]
    round_trip(
        capsys,
        src,
        tmp_path,
        "--var",
        "namespace=robot1",
        "--node",
        "/robot1/slam_toolbox",
        node="/robot1/slam_toolbox",
    )
    code, _, err = cli(capsys, "import", src, "--var", "namespace=robot1")
    assert code == 2 and "no block applies to node /slam_toolbox" in err
    code, _, err = cli(capsys, "import", src, "--var", "namespace")
    assert code == 2 and "NAME=VALUE" in err


def test_merged_blocks_follow_rclcpp_order() -> None:
    r = import_slam_yaml(FIXTURES / "merged_blocks.yaml")
    assert [b["name"] for b in r.blocks] == ["slam_toolbox", "/**"]
    assert [b["name"] for b in r.other_blocks] == ["amcl"]
    assert r.blocks[0]["lines"] == [9, 17]  # the lines of their ros__parameters keys
    assert r.lidar["range_max"] == 11.0  # "/**" comes after the first slam_toolbox block
    assert r.overrides["minimum_travel_heading"]["value"] == 0.25  # the repeated key merged, later wins
    messages = " ".join(n["message"] for n in r.notes)
    assert "appears again (lines 9, 17)" in messages
    assert "also set at line 10 (9.0)" in messages


# ---------------------------------------------------------------------- 13.11 stock files round trip


@pytest.mark.parametrize("name", STOCK_FILES)
def test_stock_files_import_and_render_back(name: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    src = shared_path(f"reference/slam_toolbox-2.6.10/config/{name}")
    doc = round_trip(capsys, src, tmp_path)
    dropped = {d["name"] for d in doc["dropped"]}
    assert dropped == (LIFELONG if "lifelong" in name else set())
    assert all("lifelong node" in d["message"] for d in doc["dropped"])


def test_stock_async_file_is_no_change() -> None:
    src = shared_path("reference/slam_toolbox-2.6.10/config/mapper_params_online_async.yaml")
    r = import_slam_yaml(src)
    assert r.overrides == {} and r.kept_map_parameters == {} and r.start_order is None
    assert r.frames == {"map": "map", "odom": "odom", "base": "base_footprint"}
    assert r.lidar == {"scan_topic": "/scan", "range_min": 0.0, "range_max": 20.0}
    assert r.not_set == [] and r.dropped == [] and r.errors == []


def test_seed_slam_yaml_imports_as_the_six_changes(tmp_path: Path) -> None:
    src = tmp_path / "slam.yaml"
    src.write_text(seed_slam_yaml(), encoding="utf-8")
    r = import_slam_yaml(src)
    assert r.errors == [] and r.dropped == [] and r.not_set == []
    assert r.overrides == {
        "base_frame": {"reason": "no base_footprint frame"},
        "min_laser_range": {"reason": "= lidar_reader range_min (self-return mask)"},
        "max_laser_range": {"reason": "COIN-D6 max ~7.94 m (hardware.md)"},
        "enable_interactive_mode": {"value": False, "reason": "no RViz on robot"},
        "minimum_travel_distance": {"value": 0.2, "reason": "small rooms, slow robot"},
        "minimum_travel_heading": {"value": 0.3, "reason": "imported from slam.yaml"},
    }
    assert r.frames["base"] == "base_link"
    assert r.lidar == {"scan_topic": "/scan", "range_min": 0.12, "range_max": 8.0}


def test_seed_import_renders_the_seed_block_in_a_real_process(tmp_path: Path) -> None:
    src = tmp_path / "slam.yaml"
    src.write_text(seed_slam_yaml(), encoding="utf-8")
    r = run_cli("import", src)
    assert r.code == 0, r.err
    assert r.err == ""  # the seed sets every stock parameter: nothing to report
    spec = tmp_path / "robot.yaml"
    spec.write_text(yaml.safe_dump(merged_spec(yaml.safe_load(r.out)), sort_keys=False), encoding="utf-8")
    v = run_cli("validate", spec)
    assert v.code == 0, v.err
    rendered = yaml.safe_load(render(load_spec(spec))["config/slam.yaml"])["slam_toolbox"]["ros__parameters"]
    seed, _ = seed_slam_block()
    assert rendered == seed
    assert {k: type(v) for k, v in rendered.items()} == {k: type(v) for k, v in seed.items()}


def test_a_missing_derived_parameter_says_what_mapkeeper_really_writes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    # The seed spec has lidar.range_min 0.12: "writes the stock value 0.0" would be false there.
    src = tmp_path / "slam.yaml"
    src.write_text("slam_toolbox:\n  ros__parameters:\n    max_laser_range: 8.0\n", encoding="utf-8")
    r = import_slam_yaml(src)
    [item] = [m for m in r.not_set if m["name"] == "min_laser_range"]
    assert "lidar.range_min 0.0 makes mapkeeper write it" in item["message"]
    assert r.lidar["range_min"] == 0.0
    spec = tmp_path / "robot.yaml"
    spec.write_text(yaml.safe_dump(merged_spec(r.fragment()), sort_keys=False), encoding="utf-8")
    slam = tmp_path / "rendered.yaml"
    slam.write_text(render(load_spec(spec))["config/slam.yaml"], encoding="utf-8")
    assert node_values(slam)["min_laser_range"].value == 0.0


# ---------------------------------------------------------------------- 13.10 where values belong


def test_tutorial_localization_file_validates_with_each_value_where_it_belongs(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    src = FIXTURES / "tutorial_localization.yaml"
    doc = round_trip(capsys, src, tmp_path)
    frag = doc["fragment"]
    assert frag["slam"]["kept_map_parameters"]["mode"]["value"] == "localization"
    assert "mode" not in frag["slam"]["overrides"]
    assert frag["slam"]["start_order"] == "safe"
    assert not set(frag["slam"]["overrides"]) & {"map_file_name", "map_start_pose", "map_start_at_dock"}
    routed = {r["name"]: r for r in doc["routed"]}
    assert routed["mode"]["to"] == "slam.kept_map_parameters.mode"
    assert routed["map_file_name"]["to"] == "slam.start_order"
    assert "install-first" in routed["map_file_name"]["message"]
    [dock] = doc["dropped"]
    assert dock["name"] == "map_start_at_dock" and dock["line"] == 27
    assert "wins over map_start_at_dock" in dock["message"]
    rendered = render(load_spec(tmp_path / "imported_robot.yaml"))
    assert "'mode': 'localization'" in rendered["launch/nav.launch.py"]
    assert "mode: mapping" in rendered["config/slam.yaml"]


def test_start_settings_without_a_graph_are_dropped_with_the_reason(tmp_path: Path) -> None:
    src = tmp_path / "p.yaml"
    src.write_text(
        "slam_toolbox:\n  ros__parameters:\n    map_start_pose: [1.0, 2.0, 0.5]\n    map_start_at_dock: true\n",
        encoding="utf-8",
    )
    r = import_slam_yaml(src)
    assert r.ok and r.start_order is None
    assert {d["name"]: d["message"] for d in r.dropped} == {
        "map_start_pose": "ignored by slam_toolbox without map_file_name (slam_toolbox_common.cpp:338-339)",
        "map_start_at_dock": "ignored by slam_toolbox without map_file_name (slam_toolbox_common.cpp:338-339)",
    }
    src.write_text(
        "slam_toolbox:\n  ros__parameters:\n    map_file_name: /maps/room\n    map_start_pose: [1.0, 2.0, 0.5]\n",
        encoding="utf-8",
    )
    r = import_slam_yaml(src)
    assert r.start_order == "safe"
    [pose] = r.dropped
    assert '{"x": 1.0, "y": 2.0, "yaw": 0.5}' in pose["message"]
    src.write_text("slam_toolbox:\n  ros__parameters:\n    map_file_name: /maps/room\n", encoding="utf-8")
    r = import_slam_yaml(src)
    assert r.start_order is None
    assert "ignored by slam_toolbox without map_start_pose or map_start_at_dock" in r.dropped[0]["message"]


# ---------------------------------------------------------------- 13.12 partial files, bad values


def test_a_partial_file_gives_one_summary_line_and_says_what_the_node_ran(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    src = tmp_path / "partial.yaml"
    src.write_text(
        "slam_toolbox:\n  ros__parameters:\n    base_frame: base_link\n    resolution: 0.05\n", encoding="utf-8"
    )
    code, out, err = cli(capsys, "import", src)
    assert code == 0, err
    lines = err.splitlines()
    summary = [line for line in lines if "not set in the file" in line]
    assert len(summary) == 1
    assert "52 stock parameter(s) not set" in summary[0]
    detail = {line.split(":")[1].strip(): line for line in lines if line.startswith("warning:   ")}
    for name, code_default in (
        ("enable_interactive_mode", False),
        ("transform_publish_period", 0.05),
        ("map_update_interval", 10.0),
        ("minimum_distance_penalty", 0.05),
    ):
        assert name in detail, name
        assert "the node ran the code default" in detail[name]
        assert "the rendered slam.yaml writes every value" in detail[name]
        assert yaml.safe_load(out)["slam"]["overrides"][name]["value"] == code_default
    assert len(lines) == 1 + len(detail)


def _bad(tmp_path: Path, body: str) -> Path:
    src = tmp_path / "bad.yaml"
    src.write_text("slam_toolbox:\n  ros__parameters:\n" + body, encoding="utf-8")
    return src


@pytest.mark.parametrize(
    ("body", "field", "message"),
    [
        ("    max_laser_range: 8\n", "max_laser_range", "rcl reads an integer 8 from the file (write 8.0)"),
        ("    throttle_scans: 1.0\n", "throttle_scans", "declared as integer, but rcl reads a double 1.0"),
        (
            "    map_start_pose: [0, 0, 0]\n",
            "map_start_pose",
            "declared as double array, but rcl reads an integer array",
        ),
        (
            "    enable_interactive_mode: 'false'\n",
            "enable_interactive_mode",
            "declared as bool, but rcl reads a string",
        ),
        ("    max_laser_rnage: 8.0\n", "max_laser_rnage", "did you mean 'max_laser_range'"),
        ("    resolution: 5.0\n", "resolution", "outside the sane range"),
        ("    ceres_linear_solver: DENSE_QR\n", "ceres_linear_solver", "is not one of"),
        ("    max_laser_range: 1e400\n", "max_laser_range", "out of range: strtoll/strtod set ERANGE"),
        ("    transform_timeout: .nan\n", "transform_timeout", "outside the sane range"),
        ("    min_laser_range: 9.0\n    max_laser_range: 8.0\n", "lidar", "must be below range_max"),
        ("    base_frame: /base_link\n", "base_frame", "tf2 frame ids must not start with '/'"),
        ('    map_name: "/map\\tx"\n', "map_name", "contains the control character"),
    ],
)
def test_values_the_node_refuses_make_exit_code_2(
    body: str, field: str, message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    src = _bad(tmp_path, body)
    code, out, err = cli(capsys, "import", src)
    assert code == 2
    assert out == ""
    [error] = [line for line in err.splitlines() if f"{src}:" in line and f": {field}: " in line]
    assert message in error
    assert "nothing imported" in err
    assert "Traceback" not in err
    code, out, _ = cli(capsys, "import", src, "--json")
    assert code == 2
    doc = json.loads(out)
    assert doc["ok"] is False and doc["fragment"] is None
    [e] = [e for e in doc["errors"] if e["field"] == field]
    assert set(e) == {"file", "line", "field", "message"}
    assert e["file"] == str(src) and message in e["message"]


def test_files_rcl_refuses_are_exit_2_in_a_real_process(tmp_path: Path) -> None:
    for text, message in (
        ("just: {a: mapping}\n", "Cannot have a value before ros__parameters at line 1"),
        ("ros__parameters:\n  resolution: 0.05\n", "There are no node names before ros__parameters"),
        ("slam_toolbox:\n  ros__parameters:\n    a: &x 1\n    b: *x\n", "Will not support aliasing"),
        ("slam_toolbox:\n  ros__parameters:\n    resolution:\n", "No value at line 3"),
        ("", "no node block in the file"),
    ):
        src = tmp_path / "x.yaml"
        src.write_text(text, encoding="utf-8")
        r = run_cli("import", src)
        assert r.code == 2, text
        assert message in r.err and f"{src}:" in r.err
        assert "Traceback" not in r.err
        j = run_cli("import", src, "--json")
        assert j.code == 2
        doc = json.loads(j.out)
        assert doc["ok"] is False and message in doc["errors"][0]["message"]


def test_an_alias_bomb_and_a_400_digit_value_are_refused(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    """Through the spec loader's composition (compose_node, ros_params=True): its limits, and rcl's own
    rules for what is not a limit: any alias refused (parse.c:879), a 400-digit number a string."""
    levels = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    levels += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 12)]
    src = _bad(tmp_path, "".join(f"    {line}\n" for line in levels))
    code, out, err = cli(capsys, "import", src)
    assert code == 2 and out == ""
    assert f"{src}:3:" in err and "Will not support aliasing" in err
    for value in ("9" * 400, "1" * 400 + ".0"):  # strtoll / strtod set ERANGE: rcl keeps a string
        src = _bad(tmp_path, f"    throttle_scans: {value}\n")
        code, out, err = cli(capsys, "import", src, "--json")
        assert code == 2
        [e] = json.loads(out)["errors"]
        assert e["line"] == 3 and e["field"] == "throttle_scans"
        assert e["message"].startswith(f"declared as integer, but rcl reads a string '{value[:10]}")
