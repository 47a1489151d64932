"""slam_toolbox knowledge: the version tables, sane bounds, and the spec's slam section resolved.

The stock parameter set of the chosen slam_toolbox release is the base; the
spec's overrides and the values derived from the rest of the spec (frames,
lidar) are applied to it here, once, for the validator and the generator alike.
Every rule's message says why, most of them from FIELD_NOTES.md:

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
from typing import TYPE_CHECKING, Any, NamedTuple

from mapkeeper.schema import slam_2_6_10
from mapkeeper.schema.slam_records import Param, SlamLine

if TYPE_CHECKING:
    from mapkeeper.schema.models import RobotSpec, SlamOverride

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
    "resolve_slam",
    "table",
]

_TABLES: dict[str, ModuleType] = {"2.6.10": slam_2_6_10}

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

_LAUNCH_ONLY = ("map_file_name", "map_start_pose", "map_start_at_dock")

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


def _derived_values(spec: RobotSpec) -> dict[str, Any]:
    return {
        "base_frame": spec.frames.base,
        "odom_frame": spec.frames.odom,
        "map_frame": spec.frames.map,
        "scan_topic": spec.lidar.scan_topic,
        "min_laser_range": float(spec.lidar.range_min),
        "max_laser_range": float(spec.lidar.range_max),
    }


def _check_derived(name: str, value: Any, spec: RobotSpec) -> str | None:
    source = DERIVED[name]
    derived = _derived_values(spec)[name]
    lidar = spec.lidar
    if name == "min_laser_range":
        if value < lidar.range_min:
            return (
                f"{value} is below lidar.range_min {lidar.range_min}: readings nearer than that are the robot's "
                "own body (self-returns) and would be mapped as walls"
            )
        if value >= lidar.range_max:
            return f"{value} is not below lidar.range_max {lidar.range_max}: nothing would be left to map"
        return None
    if name == "max_laser_range":
        limit = min(lidar.range_max + MAX_RANGE_SLACK_M, lidar.range_max * MAX_RANGE_SLACK_RATIO)
        if value < lidar.range_max:
            return (
                f"{value} is below lidar.range_max {lidar.range_max}: readings the lidar really delivers would "
                "be dropped (lower lidar.range_max if the far readings are not trustworthy)"
            )
        if value > limit:
            return (
                f"{value} is far above lidar.range_max {lidar.range_max} (limit {limit:.2f}): max_laser_range also "
                "sizes the correlation grid stored in the .posegraph (about 3.2 MB at 8 m, 16 MB at 20 m)"
            )
        return None
    if value != derived:
        what = "frame" if name.endswith("_frame") else "topic"
        return (
            f"{value!r} differs from {source} {derived!r}: slam_toolbox would use a {what} the rest of the spec "
            f"does not know; change {source} instead (or give only a reason)"
        )
    return None


# Read by the ROS-level scan filter (shouldProcessScan), which map_and_localization skips (parameters.csv).
_SKIPPED_BY_MAP_AND_LOCALIZATION = ("throttle_scans", "minimum_time_interval")


def _node_findings(spec: RobotSpec, final: dict[str, Any], stock: dict[str, Any]) -> list[Finding]:
    """Warnings about what the chosen nodes and start order really do with the settings (FIELD_NOTES.md)."""
    out: list[Finding] = []
    slam = spec.slam
    if slam.start_order == "seed":
        out.append(
            Finding(
                "slam.start_order",
                "seed: the node loads the kept graph at launch at the remembered start pose, and the first scan "
                "after loading becomes a permanent node near that pose before any supervisor call (search "
                "window +-0.25 m, +-20 deg); a wrong start pose spoils the graph (doubled walls). 'safe' starts "
                "without the graph and deserializes it after set_localization_mode(true)",
                warning=True,
            )
        )
    if slam.kept_map_node == "localization_slam_toolbox_node":
        out.append(
            Finding(
                "slam.kept_map_node",
                "localization_slam_toolbox_node has no set_localization_mode: it never maps, so the kept graph "
                "never grows and the supervisor cannot switch it; map_and_localization_slam_toolbox_node can",
                warning=True,
            )
        )
    if slam.kept_map_node == "map_and_localization_slam_toolbox_node":
        for name in _SKIPPED_BY_MAP_AND_LOCALIZATION:
            if name in slam.overrides and name in final and final[name] != stock.get(name):
                out.append(
                    Finding(
                        f"slam.overrides.{name}",
                        f"map_and_localization_slam_toolbox_node skips the scan filter that reads {name}: it "
                        "changes only the mapping node (slam.launch.py, exploration)",
                        warning=True,
                    )
                )
    return out


def resolve_slam(spec: RobotSpec) -> ResolvedSlam:
    """Apply the stock table, derived values and overrides; collect every finding (never raises)."""
    tbl = table(spec.slam.version)
    robot = spec.robot.name
    stock = tbl.stock_values()
    derived = _derived_values(spec)
    findings: list[Finding] = []
    final: dict[str, Any] = {}
    reasons: dict[str, str] = {}

    for name, value in derived.items():
        checked, why = check_value(tbl.params[name], value)
        if why is not None:
            findings.append(Finding(DERIVED[name], f"as slam_toolbox's {name}: {why}"))
            continue
        final[name] = checked
        if checked != stock.get(name):
            reasons[name] = f"= {DERIVED[name]}"

    overrides: dict[str, SlamOverride] = spec.slam.overrides
    for name, ov in overrides.items():
        where = f"slam.overrides.{name}"
        problem = check_declared(name, tbl)
        if problem is not None:
            findings.append(Finding(where, problem))
            continue
        if name in _LAUNCH_ONLY:
            findings.append(
                Finding(
                    where,
                    f"{name} in slam.yaml would also reach the mapping node (slam.launch.py); the navigation "
                    "launch sets the kept graph and start pose from slam.start_order",
                )
            )
            continue
        if ov.value is None:
            if name not in DERIVED:
                findings.append(
                    Finding(
                        f"{where}.value",
                        f"a value is required: only derived parameters ({', '.join(DERIVED)}) may give just a reason",
                    )
                )
                continue
            reasons[name] = ov.reason
            continue
        value, why = check_value(tbl.params[name], ov.value)
        if why is not None:
            findings.append(Finding(f"{where}.value", why))
            continue
        if name == "mode" and value == "localization":
            findings.append(
                Finding(
                    f"{where}.value",
                    "mode: localization does not select localization in slam_toolbox 2.6.10 (only the Ceres solver "
                    "reads it); in slam.yaml it would also reach the mapping node. The supervisor calls "
                    "set_localization_mode; put it in kept_map_parameters if you want the solver setting",
                )
            )
            continue
        if name in DERIVED:
            why = _check_derived(name, value, spec)
            if why is not None:
                findings.append(Finding(f"{where}.value", why))
                continue
        if name not in DERIVED and name in stock and value == stock[name]:
            findings.append(
                Finding(where, f"{value!r} equals the stock value: this override changes nothing", warning=True)
            )
            continue
        final[name] = value
        reasons[name] = ov.reason

    kept: dict[str, Any] = {}
    for name, ov in spec.slam.kept_map_parameters.items():
        where = f"slam.kept_map_parameters.{name}"
        problem = check_declared(name, tbl)
        if problem is not None:
            findings.append(Finding(where, problem))
            continue
        if name in ("map_file_name", "map_start_pose"):
            findings.append(
                Finding(
                    where,
                    f"{name} is written by the navigation launch from slam.start_order (seed: kept graph + start "
                    "pose from last_pose.json; safe: neither) and may not be set here",
                )
            )
            continue
        if name in DERIVED:
            findings.append(Finding(where, f"{name} is derived from {DERIVED[name]}; set it there"))
            continue
        if ov.value is None:
            findings.append(Finding(f"{where}.value", "a value is required for a kept-map parameter"))
            continue
        value, why = check_value(tbl.params[name], ov.value)
        if why is not None:
            findings.append(Finding(f"{where}.value", why))
            continue
        if name == "mode" and value == "localization":
            findings.append(
                Finding(
                    where,
                    "mode: localization only changes the Ceres solver (faster node removal, about twice the "
                    "memory); map_and_localization still starts in mapping, and the supervisor still calls "
                    "set_localization_mode(true) before anything else",
                    warning=True,
                )
            )
        if name == "map_start_at_dock":
            if spec.slam.kept_map_node == "localization_slam_toolbox_node":
                findings.append(
                    Finding(
                        where,
                        "map_start_at_dock is not supported by localization_slam_toolbox_node in 2.6.10: it logs "
                        "a warning and starts at (0, 0, 0) of the map; use map_and_localization_slam_toolbox_node",
                    )
                )
                continue
            if spec.slam.start_order == "safe":
                findings.append(
                    Finding(
                        where,
                        "map_start_at_dock is ignored without map_file_name, which start_order safe never passes "
                        "(the supervisor deserializes the kept graph at the start pose)",
                    )
                )
                continue
        kept[name] = value

    findings.extend(_node_findings(spec, final, stock))

    if final.get("enable_interactive_mode", stock.get("enable_interactive_mode")) is True:
        findings.append(
            Finding(
                "slam.overrides.enable_interactive_mode",
                "enable_interactive_mode is true (the stock value): it keeps every scan in RAM for RViz; set it "
                "false on a robot",
                warning=True,
            )
        )

    lines: list[SlamLine] = []
    parameters: dict[str, Any] = {}
    changes: list[Change] = []
    for entry in tbl.stock:
        if entry.kind != "param":
            lines.append(entry)
            continue
        name, stock_value, comment = entry.name, entry.value, entry.comment
        value = final.get(name, stock_value)
        if name in reasons and value != stock_value:
            comment = f"# {robot}: {reasons[name]}"
            changes.append(Change(name, stock_value, value, reasons[name]))
        lines.append(entry._replace(value=value, comment=comment))
        parameters[name] = value
    extra = [n for n in final if n not in parameters]
    if extra:
        lines.append(SlamLine("blank"))
        lines.append(SlamLine("comment", text=f"# {robot}: parameters the stock file does not set"))
        for name in extra:
            reason = reasons.get(name, f"= {DERIVED.get(name, 'spec')}")
            lines.append(SlamLine("param", name=name, value=final[name], comment=f"# {robot}: {reason}"))
            parameters[name] = final[name]
            changes.append(Change(name, None, final[name], reason))
    return ResolvedSlam(
        version=tbl.version,
        lines=tuple(lines),
        parameters=parameters,
        kept_map_parameters=kept,
        changes=tuple(changes),
        findings=tuple(findings),
    )
