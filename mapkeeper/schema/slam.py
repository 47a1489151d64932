"""slam_toolbox knowledge: the version tables, sane bounds, value checks, and the resolved parameter set.

The stock parameter set of the chosen slam_toolbox release is the base; :mod:`.resolve`
applies the spec's overrides and the values derived from the rest of the spec (frames,
lidar) to it once, when the spec is loaded, into a :class:`ResolvedSlam` that the
spec carries (``RobotSpec.resolved_slam``) for render, the simulator and the bag checks.
This module knows nothing of the spec's models. Every rule's message says why, most of
them from FIELD_NOTES.md:

- types are static in slam_toolbox: a value of another type kills the node at
  start, so ints given for doubles are written as floats and everything else
  that does not match the declared type is an error;
- ``max_laser_range`` also sizes the correlation grid stored in the .posegraph,
  so it follows the lidar's real range and may not sit far above it;
- ``mode`` is read only by the Ceres solver; it never selects localization.
"""

from __future__ import annotations

import math
from types import ModuleType
from typing import Any, NamedTuple

import mapkeeper.schema.slam_2_6_10 as table_2_6_10
from mapkeeper.schema.slam_records import Param, SlamLine

__all__ = [
    "BOUNDS",
    "CHOICES",
    "DERIVED",
    "MAX_RANGE_SLACK_M",
    "MAX_RANGE_SLACK_RATIO",
    "Change",
    "Finding",
    "Param",
    "ResolvedSlam",
    "SlamLine",
    "VersionTable",
    "check_declared",
    "check_value",
    "table",
]

_TABLES: dict[str, ModuleType] = {"2.6.10": table_2_6_10}

_PI = math.pi

BOUNDS: dict[str, tuple[float, float, str]] = {
    "resolution": (0.01, 0.5, "a grid cell finer than 1 cm or coarser than 50 cm is no use to Nav2"),
    "scan_queue_size": (1, 100, "the tf MessageFilter queue"),
    "throttle_scans": (1, 100, "process every Nth scan"),
    "position_covariance_scale": (0.001, 1000.0, "scales the published pose covariance"),
    "yaw_covariance_scale": (0.001, 1000.0, "scales the published pose covariance"),
    "transform_timeout": (0.01, 5.0, "it also future-dates map -> odom"),
    "minimum_time_interval": (0.0, 60.0, "minimum time between processed scans"),
    "tf_buffer_duration": (1.0, 86400.0, "length of the tf buffer in seconds"),
    "transform_publish_period": (0.005, 1.0, "0 never publishes map -> odom and navigation loses the robot"),
    "map_update_interval": (0.5, 3600.0, "/map is rebuilt from every scan each interval"),
    "min_laser_range": (0.0, 10.0, "metres"),
    "max_laser_range": (0.5, 100.0, "it sizes the correlation grid stored in the .posegraph"),
    "minimum_travel_distance": (0.0, 5.0, "metres of travel before a new node"),
    "minimum_travel_heading": (0.0, _PI, "radians of turning before a new node"),
    "scan_buffer_size": (1, 1000, "scans kept for sequential matching"),
    "scan_buffer_maximum_scan_distance": (0.1, 100.0, "metres"),
    "link_match_minimum_response_fine": (0.0, 1.0, "a match response is in [0, 1]"),
    "link_scan_maximum_distance": (0.01, 100.0, "metres"),
    "loop_search_maximum_distance": (0.1, 100.0, "metres"),
    "loop_match_minimum_chain_size": (1, 1000, "scans in a loop candidate chain"),
    "loop_match_maximum_variance_coarse": (0.01, 100.0, "variance of the coarse loop match"),
    "loop_match_minimum_response_coarse": (0.0, 1.0, "a match response is in [0, 1]"),
    "loop_match_minimum_response_fine": (0.0, 1.0, "a match response is in [0, 1]"),
    "correlation_search_space_dimension": (0.05, 10.0, "metres; it bounds how wrong a start pose may be"),
    "correlation_search_space_resolution": (0.001, 0.5, "metres; with max_laser_range it sizes the grid"),
    "correlation_search_space_smear_deviation": (0.001, 1.0, "metres"),
    "loop_search_space_dimension": (0.5, 50.0, "metres"),
    "loop_search_space_resolution": (0.005, 1.0, "metres"),
    "loop_search_space_smear_deviation": (0.001, 1.0, "metres"),
    "distance_variance_penalty": (0.0, 10.0, "matching penalty"),
    "angle_variance_penalty": (0.0, 10.0, "matching penalty"),
    "fine_search_angle_offset": (0.0, 0.5, "radians"),
    "coarse_search_angle_offset": (0.0, _PI, "radians"),
    "coarse_angle_resolution": (0.0001, 1.0, "radians"),
    "minimum_angle_penalty": (0.0, 1.0, "a penalty multiplier floor is in [0, 1]"),
    "minimum_distance_penalty": (0.0, 1.0, "a penalty multiplier floor is in [0, 1]"),
    "min_pass_through": (1, 100, "beams through a cell before it is marked"),
    "occupancy_threshold": (0.0, 1.0, "a hit/pass ratio is in [0, 1]"),
    "stack_size_to_use": (8_000_000, 4_000_000_000, "bytes of stack for serializing large graphs"),
}
"""Sane bounds ``(low, high, why)`` of the numeric parameters (inclusive)."""

