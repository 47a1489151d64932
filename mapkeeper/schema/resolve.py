"""Resolve a spec's slam section once: stock table + values derived from the spec + overrides.

The loader calls :func:`resolve_slam` right after the models validate, turns its error findings
into ``file:line: field: why`` problems and its warnings into the loaded spec's warnings, and
hands the result to the spec (``RobotSpec.resolved_slam``); render, the simulator and the bag
checks read that and never the overrides themselves.
"""

from __future__ import annotations

from typing import Any

from mapkeeper.schema.models import RobotSpec, SlamOverride
from mapkeeper.schema.slam import (
    DERIVED,
    MAX_RANGE_SLACK_M,
    MAX_RANGE_SLACK_RATIO,
    Change,
    Finding,
    ResolvedSlam,
    SlamLine,
    VersionTable,
    check_declared,
    check_value,
    table,
)

__all__ = ["resolve_slam"]

_LAUNCH_ONLY = ("map_file_name", "map_start_pose", "map_start_at_dock")


class _Resolution:
    """What the steps of :func:`resolve_slam` collect."""

    def __init__(self) -> None:
        self.findings: list[Finding] = []
        self.final: dict[str, Any] = {}
        self.reasons: dict[str, str] = {}
        self.kept: dict[str, Any] = {}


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


def _resolve_derived(spec: RobotSpec, tbl: VersionTable, out: _Resolution) -> None:
    stock = tbl.stock_values()
    for name, value in _derived_values(spec).items():
        checked, why = check_value(tbl.params[name], value)
        if why is not None:
            out.findings.append(Finding(DERIVED[name], f"as slam_toolbox's {name}: {why}"))
            continue
        out.final[name] = checked
        if checked != stock.get(name):
            out.reasons[name] = f"= {DERIVED[name]}"


def _override_problem(name: str, ov: SlamOverride, value: Any, spec: RobotSpec) -> Finding | None:
    """Why an override whose value is typed as declared may still not be set in slam.yaml."""
    where = f"slam.overrides.{name}"
    if name == "mode" and value == "localization":
        return Finding(
            f"{where}.value",
            "mode: localization does not select localization in slam_toolbox 2.6.10 (only the Ceres solver "
            "reads it); in slam.yaml it would also reach the mapping node. The supervisor calls "
            "set_localization_mode; put it in kept_map_parameters if you want the solver setting",
        )
    if name in DERIVED:
        why = _check_derived(name, value, spec)
        if why is not None:
            return Finding(f"{where}.value", why)
    return None


def _resolve_overrides(spec: RobotSpec, tbl: VersionTable, out: _Resolution) -> None:
    stock = tbl.stock_values()
    for name, ov in spec.slam.overrides.items():
        where = f"slam.overrides.{name}"
        problem = check_declared(name, tbl)
        if problem is not None:
            out.findings.append(Finding(where, problem))
            continue
        if name in _LAUNCH_ONLY:
            out.findings.append(
                Finding(
                    where,
                    f"{name} in slam.yaml would also reach the mapping node (slam.launch.py); the navigation "
                    "launch sets the kept graph and start pose from slam.start_order",
                )
            )
            continue
        if ov.value is None:
            if name not in DERIVED:
                out.findings.append(
                    Finding(
                        f"{where}.value",
                        f"a value is required: only derived parameters ({', '.join(DERIVED)}) may give just a reason",
                    )
                )
                continue
            out.reasons[name] = ov.reason
            continue
        value, why = check_value(tbl.params[name], ov.value)
        finding = Finding(f"{where}.value", why) if why is not None else _override_problem(name, ov, value, spec)
        if finding is not None:
            out.findings.append(finding)
            continue
        if name not in DERIVED and name in stock and value == stock[name]:
            out.findings.append(
                Finding(where, f"{value!r} equals the stock value: this override changes nothing", warning=True)
            )
            continue
        out.final[name] = value
        out.reasons[name] = ov.reason


