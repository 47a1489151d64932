"""The spec loader: YAML with lines, errors that name file, line and field."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from mapkeeper.errors import SpecError
from mapkeeper.schema import load_spec, parse_spec
from tests.helpers import REPO


def _seed_text() -> str:
    return (REPO / "specs" / "rosorin.yaml").read_text()


def test_seed_spec_loads() -> None:
    loaded = load_spec(REPO / "specs" / "rosorin.yaml")
    assert loaded.spec.robot.name == "rosorin"
    assert loaded.spec.frames.base == "base_link"
    assert loaded.sha256 == hashlib.sha256((REPO / "specs" / "rosorin.yaml").read_bytes()).hexdigest()


def test_unknown_key_names_file_line_and_field(tmp_path: Path) -> None:
    text = _seed_text().replace("  model: COIN-D6\n", "  model: COIN-D6\n  modle: typo\n")
    with pytest.raises(SpecError) as exc:
        parse_spec(text, Path("specs/rosorin.yaml"))
    line = text.splitlines().index("  modle: typo") + 1
    assert f"specs/rosorin.yaml:{line}: lidar.modle: unknown key" in str(exc.value)


def test_duplicate_key_is_an_error() -> None:
    text = _seed_text().replace("  base: base_link", "  base: base_link\n  base: base_footprint")
    with pytest.raises(SpecError, match="duplicate key 'base'"):
        parse_spec(text, Path("x.yaml"))


def test_bad_yaml_names_the_line() -> None:
    with pytest.raises(SpecError, match=r"x.yaml:2: not valid YAML"):
        parse_spec("robot:\n  name: a: b\n", Path("x.yaml"))


def test_missing_file() -> None:
    with pytest.raises(SpecError, match="no such spec file"):
        load_spec(Path("/nonexistent/robot.yaml"))


@pytest.mark.parametrize(
    ("old", "new", "field", "why"),
    [
        (
            "filter_info_topic: /costmap_filter_info",
            "filter_info_topic: costmap_filter_info",
            "keepout.filter_info_topic",
            "must start with '/'",
        ),
        (
            "costmaps: [global_costmap]",
            "costmaps: [global_costmap, local_costmap]",
            "keepout.costmaps",
            "local costmap",
        ),
        ("    free_thresh: 0.25", "    free_thresh: 0.7", "keepout.mask", "must be below occupied_thresh"),
        ("  name: rosorin", "  name: 'ros orin'", "robot.name", "not safe as a file or unit name"),
        ("  supervisor: rosorin-mapkeeper", "  supervisor: 'rosorin;rm'", "services.supervisor", "not safe"),
        ("    require_unplugged: true", "    require_unplugged: false", "keeping.mapping", "phantom"),
        ("  base: base_link", "  base: odom", "frames", "three different frames"),
    ],
)
def test_rules_say_why(old: str, new: str, field: str, why: str) -> None:
    text = _seed_text()
    assert old in text
    with pytest.raises(SpecError) as exc:
        parse_spec(text.replace(old, new), Path("specs/rosorin.yaml"))
    msg = str(exc.value)
    assert f": {field}" in msg
    assert why in msg


def test_the_loaded_spec_carries_its_slam_parameters_resolved_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The loader resolves the slam section once; render (and the simulator, the bag checks) read that set."""
    import mapkeeper.schema.loader as loader_module
    from mapkeeper.render import render
    from mapkeeper.schema import RobotSpec
    from mapkeeper.schema.resolve import resolve_slam
    from mapkeeper.schema.slam import ResolvedSlam

    calls: list[RobotSpec] = []

    def counting(spec: RobotSpec) -> ResolvedSlam:
        calls.append(spec)
        return resolve_slam(spec)

    monkeypatch.setattr(loader_module, "resolve_slam", counting)
    loaded = load_spec(REPO / "specs" / "rosorin.yaml")
    files = render(loaded.with_maps_dir(tmp_path))
    assert len(calls) == 1
    slam = loaded.spec.resolved_slam
    assert slam.parameters["max_laser_range"] == 8.0  # the override
    assert slam.parameters["min_laser_range"] == 0.12  # derived from lidar.range_min
    assert slam.value("transform_publish_period") == 0.02  # the stock file's
    assert slam.value("map_start_pose") is None  # declared without a default
    assert "    max_laser_range: 8.0 # rosorin: COIN-D6 max ~7.94 m (hardware.md)\n" in files["config/slam.yaml"]
    # the resolved spec dumps to JSON as it is (the slam set beside it), with every default applied
    import json

    doc = json.loads(json.dumps({"spec": loaded.spec.model_dump(mode="json"), "slam": slam.to_json()}))
    assert doc["spec"]["maps"]["kept"] == "room" and doc["slam"]["parameters"]["max_laser_range"] == 8.0


def test_a_changed_copy_does_not_carry_a_stale_parameter_set() -> None:
    loaded = load_spec(REPO / "specs" / "rosorin.yaml")
    lidar = loaded.spec.lidar.model_copy(update={"range_max": 20.0})
    changed = loaded.spec.model_copy(update={"lidar": lidar})
    with pytest.raises(RuntimeError, match="not loaded through"):
        _ = changed.resolved_slam
    elsewhere = loaded.spec.model_copy(update={"maps": loaded.spec.maps})
    assert elsewhere.resolved_slam is loaded.spec.resolved_slam
