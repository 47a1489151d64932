"""Turn a robot's existing Nav2 parameter file into the spec's ``navigation`` section (and what it routes elsewhere).

The file is read as the Nav2 nodes read it (:mod:`.rosparams`: rcl's parser, rclcpp's node-name
matching, launch_ros's ``$(var ...)`` substitution), so every layout a Humble node accepts imports
(``controller_server:``, ``/controller_server:``, ``/**:``, ``$(var namespace)/...``). Each node that
mapkeeper's navigation starts (:data:`~.nav2_nodes.NODES`) gets exactly the parameters the file gave it,
and where the spec keeps a value elsewhere it goes there:

- ``use_sim_time`` is dropped: render writes ``false`` (the robot's own clock);
- the frames of the costmaps, bt_navigator and the behaviors become ``frames`` (render writes them back),
  and must agree with each other;
- the keepout filter leaves the global costmap (render merges it from ``keepout:``, and only while a mask
  made for the kept map is served): its ``filter_info_topic``, and the keepout servers' ``mask_topic``,
  become ``keepout`` values; the robot's other filters stay. On the local costmap it is dropped with the
  reason (FIELD_NOTES.md: the mask lands under the robot there);
- blocks of nodes mapkeeper does not start (amcl, map_server, ...) are reported, not imported.

A node the file does not configure is left out of the fragment: render then writes nav2_bringup's stock
block for it. A value a node would refuse (another type than the stock file's for the same plugin, a
string rcl reads as a number, an empty list) refuses the import (exit 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mapkeeper.schema.nav2 import (
    DERIVED,
    KEEPOUT_FILTER,
    KEEPOUT_PLUGIN,
    SIM_TIME,
    check_leaf,
    nest,
    stock_type_problem,
)
from mapkeeper.schema.nav2_nodes import NODES, NOT_LAUNCHED
from mapkeeper.schema.rosparams import Block, RosValue, raise_refused, read_param_file, resolve_node

__all__ = ["Nav2ImportResult", "import_nav2_yaml"]

_KEEPOUT_SERVERS = ("/filter_mask_server", "/costmap_filter_info_server")


@dataclass
class Nav2ImportResult:
    """What a Nav2 parameter file amounts to in the spec's terms."""

    source: str
    nodes: dict[str, dict[str, Any]] = field(default_factory=dict)
    """Spec node key -> flat parameters (names joined by '.') as the node got them."""
    lines: dict[str, int] = field(default_factory=dict)
    """Spec node key -> line of its first block in the file."""
    frames: dict[str, str] = field(default_factory=dict)
    keepout: dict[str, str] = field(default_factory=dict)
    routed: list[dict[str, Any]] = field(default_factory=list)
    dropped: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    not_set: list[str] = field(default_factory=list)
    """Launched nodes the file does not configure (render writes the stock block for them)."""
    notes: list[dict[str, Any]] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No value a node would refuse."""
        return not self.errors

    def fragment(self) -> dict[str, Any]:
        """The spec fragment: ``navigation.nav2_params`` (nested as the file was), plus frames and keepout."""
        out: dict[str, Any] = {"navigation": {"nav2_params": {k: nest(v) for k, v in self.nodes.items()}}}
        if self.frames:
            out["frames"] = dict(self.frames)
        if self.keepout:
            out["keepout"] = dict(self.keepout)
        return out

    def raise_errors(self) -> None:
        """SpecError (exit 2) listing every value a node would refuse; else nothing."""
        raise_refused(self.source, self.errors, "a Nav2 node")

    def to_json(self) -> dict[str, Any]:
        """The whole result as one JSON document."""
        return {
            "ok": self.ok,
            "source": self.source,
            "fragment": self.fragment() if self.ok else None,
            "routed": self.routed,
            "dropped": self.dropped,
            "errors": [{"file": self.source, **e} for e in self.errors],
            "not_set": self.not_set,
            "notes": self.notes,
        }


def _item(node: str, name: str, value: RosValue, message: str, **extra: Any) -> dict[str, Any]:
    return {
        "field": f"{node}.{name}",
        "name": name,
        "line": value.line,
        "value": value.value,
        "message": message,
        **extra,
    }


def _route_frame(out: Nav2ImportResult, node: str, name: str, value: RosValue) -> None:
    source = DERIVED[(node, name)]
    seen = out.frames.get(source)
    if seen is not None and seen != value.value:
        out.errors.append(
            _item(
                node,
                name,
                value,
                f"{value.value!r} differs from {seen!r} set for frames.{source} elsewhere in the "
                "file: the nodes would look up different frames",
            )
        )
        return
    out.frames[source] = value.value
    out.routed.append(_item(node, name, value, f"-> frames.{source} (render writes it back)", to=f"frames.{source}"))


def _is_keepout(name: str, value: Any, params: dict[str, RosValue]) -> bool:
    head = name.split(".", 1)[0]
    plugin = params.get(f"{head}.plugin")
    return head == KEEPOUT_FILTER or (plugin is not None and plugin.value == KEEPOUT_PLUGIN) or value == KEEPOUT_PLUGIN


def _route_keepout(out: Nav2ImportResult, node: str, name: str, value: RosValue) -> None:
    if node == "local_costmap":
        out.dropped.append(
            _item(
                node,
                name,
                value,
                "not imported: keepout on the local costmap lands under the robot before "
                "localization settles ('Collision Ahead'); render applies it to the global costmap only",
            )
        )
        return
    if name.endswith(".filter_info_topic"):
        _route_topic(out, node, name, value, "filter_info_topic")
        return
    out.routed.append(
        _item(node, name, value, "-> keepout (render merges the filter into the global costmap)", to="keepout")
    )


def _route_topic(out: Nav2ImportResult, node: str, name: str, value: RosValue, key: str) -> None:
    topic = str(value.value)
    if not topic.startswith("/"):
        out.notes.append(
            {
                "line": value.line,
                "message": f"{node}.{name}: {topic!r} has no leading '/': in humble it "
                "resolved under the costmap's namespace and the filter never saw the mask; imported as "
                f"'/{topic}'",
            }
        )
        topic = "/" + topic
    out.keepout[key] = topic
    out.routed.append(_item(node, name, value, f"-> keepout.{key}", to=f"keepout.{key}"))


def _import_node(out: Nav2ImportResult, key: str, values: dict[str, RosValue]) -> None:
    flat: dict[str, Any] = {}
    for name, value in values.items():
        if name == SIM_TIME:
            out.dropped.append(
                _item(
                    key,
                    name,
                    value,
                    "not imported: render writes use_sim_time false (the robot's own clock, as slam_toolbox runs)",
                )
            )
        elif (key, name) in DERIVED:
            _route_frame(out, key, name, value)
        elif key in ("global_costmap", "local_costmap") and name == "filters" and isinstance(value.value, list):
            own = [f for f in value.value if f != KEEPOUT_FILTER]
            if own:
                flat[name] = own
            if KEEPOUT_FILTER in value.value:
                _route_keepout(out, key, name, value)
        elif key in ("global_costmap", "local_costmap") and _is_keepout(name, value.value, values):
            _route_keepout(out, key, name, value)
        else:
            checked, why = check_leaf(value.value)
            why = why or stock_type_problem(key, name, checked, {n: v.value for n, v in values.items()})
            if why is not None:
                out.errors.append(_item(key, name, value, why))
                continue
            flat[name] = checked
    out.nodes[key] = flat


def _other_blocks(out: Nav2ImportResult, blocks: list[Block], path: Path) -> None:
    launched = {info.fqn for info in NODES}
    for block in blocks:
        fqn = block.fqn_pattern
        if fqn in launched or "*" in fqn:
            continue
        if fqn in _KEEPOUT_SERVERS:
            values = resolve_node(blocks, fqn, path).values
            if "mask_topic" in values:
                _route_topic(out, fqn.lstrip("/"), "mask_topic", values["mask_topic"], "mask_topic")
            out.notes.append(
                {
                    "line": block.line,
                    "message": f"{fqn}: the keepout servers are rendered from keepout: "
                    "(config/keepout.yaml); the mask's file name comes from maps.live",
                }
            )
            continue
        why = NOT_LAUNCHED.get(fqn.lstrip("/"), "no node of that name is started by mapkeeper's navigation")
        out.dropped.append(
            {"field": fqn, "name": fqn, "line": block.line, "value": None, "message": f"not imported: {why}"}
        )


def import_nav2_yaml(path: Path, *, launch_vars: dict[str, str] | None = None) -> Nav2ImportResult:
    """Read the Nav2 parameter file at ``path`` as its nodes do and sort every value into the spec."""
    path = Path(path)
    text, blocks, notes = read_param_file(path, launch_vars)
    out = Nav2ImportResult(str(path), notes=[{"line": line, "message": m} for line, m in notes])
    for info in NODES:
        resolved = resolve_node(blocks, info.fqn, path)
        if not resolved.used:
            out.not_set.append(info.key)
            continue
        out.lines[info.key] = resolved.used[0].line
        for name, earlier, later in resolved.shadowed:
            out.notes.append(
                {
                    "line": later.line,
                    "message": f"{info.key}.{name}: set again (line {earlier.line} "
                    f"said {earlier.value!r}); the node got {later.value!r}, and so does the spec",
                }
            )
        _import_node(out, info.key, resolved.values)
    _other_blocks(out, blocks, path)
    if not text.strip():
        out.notes.append({"line": 1, "message": "the file is empty: nothing to import"})
    return out
