"""Turn an existing robot's slam_toolbox parameter file into a spec fragment that validates.

The file is read as the node reads it (:mod:`.rosparams`: rcl's parser, rclcpp's
node-name matching, launch_ros's substitutions), so every layout a Humble node
accepts imports: ``slam_toolbox:``, ``/slam_toolbox:``, ``/**:`` alone,
``/**:`` -> ``slam_toolbox:``, ``/**:`` -> ``"*":``, namespaced keys and
``$(var namespace)/slam_toolbox:``. Each parameter the node gets then goes where
the spec keeps it:

- a value that differs from the stock mapper_params_online_async.yaml becomes a
  ``slam.overrides`` entry (reason from the line's comment, ``# robot: why``);
- parameters derived from the rest of the spec (``base_frame`` from
  ``frames.base``, ``scan_topic`` / ``min_laser_range`` / ``max_laser_range`` from
  ``lidar``, see :data:`~mapkeeper.schema.slam.DERIVED`) become the ``frames`` and
  ``lidar`` values that render them back exactly;
- ``mode: localization`` goes to ``slam.kept_map_parameters`` (only the Ceres
  solver reads it); ``map_file_name`` with a start pose or the dock is the start
  order (``slam.start_order``), and ``map_start_pose`` / ``map_start_at_dock`` are
  dropped with the reason, because mapkeeper's launch and supervisor set them;
- parameters the file does not set ran at slam_toolbox's code default; where that
  differs from the stock value the rendered slam.yaml would write, the code default
  is imported as an override so the robot keeps running what it ran.

A value the node would refuse (another type than declared), one outside the sane
bounds and an unknown parameter are errors: the import is refused (exit 2).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mapkeeper.errors import SpecError
from mapkeeper.schema._types import shown
from mapkeeper.schema.rclscalar import rcl_scalar
from mapkeeper.schema.rosparams import (
    PARAMS_KEY,
    RosValue,
    raise_refused,
    read_param_file,
    resolve_node,
    validate_node_fqn,
)
from mapkeeper.schema.slam import (
    DERIVED,
    Param,
    VersionTable,
    check_declared,
    check_value,
    table,
)

__all__ = ["DEFAULT_NODE", "ImportResult", "import_slam_yaml"]

DEFAULT_NODE = "/slam_toolbox"
"""The node mapkeeper's launch files start (name='slam_toolbox', no namespace)."""

_KEY_LINE = re.compile(r"^\s*(?P<name>[A-Za-z_][A-Za-z0-9_.]*)\s*:(?P<rest>.*)$")
_ROBOT_PREFIX = re.compile(r"^[A-Za-z0-9_.-]+:\s*")
_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")  # what strtod reads whole

# rclcpp declares use_sim_time on every node (rclcpp/src/rclcpp/time_source.cpp 247-252); it is no
# slam_toolbox parameter, and mapkeeper's launch files run the robot on its own clock.
_ROS_DECLARED = {
    "use_sim_time": "declared by every rclcpp node (time_source.cpp:247-252), not by slam_toolbox; mapkeeper's "
    "launch files run slam_toolbox on the robot's clock, so a simulation setting is not imported",
}

_START = ("map_file_name", "map_start_pose", "map_start_at_dock")

_ROS_TYPE = {"double": "double", "int": "integer", "bool": "bool", "string": "string", "double_array": "double_array"}
_TYPE_WHY = (
    "slam_toolbox declares its parameters statically typed, so rclcpp refuses a value of another type and the node "
    "does not start (rclcpp node_parameters.cpp:420-454)"
)


def _show(v: Any) -> str:
    """A value as it reads in a parameter file (true, 0.05, 'JACOBI')."""
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(v)


def _jsonable(v: Any) -> Any:
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    return v