CHOICES: dict[str, tuple[str, ...]] = {
    "solver_plugin": ("solver_plugins::CeresSolver",),
    "ceres_linear_solver": ("SPARSE_NORMAL_CHOLESKY", "SPARSE_SCHUR", "ITERATIVE_SCHUR", "CGNR"),
    "ceres_preconditioner": ("JACOBI", "IDENTITY", "SCHUR_JACOBI"),
    "ceres_trust_strategy": ("LEVENBERG_MARQUARDT", "LM", "DOGLEG"),
    "ceres_dogleg_type": ("TRADITIONAL_DOGLEG", "SUBSPACE_DOGLEG"),
    "ceres_loss_function": ("None", "HuberLoss", "CauchyLoss"),
    "mode": ("mapping", "localization"),
}
"""String parameters whose other values slam_toolbox silently replaces (or fails to load)."""

DERIVED: dict[str, str] = {
    "base_frame": "frames.base",
    "odom_frame": "frames.odom",
    "map_frame": "frames.map",
    "scan_topic": "lidar.scan_topic",
    "min_laser_range": "lidar.range_min",
    "max_laser_range": "lidar.range_max",
}
"""Parameters whose value comes from the rest of the spec, and where from."""

MAX_RANGE_SLACK_M = 1.0
"""max_laser_range may sit this far above lidar.range_max (and no more than MAX_RANGE_SLACK_RATIO times it)."""
MAX_RANGE_SLACK_RATIO = 1.25


class VersionTable(NamedTuple):
    """The declared parameters and the stock online-async file of one release."""

    version: str
    params: dict[str, Param]
    stock: tuple[SlamLine, ...]

    def stock_values(self) -> dict[str, Any]:
        """Parameter -> value as the stock mapper_params_online_async.yaml sets it."""
        return {e.name: e.value for e in self.stock if e.kind == "param"}


_CACHE: dict[str, VersionTable] = {}


def table(version: str) -> VersionTable:
    """The table of slam_toolbox ``version`` (KeyError for a release mapkeeper has no table of)."""
    if version not in _CACHE:
        mod = _TABLES[version]
        _CACHE[version] = VersionTable(version, mod.PARAMETERS, mod.STOCK)
    return _CACHE[version]


class Finding(NamedTuple):
    """A problem with the slam section: an error unless ``warning``."""

    field: str
    message: str
    warning: bool = False


class Change(NamedTuple):
    """A parameter whose value differs from the stock file (or that the stock file lacks)."""

    name: str
    stock: Any
    value: Any
    reason: str


