"""The slam section's rules: types as ROS declares them, derived values, traps of 2.6.10; each says why."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from mapkeeper.errors import SpecError
from mapkeeper.schema import parse_spec
from mapkeeper.schema.slam import check_value, table
from tests.helpers import REPO
from tests.schema.patching import load_patched

SEED = (REPO / "specs" / "rosorin.yaml").read_text(encoding="utf-8")


def _override(name: str, value: Any = None, reason: str = "test") -> dict[str, Any]:
    body: dict[str, Any] = {"reason": reason}
    if value is not None:
        body["value"] = value
    return {"slam": {"overrides": {name: body}}}


def _kept(name: str, value: Any) -> dict[str, Any]:
    return {"slam": {"kept_map_parameters": {name: {"value": value, "reason": "test"}}}}


def _error(patch: dict[str, Any]) -> str:
    with pytest.raises(SpecError) as exc:
        load_patched(patch)
    assert exc.value.exit_code == 2
    return str(exc.value)


def test_seed_spec_resolves_to_the_six_changes() -> None:
    loaded = load_patched({})
    resolved = loaded.spec.resolved_slam
    assert [c.name for c in resolved.changes] == [
        "base_frame",
        "min_laser_range",
        "max_laser_range",
        "enable_interactive_mode",
        "minimum_travel_distance",
        "minimum_travel_heading",
    ]
    assert resolved.parameters["base_frame"] == "base_link"
    assert resolved.parameters["min_laser_range"] == 0.12
    assert resolved.kept_map_parameters == {"mode": "localization"}


def test_int_for_a_double_becomes_a_float() -> None:
    loaded = load_patched(_override("minimum_travel_distance", 1))
    value = loaded.spec.resolved_slam.parameters["minimum_travel_distance"]
    assert value == 1.0
    assert type(value) is float


def test_int_for_a_double_in_kept_map_parameters_becomes_a_float() -> None:
    loaded = load_patched(_kept("transform_timeout", 1))
    value = loaded.spec.resolved_slam.kept_map_parameters["transform_timeout"]
    assert type(value) is float


def test_int_array_for_a_double_array_becomes_floats() -> None:
    p = table("2.6.10").params["map_start_pose"]
    value, why = check_value(p, [0, 1, 2])
    assert why is None
    assert value == [0.0, 1.0, 2.0]
    assert all(type(v) is float for v in value)
    _, why = check_value(p, [0.0, 1.0])
    assert why is not None and "3 numbers" in why


@pytest.mark.parametrize(
    ("name", "value", "why"),
    [
        ("minimum_travel_distance", "0.2", "declared as a double, got a string"),
        ("minimum_travel_distance", True, "declared as a double, got a bool"),
        ("minimum_travel_distance", [0.2], "declared as a double, got a list"),
        ("throttle_scans", 1.0, "declared as an integer, got a float"),
        ("throttle_scans", True, "declared as an integer, got a bool"),
        ("use_scan_matching", "yes", "declared as a bool"),
        ("correlation_search_space_resolution", "1e-3", "write it with a decimal point"),
    ],
)
def test_wrong_types_are_errors(name: str, value: Any, why: str) -> None:
    msg = _error(_override(name, value))
    assert f"slam.overrides.{name}.value: " in msg
    assert why in msg
    assert "kills the node at start" in msg


def test_bool_in_a_list_is_an_error() -> None:
    msg = _error({"slam": {"overrides": {"minimum_travel_distance": {"value": [True, 0], "reason": "x"}}}})
    assert "numbers or strings only" in msg


def test_unknown_parameter_has_a_did_you_mean_and_its_line() -> None:
    text = SEED.replace("    minimum_travel_distance:", "    minimum_travel_distanse:")
    with pytest.raises(SpecError) as exc:
        parse_spec(text, Path("specs/rosorin.yaml"))
    line = text.splitlines().index("    minimum_travel_distanse:") + 1
    msg = str(exc.value)
    assert f"specs/rosorin.yaml:{line}: slam.overrides.minimum_travel_distanse: slam_toolbox 2.6.10 has no" in msg
    assert "did you mean 'minimum_travel_distance'?" in msg


@pytest.mark.parametrize(
    ("name", "value", "why"),
    [
        ("resolution", 0.0, "outside the sane range"),
        ("transform_publish_period", 0.0, "never publishes map -> odom"),
        ("loop_match_minimum_response_fine", 1.5, "outside the sane range [0.0, 1.0]"),
        ("throttle_scans", 0, "outside the sane range"),
        ("ceres_linear_solver", "DENSE_QR", "silently falls back"),
    ],
)
def test_values_outside_sane_bounds_are_errors(name: str, value: Any, why: str) -> None:
    assert why in _error(_override(name, value))


def test_state_mirrors_and_lifelong_parameters_are_errors() -> None:
    assert "writing it has no effect" in _error(_override("paused_new_measurements", False))
    assert "lifelong node" in _error(_override("lifelong_minimum_score", 0.2))


def test_max_laser_range_error_names_file_line_and_field() -> None:
    text = SEED.replace("      value: 8.0\n", "      value: 20.0\n")
    with pytest.raises(SpecError) as exc:
        parse_spec(text, Path("specs/rosorin.yaml"))
    line = text.splitlines().index("      value: 20.0") + 1
    msg = str(exc.value)
    assert f"specs/rosorin.yaml:{line}: slam.overrides.max_laser_range.value: 20.0 is far above" in msg
    assert "correlation grid" in msg


@pytest.mark.parametrize(
    ("value", "ok", "why"),
    [
        (7.94, True, ""),
        (8.0, True, ""),
        (8.9, True, ""),
        (9.0, False, "far above lidar.range_max"),
        (7.5, False, "below lidar.range_max"),
    ],
)
def test_max_laser_range_follows_the_lidar(value: float, ok: bool, why: str) -> None:
    patch = _override("max_laser_range", value)
    if ok:
        assert load_patched(patch).spec.resolved_slam.parameters["max_laser_range"] == value
    else:
        assert why in _error(patch)


def test_far_above_is_relative_for_short_lidars() -> None:
    patch = {"lidar": {"range_max": 3.5}, "slam": {"overrides": {"max_laser_range": {"value": 4.5, "reason": "x"}}}}
    assert "limit 4.38" in _error(patch)


def test_derived_values_come_from_the_spec() -> None:
    loaded = load_patched({"lidar": {"range_min": 0.15, "range_max": 11.0}, "slam": {"overrides": None}})
    resolved = loaded.spec.resolved_slam
    assert resolved.parameters["min_laser_range"] == 0.15
    assert resolved.parameters["max_laser_range"] == 11.0
    assert resolved.parameters["base_frame"] == "base_link"
    changed = {c.name: c.reason for c in resolved.changes}
    assert changed["max_laser_range"] == "= lidar.range_max"
    assert changed["base_frame"] == "= frames.base"


def test_min_laser_range_below_the_reader_is_an_error() -> None:
    msg = _error(_override("min_laser_range", 0.05))
    assert "below lidar.range_min 0.12" in msg
    assert "self-returns" in msg


def test_base_frame_not_among_the_frames_is_an_error() -> None:
    msg = _error(_override("base_frame", "base_footprint"))
    assert "slam.overrides.base_frame.value: 'base_footprint' differs from frames.base 'base_link'" in msg


def test_a_derived_override_may_give_only_a_reason() -> None:
    resolved = load_patched({}).spec.resolved_slam
    reasons = {c.name: c.reason for c in resolved.changes}
    assert reasons["base_frame"] == "no base_footprint frame"


def test_a_plain_override_needs_a_value() -> None:
    assert "a value is required" in _error(_override("resolution"))


def test_mode_localization_in_overrides_is_an_error() -> None:
    msg = _error(_override("mode", "localization"))
    assert "does not select localization" in msg


def test_the_bundled_example_spec_is_clean() -> None:
    """specs/rosorin.yaml (the seed's robot, values as the seed has them) loads without a single warning:
    its kept-map `mode: localization` only changes the Ceres solver (solvers/ceres_solver.cpp:143-145),
    which is what the seed wants; nothing a newcomer has to act on."""
    loaded = parse_spec(SEED, Path("specs/rosorin.yaml"))
    assert loaded.warnings == []
    assert loaded.spec.resolved_slam.kept_map_parameters == {"mode": "localization"}


def test_map_start_at_dock_with_the_localization_node_is_an_error() -> None:
    patch = {
        "slam": {
            "kept_map_node": "localization_slam_toolbox_node",
            "start_order": "seed",
            "kept_map_parameters": {"map_start_at_dock": {"value": True, "reason": "dock"}},
        }
    }
    assert "not supported by localization_slam_toolbox_node" in _error(patch)


def test_map_start_at_dock_is_ignored_in_the_safe_order() -> None:
    assert "ignored without map_file_name" in _error(_kept("map_start_at_dock", True))


def test_map_start_at_dock_never_takes_effect_in_the_seed_order() -> None:
    """nav.launch.py (seed order) always passes map_start_pose, which 2.6.10 reads before map_start_at_dock
    (src/slam_toolbox_common.cpp:341-357): the dock setting could never act, so it is refused."""
    patch = _kept("map_start_at_dock", True)
    patch["slam"]["start_order"] = "seed"
    msg = _error(patch)
    assert "slam.kept_map_parameters.map_start_at_dock: map_start_at_dock never takes effect" in msg
    assert "slam_toolbox_common.cpp:336-360" in msg


def test_launch_only_parameters_are_refused_in_slam_yaml_and_kept_parameters() -> None:
    assert "would also reach the mapping node" in _error(_override("map_file_name", "/x/room"))
    assert "written by the navigation launch" in _error(_kept("map_start_pose", [0.0, 0.0, 0.0]))


def test_override_equal_to_stock_is_a_warning() -> None:
    loaded = load_patched(_override("resolution", 0.05))
    assert any("equals the stock value" in w.message for w in loaded.warnings)


def test_interactive_mode_left_on_is_a_warning() -> None:
    loaded = load_patched({"slam": {"overrides": {"enable_interactive_mode": None}}})
    assert any("keeps every scan in RAM" in w.message for w in loaded.warnings)


def test_several_problems_are_reported_together() -> None:
    patch = {
        "slam": {
            "overrides": {
                "throttle_scans": {"value": 1.5, "reason": "x"},
                "resolutoin": {"value": 0.05, "reason": "x"},
            }
        }
    }
    msg = _error(patch)
    assert "2 problems" in msg
    assert "throttle_scans" in msg
    assert "resolutoin" in msg


def test_a_derived_value_out_of_bounds_points_at_its_source() -> None:
    msg = _error({"lidar": {"range_max": 150.0}, "slam": {"overrides": {"max_laser_range": {"value": None}}}})
    assert "lidar.range_max: as slam_toolbox's max_laser_range: 150.0 is outside the sane range" in msg


def test_the_seed_start_order_is_a_warning_that_explains_the_trap() -> None:
    loaded = load_patched({"slam": {"start_order": "seed"}})
    [w] = [w for w in loaded.warnings if w.field == "slam.start_order"]
    assert "becomes a permanent node" in w.message


def test_the_localization_node_cannot_grow_the_kept_graph() -> None:
    loaded = load_patched({"slam": {"kept_map_node": "localization_slam_toolbox_node"}})
    assert any(w.field == "slam.kept_map_node" and "never grows" in w.message for w in loaded.warnings)


def test_scan_filter_settings_do_not_reach_map_and_localization() -> None:
    loaded = load_patched(_override("throttle_scans", 2))
    [w] = [w for w in loaded.warnings if w.field == "slam.overrides.throttle_scans"]
    assert "skips the scan filter" in w.message
    assert not [w for w in load_patched({}).warnings if "scan filter" in w.message]
