"""Parameter files read as rcl / rclcpp / launch_ros read them (mapkeeper.schema.rosparams).

The accept/refuse cases are rcl's own test files, read in place from the Humble sources
(/work/rosws/src/rcl/rcl_yaml_param_parser/test), with the outcome test_parse_yaml.cpp and
test_parser.cpp expect of each.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mapkeeper.errors import SpecError
from mapkeeper.schema.rosparams import (
    matches,
    rcl_scalar,
    read_param_file,
    resolve_node,
    substitute_launch_vars,
    validate_block_name,
)
from tests.helpers import need

RCL_TESTS = Path("/work/rosws/src/rcl/rcl_yaml_param_parser/test")

# test_parse_yaml.cpp: EXPECT_TRUE/FALSE(res) of rcl_parse_yaml_file per file (lines in brackets);
# multiple_nodes / multiple_params are parsed successfully in test_parser_multiple_*.cpp.
RCL_OUTCOMES = {
    "correct_config.yaml": True,  # test_parse_yaml.cpp:87
    "overlay.yaml": True,  # :98
    "string_array_with_quoted_number.yaml": True,  # :235
    "multi_ns_correct.yaml": True,  # :267
    "root_ns.yaml": True,  # :295
    "seq_map1.yaml": False,  # :327
    "seq_map2.yaml": False,  # :354
    "params_with_no_node.yaml": False,  # :381
    "no_alias_support.yaml": False,  # :408
    "empty_string.yaml": True,  # :435
    "no_value1.yaml": False,  # :463
    "indented_name_space.yaml": False,  # :490
    "special_float.yaml": True,  # :519
    "empty_name_in_ns.yaml": False,  # :564
    "wildcards.yaml": True,  # :591
    "wildcards_node_slash.yaml": False,  # :618
    "multiple_nodes.yaml": True,
    "multiple_params.yaml": True,
    **{f"wildcards_partial_{i:02d}.yaml": False for i in range(1, 13)},  # :661
}


def _rcl_file(name: str) -> Path:
    p = RCL_TESTS / name
    need(p.exists(), f"{p} is absent: these cases read rcl's test files from the Humble sources in place")
    return p


@pytest.mark.parametrize(("name", "accepted"), sorted(RCL_OUTCOMES.items()))
def test_rcl_test_files_are_accepted_and_refused_as_rcl_does(name: str, accepted: bool) -> None:
    path = _rcl_file(name)
    if accepted:
        read_param_file(path)
    else:
        with pytest.raises(SpecError) as exc:
            read_param_file(path)
        assert str(path) in str(exc.value)
        assert exc.value.line is not None


def test_correct_config_values_are_those_rcl_parses() -> None:
    # test_parse_yaml.cpp:80-190 reads these values out of correct_config.yaml
    _, blocks, _ = read_param_file(_rcl_file("correct_config.yaml"))
    by = {b.name: {e.name: e.slots for e in b.entries} for b in blocks}
    assert by["lidar_ns/lidar_2"]["is_back"] == {"bool": False}
    assert by["lidar_ns/lidar_2"]["id"] == {"integer": 992147483647}
    assert by["camera"]["loc"] == {"string": "front"}
    assert by["camera"]["cam_spec.angle"] == {"double": 2.34}
    assert by["intel"]["num_cores"] == {"integer": 8}
    assert by["new_camera_ns/new_camera1"]["is_cam_on"] == {"bool_array": [True, True, False, True, False, False]}
    assert by["lidar_ns/lidar_1"]["ports"] == {"integer_array": [2438, 2439, 2440]}
    assert by["lidar_ns/lidar_1"]["driver1.dx"] == {"double": 4.56}
    assert by["camera"]["cam_spec.supported_brands"] == {"string_array": ["Bosch", "Novatek", "Mobius"]}


def test_special_floats_are_read_as_rcl_reads_them() -> None:
    # test_parse_yaml.cpp:520-538
    _, blocks, _ = read_param_file(_rcl_file("special_float.yaml"))
    entries = {e.name: e.slots for e in blocks[0].entries}
    strings = entries["isstring"]["string_array"]
    assert strings[1:3] == [".nananan", ".nAN"]
    assert strings[4:6] == [".infinf", ".INf"]
    values = entries["nan_inf"]["double_array"]
    assert len(values) == 7
    assert not math.isnan(values[1])
    assert all(math.isnan(v) for v in values[2:4])
    assert all(math.isinf(v) for v in values[4:7])


def test_root_ns_gives_one_slash() -> None:
    # test_parse_yaml.cpp:297-300
    _, blocks, _ = read_param_file(_rcl_file("root_ns.yaml"))
    assert [b.name for b in blocks] == ["/my_node"]


@pytest.mark.parametrize(
    ("text", "quoted", "kind", "value"),
    [
        ("1e-3", False, "double", 0.001),  # strtod; PyYAML would read a string
        (".5", False, "double", 0.5),
        ("30.", False, "double", 30.0),
        ("8", False, "integer", 8),
        ("0x1F", False, "integer", 31),  # strtoll base 0
        ("017", False, "integer", 15),  # octal
        ("08", False, "double", 8.0),  # not octal, so strtoll stops early; strtod takes it
        ("1_000", False, "string", "1_000"),  # PyYAML: int 1000
        ("1:30", False, "string", "1:30"),  # PyYAML: sexagesimal 90
        ("y", False, "bool", True),  # PyYAML: string
        ("Off", False, "bool", False),
        ("true", True, "string", "true"),  # quoted: always a string
        ("8", True, "string", "8"),
        ("1" * 400, False, "string", "1" * 400),  # ERANGE in strtoll and strtod
        ("1e400", False, "string", "1e400"),
        ("1e-400", False, "string", "1e-400"),  # underflow to zero: ERANGE
        ("-.inf", False, "double", -math.inf),
        ("0x1.8p1", False, "double", 3.0),
        ("2002-12-14", False, "string", "2002-12-14"),  # PyYAML: a date
        ("None", False, "string", "None"),
    ],
)
def test_scalars_are_typed_as_rcl_get_value_types_them(text: str, quoted: bool, kind: str, value: object) -> None:
    assert rcl_scalar(text, quoted) == (kind, value)


@pytest.mark.parametrize(
    ("block", "root_node", "namespaced_node"),
    [
        ("/**", True, True),
        ("/*", True, False),
        ("/**/slam_toolbox", True, True),
        ("/**/*", True, True),
        ("slam_toolbox", True, False),
        ("/slam_toolbox", True, False),
        ("/*/slam_toolbox", False, True),
        ("robot1/slam_toolbox", False, True),
        ("/robot1/*", False, True),
        ("/robot1/**", False, True),
        ("/robot2/slam_toolbox", False, False),
        ("/**/amcl", False, False),
    ],
)
def test_block_names_match_nodes_as_rclcpp_matches_them(block: str, root_node: bool, namespaced_node: bool) -> None:
    assert matches(block, "/slam_toolbox") is root_node
    assert matches(block, "/robot1/slam_toolbox") is namespaced_node


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("/**", None),
        ("/**/slam_toolbox", None),
        ("/**/*", None),
        ("/slam_toolbox", None),
        ("$(var namespace)/slam_toolbox", "namespace must not contain characters other than alphanumerics"),
        ("/foo//*", "repeated forward slash"),
        ("/foo**", "node name must not contain characters other than alphanumerics"),
        ("/1robot/slam_toolbox", "token that starts with a number"),
        ("slam toolbox", "node name must not contain"),
    ],
)
def test_block_names_are_validated_as_rcl_validates_them(name: str, problem: str | None) -> None:
    why = validate_block_name(name)
    if problem is None:
        assert why is None
    else:
        assert why is not None and problem in why


def test_an_unsubstituted_launch_var_key_is_refused_as_rcl_refuses_it(tmp_path: Path) -> None:
    src = tmp_path / "p.yaml"
    src.write_text("$(var namespace)/slam_toolbox:\n  ros__parameters:\n    resolution: 0.05\n", encoding="utf-8")
    from mapkeeper.schema.loader import compose_node
    from mapkeeper.schema.rosparams import parse_param_text

    with pytest.raises(SpecError, match="namespace must not contain"):
        parse_param_text(compose_node(src.read_text(encoding="utf-8"), src), src)
    _, blocks, notes = read_param_file(src)  # as launch_ros with allow_substs=True
    assert [b.name for b in blocks] == ["/slam_toolbox"]
    assert notes[0][0] == 1 and "read as ''" in notes[0][1]


def test_launch_vars_substitute_and_other_substitutions_stay() -> None:
    text, notes = substitute_launch_vars(
        "$(var ns)/slam_toolbox:\n  # $(var ns) in a comment\n  x: $(find-pkg-share pkg)/maps\n", {"ns": "robot1"}
    )
    assert text.splitlines() == ["robot1/slam_toolbox:", "  # robot1 in a comment", "  x: $(find-pkg-share pkg)/maps"]
    assert [line for line, _ in notes] == [1, 3]
    assert "left as written" in notes[1][1]


def test_repeated_and_wildcard_blocks_merge_in_rcl_order(tmp_path: Path) -> None:
    src = tmp_path / "p.yaml"
    src.write_text(
        "slam_toolbox:\n  ros__parameters:\n    a: 1\n    b: 1\n"
        "/**:\n  ros__parameters:\n    a: 2\n"
        "slam_toolbox:\n  ros__parameters:\n    a: 3\n    b: 3\n"
        "other:\n  ros__parameters:\n    a: 4\n",
        encoding="utf-8",
    )
    _, blocks, _ = read_param_file(src)
    assert [b.name for b in blocks] == ["slam_toolbox", "/**", "other"]
    resolved = resolve_node(blocks, "/slam_toolbox", src)
    # the repeated slam_toolbox block merged into the first entry (a=3, b=3); "/**" comes after it
    assert {k: v.value for k, v in resolved.values.items()} == {"a": 2, "b": 3}
    assert [b.name for b in resolved.ignored] == ["other"]


def test_an_alias_bomb_is_refused_before_anything_expands(tmp_path: Path) -> None:
    levels = ['a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    levels += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 10)]
    src = tmp_path / "bomb.yaml"
    src.write_text(
        "slam_toolbox:\n  ros__parameters:\n" + "".join(f"    {line}\n" for line in levels), encoding="utf-8"
    )
    with pytest.raises(SpecError, match="Will not support aliasing") as exc:
        read_param_file(src)
    assert exc.value.line == 3


def test_a_node_key_after_ros_parameters_in_one_mapping_is_refused_as_rcl_refuses_it(tmp_path: Path) -> None:
    # parse.c:844-849 takes the nested ros__parameters map for a parameter namespace (its depth test
    # counts node names that were already removed), and the new node has no parameter to name it by.
    src = tmp_path / "p.yaml"
    src.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: false\n  slam_toolbox:\n    ros__parameters:\n"
        "      resolution: 0.05\n",
        encoding="utf-8",
    )
    with pytest.raises(SpecError, match="Internal error creating param namespace at line 6") as exc:
        read_param_file(src)
    assert "its own top-level block" in str(exc.value)
    src.write_text(
        "/**:\n  ros__parameters:\n    use_sim_time: false\nslam_toolbox:\n  ros__parameters:\n    resolution: 0.05\n",
        encoding="utf-8",
    )
    _, blocks, _ = read_param_file(src)
    assert [b.name for b in blocks] == ["/**", "slam_toolbox"]