class ResolvedSlam(NamedTuple):
    """The slam section with every value final and typed as slam_toolbox declares it."""

    version: str
    lines: tuple[SlamLine, ...]
    parameters: dict[str, Any]
    kept_map_parameters: dict[str, Any]
    changes: tuple[Change, ...]
    findings: tuple[Finding, ...] = ()

    @property
    def errors(self) -> list[Finding]:
        """The findings that make the spec invalid."""
        return [f for f in self.findings if not f.warning]

    def value(self, name: str) -> Any:
        """What the node runs ``name`` with: the rendered slam.yaml's value, else the code default
        (None for a parameter declared without one)."""
        if name in self.parameters:
            return self.parameters[name]
        return table(self.version).params[name].code_default

    def to_json(self) -> dict[str, Any]:
        """The parameter set as a JSON-able document (slam.yaml's values, the kept-map node's extras, changes)."""
        return {
            "version": self.version,
            "parameters": dict(self.parameters),
            "kept_map_parameters": dict(self.kept_map_parameters),
            "changes": [c._asdict() for c in self.changes],
        }


def _type_name(v: Any) -> str:
    if isinstance(v, bool):
        return "a bool"
    if isinstance(v, int):
        return "an int"
    if isinstance(v, float):
        return "a float"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    return type(v).__name__


def _looks_numeric(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def check_value(param: Param, value: Any) -> tuple[Any, str | None]:
    """``(value typed as declared, None)`` or ``(None, why not)`` for ``value`` given to ``param``."""
    why_type = "slam_toolbox's parameters are statically typed: another type kills the node at start"
    t = param.type
    if t == "double":
        if isinstance(value, bool) or not isinstance(value, int | float):
            hint = ""
            if isinstance(value, str) and _looks_numeric(value):
                hint = f" ({value!r} is read as a string: write it with a decimal point, e.g. 1.0e-3)"
            return None, f"declared as a double, got {_type_name(value)} {value!r}{hint}; {why_type}"
        v: Any = float(value)
    elif t == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            return None, f"declared as an integer, got {_type_name(value)} {value!r}; {why_type}"
        v = value
    elif t == "bool":
        if not isinstance(value, bool):
            return None, f"declared as a bool (true/false), got {_type_name(value)} {value!r}; {why_type}"
        v = value
    elif t == "string":
        if not isinstance(value, str):
            return None, f"declared as a string, got {_type_name(value)} {value!r}; {why_type}"
        v = value
    else:  # double_array
        if not isinstance(value, list) or any(isinstance(x, bool) or not isinstance(x, int | float) for x in value):
            return None, f"declared as an array of doubles, got {_type_name(value)} {value!r}; {why_type}"
        v = [float(x) for x in value]
        if param.name == "map_start_pose" and len(v) != 3:
            return None, f"map_start_pose is [x, y, yaw] (3 numbers), got {len(v)}; slam_toolbox starts at the origin"
    if param.name in BOUNDS and isinstance(v, int | float):
        lo, hi, why = BOUNDS[param.name]
        if not math.isfinite(v) or not lo <= v <= hi:
            return None, f"{v!r} is outside the sane range [{lo}, {hi}] ({why})"
    if param.name in CHOICES and v not in CHOICES[param.name]:
        return None, (
            f"{v!r} is not one of {', '.join(CHOICES[param.name])}: slam_toolbox {param.name} silently "
            "falls back to another value (or fails to load)"
        )
    return v, None


def _unknown(name: str, tbl: VersionTable) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(tbl.params), n=1, cutoff=0.6)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return f"slam_toolbox {tbl.version} has no parameter {name!r}{hint}"


def check_declared(name: str, tbl: VersionTable) -> str | None:
    """Why ``name`` may not be set in this release (unknown, a state mirror, lifelong-only), or None."""
    p = tbl.params.get(name)
    if p is None:
        return _unknown(name, tbl)
    if p.kind == "state":
        return f"{name} is set by the node itself to mirror its state; writing it has no effect"
    if p.kind == "lifelong":
        return f"{name} is read only by the lifelong node, which the apt package does not install"
    return None