def _kept_problem(name: str, value: Any, spec: RobotSpec) -> Finding | None:
    """A finding about a kept-map parameter whose value is typed as declared (a warning or an error)."""
    where = f"slam.kept_map_parameters.{name}"
    # `mode: localization` here is no trap and gets no warning (the seed's robot sets it on purpose): it
    # reaches only the kept-map node, whose Ceres solver then enables fast node removal
    # (solvers/ceres_solver.cpp:42, 143-145); the supervisor still calls set_localization_mode(true)
    # first. In slam.overrides it would reach the mapping node too, which _override_problem refuses.
    if name == "map_start_at_dock":
        if spec.slam.kept_map_node == "localization_slam_toolbox_node":
            return Finding(
                where,
                "map_start_at_dock is not supported by localization_slam_toolbox_node in 2.6.10: it logs "
                "a warning and starts at (0, 0, 0) of the map; use map_and_localization_slam_toolbox_node",
            )
        if spec.slam.start_order == "safe":
            return Finding(
                where,
                "map_start_at_dock is ignored without map_file_name, which start_order safe never passes "
                "(the supervisor deserializes the kept graph at the start pose)",
            )
        return Finding(
            where,
            "map_start_at_dock never takes effect with start_order seed: nav.launch.py always passes "
            "map_start_pose, and slam_toolbox 2.6.10 reads map_start_at_dock only when map_start_pose is not set "
            "(src/slam_toolbox_common.cpp:336-360); the start pose comes from last_pose.json / home_pose.json",
        )
    return None


def _resolve_kept(spec: RobotSpec, tbl: VersionTable, out: _Resolution) -> None:
    for name, ov in spec.slam.kept_map_parameters.items():
        where = f"slam.kept_map_parameters.{name}"
        problem = check_declared(name, tbl)
        if problem is None and name in ("map_file_name", "map_start_pose"):
            problem = (
                f"{name} is written by the navigation launch from slam.start_order (seed: kept graph + start "
                "pose from last_pose.json; safe: neither) and may not be set here"
            )
        if problem is None and name in DERIVED:
            problem = f"{name} is derived from {DERIVED[name]}; set it there"
        if problem is not None:
            out.findings.append(Finding(where, problem))
            continue
        if ov.value is None:
            out.findings.append(Finding(f"{where}.value", "a value is required for a kept-map parameter"))
            continue
        value, why = check_value(tbl.params[name], ov.value)
        finding = Finding(f"{where}.value", why) if why is not None else _kept_problem(name, value, spec)
        if finding is not None:
            out.findings.append(finding)
            if not finding.warning:
                continue
        out.kept[name] = value


def _lines(spec: RobotSpec, tbl: VersionTable, out: _Resolution) -> tuple[list[SlamLine], dict[str, Any], list[Change]]:
    """slam.yaml's body: the stock file with the final values, then the parameters it does not set."""
    robot = spec.robot.name
    lines: list[SlamLine] = []
    parameters: dict[str, Any] = {}
    changes: list[Change] = []
    for entry in tbl.stock:
        if entry.kind != "param":
            lines.append(entry)
            continue
        name, stock_value, comment = entry.name, entry.value, entry.comment
        value = out.final.get(name, stock_value)
        if name in out.reasons and value != stock_value:
            comment = f"# {robot}: {out.reasons[name]}"
            changes.append(Change(name, stock_value, value, out.reasons[name]))
        lines.append(entry._replace(value=value, comment=comment))
        parameters[name] = value
    extra = [n for n in out.final if n not in parameters]
    if extra:
        lines.append(SlamLine("blank"))
        lines.append(SlamLine("comment", text=f"# {robot}: parameters the stock file does not set"))
        for name in extra:
            reason = out.reasons.get(name, f"= {DERIVED.get(name, 'spec')}")
            lines.append(SlamLine("param", name=name, value=out.final[name], comment=f"# {robot}: {reason}"))
            parameters[name] = out.final[name]
            changes.append(Change(name, None, out.final[name], reason))
    return lines, parameters, changes


def resolve_slam(spec: RobotSpec) -> ResolvedSlam:
    """Apply the stock table, derived values and overrides; collect every finding (never raises)."""
    tbl = table(spec.slam.version)
    out = _Resolution()
    _resolve_derived(spec, tbl, out)
    _resolve_overrides(spec, tbl, out)
    _resolve_kept(spec, tbl, out)
    out.findings.extend(_node_findings(spec, out.final, tbl.stock_values()))
    if out.final.get("enable_interactive_mode", tbl.stock_values().get("enable_interactive_mode")) is True:
        out.findings.append(
            Finding(
                "slam.overrides.enable_interactive_mode",
                "enable_interactive_mode is true (the stock value): it keeps every scan in RAM for RViz; set it "
                "false on a robot",
                warning=True,
            )
        )
    lines, parameters, changes = _lines(spec, tbl, out)
    return ResolvedSlam(
        version=tbl.version,
        lines=tuple(lines),
        parameters=parameters,
        kept_map_parameters=out.kept,
        changes=tuple(changes),
        findings=tuple(out.findings),
    )
