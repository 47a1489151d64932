"""`mapkeeper import slam.yaml`: an existing robot's file -> spec overrides against the stock set."""

from __future__ import annotations

import json
from pathlib import Path

import yaml

from mapkeeper.render import render
from mapkeeper.schema import parse_spec
from mapkeeper.schema.slam_import import import_slam_yaml
from tests.helpers import run_cli
from tests.schema.patching import patched_spec_text, seed_slam_block, seed_slam_yaml


def test_seed_slam_yaml_imports_as_the_six_changes(tmp_path: Path) -> None:
    src = tmp_path / "slam.yaml"
    src.write_text(seed_slam_yaml(), encoding="utf-8")
    result = import_slam_yaml(src)
    assert result.unknown == []
    assert result.invalid == []
    assert result.missing == []
    assert result.overrides == {
        "base_frame": {"value": "base_link", "reason": "no base_footprint frame"},
        "min_laser_range": {"value": 0.12, "reason": "= lidar_reader range_min (self-return mask)"},
        "max_laser_range": {"value": 8.0, "reason": "COIN-D6 max ~7.94 m (hardware.md)"},
        "enable_interactive_mode": {"value": False, "reason": "no RViz on robot"},
        "minimum_travel_distance": {"value": 0.2, "reason": "small rooms, slow robot"},
        "minimum_travel_heading": {"value": 0.3, "reason": "imported from slam.yaml"},
    }
    assert set(result.derived) == {"base_frame", "min_laser_range", "max_laser_range"}


def test_import_then_render_gives_the_same_parameters(tmp_path: Path) -> None:
    src = tmp_path / "slam.yaml"
    src.write_text(seed_slam_yaml(), encoding="utf-8")
    r = run_cli("import", src)
    assert r.code == 0, r.err
    section = yaml.safe_load(r.out)
    assert list(section) == ["slam"]
    spec_data = yaml.safe_load(patched_spec_text({"slam": {"overrides": None}}))
    spec_data["slam"]["overrides"] = section["slam"]["overrides"]
    reloaded = parse_spec(yaml.safe_dump(spec_data, sort_keys=False), tmp_path / "imported.yaml")
    rendered = yaml.safe_load(render(reloaded)["config/slam.yaml"])["slam_toolbox"]["ros__parameters"]
    seed, _ = seed_slam_block()
    assert rendered == seed
    assert {k: type(v) for k, v in rendered.items()} == {k: type(v) for k, v in seed.items()}


def test_unknown_keys_wrong_types_and_missing_parameters_are_reported(tmp_path: Path) -> None:
    text = seed_slam_yaml().replace("    minimum_distance_penalty: 0.5\n", "")
    text = text.replace("    max_laser_range: 8.0", "    max_laser_rnage: 8.0\n    max_laser_range: 8")
    text += "    throttle_scans: 1.0\n" if "throttle_scans" not in text else ""
    text = text.replace("    throttle_scans: 1\n", "    throttle_scans: 1.0\n")
    src = tmp_path / "slam.yaml"
    src.write_text(text, encoding="utf-8")
    r = run_cli("import", src, "--json")
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    [unknown] = doc["unknown"]
    assert unknown["name"] == "max_laser_rnage"
    assert "did you mean 'max_laser_range'" in unknown["message"]
    assert unknown["line"] == text.splitlines().index("    max_laser_rnage: 8.0") + 1
    assert [i["name"] for i in doc["invalid"]] == ["throttle_scans"]
    assert [m["name"] for m in doc["missing"]] == ["minimum_distance_penalty"]
    assert "code default 0.05" in doc["missing"][0]["message"]
    assert doc["slam"]["overrides"]["max_laser_range"]["value"] == 8.0  # an int for a double, imported as a float

    human = run_cli("import", src)
    assert "max_laser_rnage: unknown key" in human.err
    assert f"{src}:" in human.err


def test_import_refuses_a_file_without_parameters(tmp_path: Path) -> None:
    src = tmp_path / "x.yaml"
    src.write_text("just: {a: mapping}\n", encoding="utf-8")
    r = run_cli("import", src)
    assert r.code == 2
    assert "no slam_toolbox parameters found" in r.err
    assert "Traceback" not in r.err


def test_import_says_what_the_derived_values_need(tmp_path: Path) -> None:
    src = tmp_path / "slam.yaml"
    src.write_text(seed_slam_yaml(), encoding="utf-8")
    hints = import_slam_yaml(src).derived_hints()
    assert "max_laser_range 8.0 is derived from lidar.range_max: it needs lidar.range_max between 7.00 and 8.0" in hints
    assert "base_frame 'base_link' is derived from frames.base: it needs frames.base: base_link" in hints