@dataclass
class ImportResult:
    """What a slam_toolbox parameter file amounts to in the spec's terms."""

    source: str
    version: str
    node: str
    blocks: list[dict[str, Any]] = field(default_factory=list)
    """The file's blocks that apply to the node, in the order rclcpp applies them."""
    other_blocks: list[dict[str, Any]] = field(default_factory=list)
    frames: dict[str, Any] = field(default_factory=dict)
    lidar: dict[str, Any] = field(default_factory=dict)
    start_order: str | None = None
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    kept_map_parameters: dict[str, dict[str, Any]] = field(default_factory=dict)
    routed: list[dict[str, Any]] = field(default_factory=list)
    """Parameters that went somewhere else than slam.overrides (frames, lidar, start order, kept map)."""
    dropped: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    not_set: list[dict[str, Any]] = field(default_factory=list)
    notes: list[dict[str, Any]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No value the node would refuse and no unknown parameter."""
        return not self.errors

    def fragment(self) -> dict[str, Any]:
        """The spec fragment: merge frames and lidar; replace slam.overrides and slam.kept_map_parameters."""
        slam: dict[str, Any] = {"version": self.version}
        if self.start_order is not None:
            slam["start_order"] = self.start_order
        slam["overrides"] = self.overrides
        slam["kept_map_parameters"] = self.kept_map_parameters
        return {"frames": self.frames, "lidar": self.lidar, "slam": slam}

    def not_set_summary(self) -> str | None:
        """One line for every stock parameter the file leaves out (None when it sets them all)."""
        if not self.not_set:
            return None
        differ = [m for m in self.not_set if m["imported"]]
        same = len(self.not_set) - len(differ)
        text = (
            f"{len(self.not_set)} stock parameter(s) not set in the file: a node started with only this file ran "
            f"them at slam_toolbox's code defaults; {same} equal the stock values mapkeeper writes"
        )
        if differ:
            text += f", {len(differ)} differ and are imported with the code default the node really used:"
        return text

    def raise_errors(self) -> None:
        """SpecError (exit 2) listing every value the node or the spec refuses (and unknown names); else nothing."""
        raise_refused(self.source, self.errors, "the node or the spec")

    def to_json(self) -> dict[str, Any]:
        """The whole result as one JSON document (``ok`` and ``errors`` as every --json error document)."""
        return {
            "ok": self.ok,
            "source": self.source,
            "version": self.version,
            "node": self.node,
            "blocks": self.blocks,
            "other_blocks": self.other_blocks,
            "fragment": self.fragment() if self.ok else None,
            "routed": [{**r, "value": _jsonable(r["value"])} for r in self.routed],
            "dropped": [{**d, "value": _jsonable(d["value"])} for d in self.dropped],
            "errors": [{"file": self.source, **e} for e in self.errors],
            "not_set": self.not_set,
            "not_set_summary": self.not_set_summary(),
            "notes": self.notes,
        }


def _comments(text: str) -> dict[int, str]:
    """line -> comment text of every ``name: value  # comment`` line (comment-only lines skipped)."""
    out: dict[int, str] = {}
    for i, raw in enumerate(text.splitlines(), start=1):
        if raw.lstrip().startswith("#"):
            continue
        m = _KEY_LINE.match(raw)
        if not m:
            continue
        rest = m["rest"]
        # a '#' starts a comment only after whitespace, and not inside quotes (good enough for ROS files)
        cm = re.search(r"\s#(.*)$", rest)
        if cm and rest.count("'") % 2 == 0 and rest.count('"') % 2 == 0:
            out[i] = cm.group(1).strip()
    return out


def _reason(comment: str, stock_comment: str) -> str:
    """The reason written on a changed line: ``# rosorin: why`` -> ``why``; a bare marker or the stock
    file's own comment left on the line says nothing."""
    comment = " ".join(comment.split())  # a tab in a comment is no character for a rendered file
    if not comment or comment == " ".join(stock_comment.split()):
        return ""
    m = _ROBOT_PREFIX.match(comment)
    if m:
        return comment[m.end() :].strip()
    if re.fullmatch(r"[A-Za-z0-9_.-]+", comment):
        return ""
    return comment.replace("#", "").strip()


def _code_default(p: Param, given: dict[str, RosValue], tbl: VersionTable) -> Any:
    """What slam_toolbox uses when ``p`` is not set, typed as declared; None when it has no value.

    A default taken from another parameter (``minimum_time_interval`` from ``transform_timeout``) is that
    parameter's value as the node got it from the file, else its own code default.
    """
    if p.default_from:
        if p.default_from in given:
            return given[p.default_from].value
        return tbl.params[p.default_from].code_default
    return p.code_default


def _type_error(p: Param, v: RosValue) -> str | None:
    """Why rclcpp refuses ``v`` for ``p``, or None when the types agree."""
    want = _ROS_TYPE[p.type]
    if v.kind == want:
        return None
    hint = ""
    if want == "double" and v.kind == "integer":
        hint = f" (write {v.value}.0)"
    elif want == "double_array" and v.kind == "integer_array":
        hint = " (write every number with a decimal point, e.g. [0.0, 0.0, 0.0])"
    elif v.kind == "string" and want in ("double", "integer"):
        if rcl_scalar(v.value, quoted=False)[0] in ("integer", "double"):
            hint = " (it is quoted: rcl reads a quoted scalar as a string, parse.c:138-139, 159-160)"
        elif _DECIMAL.fullmatch(v.value):
            hint = (
                " (the number is out of range: strtoll/strtod set ERANGE and rcl keeps it as a string, parse.c:137-201)"
            )
    elif v.kind == "string" and want == "bool":
        hint = " (rcl reads true/false, yes/no, on/off, y/n unquoted as bools, parse.c:90-135)"
    return f"declared as {want.replace('_', ' ')}, but rcl reads {v.describe()} from the file{hint}: {_TYPE_WHY}"


class _Importer:
    def __init__(self, result: ImportResult, tbl: VersionTable, comments: dict[int, str], file_name: str) -> None:
        self.r = result
        self.tbl = tbl
        self.stock = tbl.stock_values()
        self.stock_comments = {e.name: e.comment.lstrip("#").strip() for e in tbl.stock if e.kind == "param"}
        self.comments = comments
        self.default_reason = f"imported from {file_name}"

    def reason(self, name: str, v: RosValue) -> str:
        return _reason(self.comments.get(v.line, ""), self.stock_comments.get(name, ""))

    def error(self, name: str, v: RosValue | None, message: str) -> None:
        self.r.errors.append({"line": v.line if v else None, "field": shown(name), "message": message})

    def drop(self, name: str, v: RosValue, message: str) -> None:
        self.r.dropped.append({"name": name, "line": v.line, "value": v.value, "message": message})

    def route(self, name: str, v: RosValue, to: str, message: str) -> None:
        self.r.routed.append({"name": name, "line": v.line, "value": v.value, "to": to, "message": message})

    def checked(self, name: str, v: RosValue) -> Any | None:
        """The value if the node takes it and it is sane; else an error is recorded and None returned."""
        p = self.tbl.params[name]
        why = _type_error(p, v)
        if why is None:
            typed, why = check_value(p, v.value)
            if why is None and isinstance(typed, float) and not math.isfinite(typed):
                why = f"{typed!r} is no usable setting for {name}"
            if why is None:
                return typed
        self.error(name, v, why)
        return None

    def one(self, name: str, v: RosValue) -> tuple[str, Any] | None:
        """Place one parameter; returns ``(name, value)`` of the start-order parameters for later."""
        if name in _ROS_DECLARED:
            self.drop(name, v, _ROS_DECLARED[name])
            return None
        problem = check_declared(name, self.tbl)
        p = self.tbl.params.get(name)
        if p is None:
            self.error(name, v, f"{problem}: the node never declares it, so rclcpp ignores the value")
            return None
        if problem is not None:
            self.drop(name, v, problem)
            return None
        value = self.checked(name, v)
        if value is None:
            return None
        if name in _START:
            return name, value
        reason = self.reason(name, v)
        if name in DERIVED:
            section, key = DERIVED[name].split(".")
            getattr(self.r, section)[key] = value
            self.route(name, v, DERIVED[name], f"{DERIVED[name]} {_show(value)} renders {name}: {_show(value)}")
            if reason:
                self.r.overrides[name] = {"reason": reason}
            return None
        if name == "mode" and value == "localization":
            self.r.kept_map_parameters[name] = {
                "value": value,
                "reason": reason or f"{self.default_reason}; only the Ceres solver reads it",
            }
            self.route(
                name,
                v,
                "slam.kept_map_parameters.mode",
                "mode: localization never selects localization in 2.6.10 (only the Ceres solver reads it: faster "
                "node removal, about twice the memory); in slam.yaml it would also reach the mapping node, so it "
                "goes to the kept-map node only. The supervisor switches to localization with set_localization_mode",
            )
            return None
        if name in self.stock and value == self.stock[name]:
            return None
        self.r.overrides[name] = {"value": value, "reason": reason or self.default_reason}
        return None

    def start(self, given: dict[str, tuple[Any, RosValue]]) -> None:
        """Route map_file_name / map_start_pose / map_start_at_dock (slam_toolbox_common.cpp:328-366)."""
        fn = given.get("map_file_name")
        pose = given.get("map_start_pose")
        dock = given.get("map_start_at_dock")
        loads = fn is not None and fn[0] != "" and (pose is not None or dock is not None)
        if fn is not None and not loads:
            why = (
                "empty: the node starts without a graph (its code default)"
                if fn[0] == ""
                else "ignored by slam_toolbox without map_start_pose or map_start_at_dock: it logs 'Map starting "
                "pose not specified' and starts without the graph (slam_toolbox_common.cpp:338-362)"
            )
            self.drop("map_file_name", fn[1], why)
        for name, item in (("map_start_pose", pose), ("map_start_at_dock", dock)):
            if item is not None and (fn is None or fn[0] == ""):
                self.drop(
                    name, item[1], "ignored by slam_toolbox without map_file_name (slam_toolbox_common.cpp:338-339)"
                )
        if not loads:
            return
        assert fn is not None
        self.r.start_order = "safe"
        self.route(
            "map_file_name",
            fn[1],
            "slam.start_order",
            f"the node loaded the graph {fn[0]!r} at start; mapkeeper starts the kept-map node on the kept graph "
            "(maps.directory/maps.kept) by slam.start_order: imported as 'safe' (the supervisor calls "
            "set_localization_mode(true), then deserializes the kept graph at the remembered pose, so no scan is "
            "mapped from an unconfirmed pose); 'seed' loads it at launch as this file did (validate says why that "
            f"is risky). To keep this graph, copy {fn[0]}.posegraph + .data into maps.directory and run "
            "`mapkeeper maps install-first NAME`",
        )
        if pose is not None:
            x, y, yaw = pose[0]
            self.drop(
                "map_start_pose",
                pose[1],
                "mapkeeper starts at the remembered pose: maps.last_pose, else maps.home_pose, else the origin "
                f'(nav.launch.py, the supervisor); to start at this pose write {{"x": {x}, "y": {y}, '
                f'"yaw": {yaw}}} into the home pose file and stamp it (`mapkeeper maps stamp`)',
            )
        if dock is not None:
            why = (
                "map_start_pose wins over map_start_at_dock (slam_toolbox_common.cpp:341-357)"
                if pose is not None
                else "mapkeeper's seed order always passes map_start_pose, which wins over "
                "map_start_at_dock (slam_toolbox_common.cpp:341-357), and the safe order deserializes the kept graph "
                "at the remembered pose"
            )
            self.drop("map_start_at_dock", dock[1], why)

    def not_set(self, given: dict[str, RosValue]) -> None:
        """The stock parameters the file leaves out: what the node ran, what mapkeeper writes."""
        for name, stock_value in self.stock.items():
            if name in given:
                continue
            p = self.tbl.params[name]
            cd = _code_default(p, given, self.tbl)
            ran = f"the code default {_show(cd)}"
            if p.default_from:
                ran = f"{_show(cd)} (its default is {p.default_from}'s value)"
            item: dict[str, Any] = {"name": name, "stock": stock_value, "code_default": cd, "imported": False}
            if name in DERIVED:
                section, key = DERIVED[name].split(".")
                if cd is not None:
                    getattr(self.r, section).setdefault(key, cd)
                item["message"] = (
                    f"the node ran {ran}; the fragment's {DERIVED[name]} {_show(cd)} makes mapkeeper write it too"
                )
                item["imported"] = cd is not None and cd != stock_value
            elif cd is None or cd == stock_value:
                item["message"] = f"code default {p.default}; mapkeeper writes the stock value {_show(stock_value)}"
            else:
                typed, why = check_value(p, cd)
                if why is None:
                    self.r.overrides[name] = {"value": typed, "reason": "not set in the imported file: code default"}
                    item["imported"] = True
                    item["message"] = (
                        f"the node ran {ran}, not the stock {_show(stock_value)}; the "
                        f"rendered slam.yaml writes every value, so it is imported as an override of {_show(cd)}"
                    )
                else:
                    item["message"] = (
                        f"the node ran {ran}; mapkeeper writes the stock value "
                        f"{_show(stock_value)} because the code default is refused: {why}"
                    )
            self.r.not_set.append(item)


def _check_spec_types(result: ImportResult, lines: dict[str, int]) -> None:
    """The fragment's sections must pass the spec's own models (frame ids, topic names, ranges, reasons,
    values), or it would not validate; each failure becomes an error on the parameter's line."""
    from pydantic import BaseModel, ValidationError

    from mapkeeper.schema.models import Frames, Lidar, Slam

    by_source = {src: name for name, src in DERIVED.items()}
    fragment = result.fragment()
    checks: tuple[tuple[type[BaseModel], str, dict[str, Any]], ...] = (
        (Frames, "frames", fragment["frames"]),
        (Lidar, "lidar", {"model": "imported", **fragment["lidar"]}),
        (Slam, "slam", fragment["slam"]),
    )
    for model, section, data in checks:
        try:
            model.model_validate(data)
        except ValidationError as exc:
            for err in exc.errors(include_url=False):
                loc = [str(x) for x in err["loc"]]
                source = ".".join([section, *loc])
                if section == "slam" and len(loc) >= 2 and loc[0] in ("overrides", "kept_map_parameters"):
                    param = loc[1]
                else:
                    param = by_source.get(source, source)
                msg = str(err["msg"]).removeprefix("Value error, ")
                result.errors.append(
                    {"line": lines.get(param), "field": param, "message": f"as the spec's {source}: {msg}"}
                )


def import_slam_yaml(
    path: Path,
    version: str = "2.6.10",
    *,
    node: str = DEFAULT_NODE,
    launch_vars: dict[str, str] | None = None,
) -> ImportResult:
    """Read ``path`` as node ``node`` would and express it against ``version``'s stock set.

    Raises SpecError when the file cannot be read as a parameter file at all (rcl would refuse it,
    or no block applies to the node); every problem with single parameters is in ``errors``.
    """
    why = validate_node_fqn(node)
    if why is not None:
        raise SpecError(f"--node {node!r}: {why}")
    src = Path(path)
    text, blocks, notes = read_param_file(src, launch_vars)
    resolved = resolve_node(blocks, node, src)
    result = ImportResult(source=str(path), version=version, node=node)
    result.notes = [{"line": line, "message": msg} for line, msg in notes]
    result.blocks = [{"name": b.name, "lines": b.lines} for b in resolved.used]
    result.other_blocks = [{"name": b.name, "lines": b.lines} for b in resolved.ignored]
    if not blocks:
        raise SpecError(
            f"no node block in the file: rcl reads parameters only below a node name, e.g. "
            f"slam_toolbox: ros__parameters: ... ({PARAMS_KEY} at the top level is refused)",
            path=src,
        )
    if not resolved.used:
        found = ", ".join(f"{b.name!r} (line {b.lines[0]})" for b in blocks) or "none"
        raise SpecError(
            f"no block applies to node {node} (blocks: {found}); rclcpp matches the block name against the node's "
            "fully qualified name (parameter_map.cpp:60-66): give the node the robot ran with --node",
            path=src,
        )
    for b in resolved.used:
        if len(b.lines) > 1:
            result.notes.append(
                {
                    "line": b.lines[1],
                    "message": f"block {b.name!r} appears again (lines {', '.join(map(str, b.lines))}): rcl merges "
                    "the repeats into one entry (parse.c:1008-1022), a later value of a parameter replacing an "
                    "earlier one",
                }
            )
    for name, earlier, later in resolved.shadowed:
        result.notes.append(
            {
                "line": later.line,
                "message": f"{shown(name)} is also set at line {earlier.line} ({earlier.value!r}); rclcpp applies the "
                f"later block's {later.value!r} (resolve_parameter_overrides.cpp:55-61)",
            }
        )
    imp = _Importer(result, table(version), _comments(text), src.name)
    start: dict[str, tuple[Any, RosValue]] = {}
    for name, v in resolved.values.items():
        placed = imp.one(name, v)
        if placed is not None:
            start[placed[0]] = (placed[1], v)
    imp.start(start)
    imp.not_set(resolved.values)
    if not result.errors:
        _check_spec_types(result, {name: v.line for name, v in resolved.values.items()})
    order = {name: i for i, name in enumerate(["map", "odom", "base"])}
    result.frames = dict(sorted(result.frames.items(), key=lambda kv: order.get(kv[0], 9)))
    lorder = {name: i for i, name in enumerate(["scan_topic", "range_min", "range_max"])}
    result.lidar = dict(sorted(result.lidar.items(), key=lambda kv: lorder.get(kv[0], 9)))
    return result
