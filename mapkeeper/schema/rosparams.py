"""ROS 2 parameter files read exactly as a Humble C++ node reads them (rcl, rclcpp, launch_ros).

A ``--params-file`` is parsed by rcl_yaml_param_parser into node blocks, and
rclcpp then picks the blocks whose name matches the node's fully qualified name.
PyYAML reads the same file differently in ways that matter (``1e-3`` is a string
to PyYAML and a double to rcl, ``y`` a string and a bool, ``1_000`` an int and a
string, repeated node keys are refused by a strict loader and merged by rcl), so
this module follows the upstream code instead. Humble sources, /work/rosws/src:

- rcl/rcl_yaml_param_parser/src/parse.c (rcl 5.3.7)
  - ``parse_file_events`` (739-905): the event loop. A key at node level that does
    not start with ``ros__parameters`` is appended to the node namespace (617-627);
    ``ros__parameters`` closes the node name, validates it (636-646), finds or adds
    the node (648, ``find_node`` 1008-1045: a name seen before gets its earlier
    entry, so repeated blocks merge) and removes the last name from the namespace
    (654). A mapping below ``ros__parameters`` prefixes its keys with ``name.``
    (665-725). Aliases are refused (879-882), sequences may not be keys (819-829)
    and must hold scalars of one type (294-299, 335-340, 376-381, 420-425).
  - ``get_value`` (74-207): plain scalars are bools (Y/y/yes/true/on ... 90-135),
    then ``strtoll(value, 0)`` integers (137-156, so ``0x1F`` and octal ``017``),
    then ``strtod`` doubles (158-201, so ``1e-3``, ``.5``, ``inf``; out of range
    sets ERANGE and the value stays a string); quoted scalars are always strings.
    Tags are never looked at.
  - ``_validate_name`` (485-575): ``/**`` and ``/*`` alone, else every namespace
    token must be ``**``, ``*`` or a valid namespace, and the last token ``*``,
    ``**`` or a valid node name (rmw/src/validate_namespace.c, validate_node_name.c).
- rcl/rcl_yaml_param_parser/src/namespace.c: ``add_name_to_ns`` (19-85) joins with
  ``/`` unless the namespace already ends with it; ``rem_name_from_ns`` (89-154)
  cuts at the last separator.
- rclcpp/src/rclcpp/parameter_map.cpp ``parameter_map_from`` (33-89): a block name
  gets a leading ``/``; ``/*`` is replaced by ``(/\\w+)`` (so ``/**`` becomes
  ``(/\\w+)*``) and the result must ``regex_match`` the node's FQN. All matching
  blocks are appended in block order; ``parameter_value_from`` (91-147) takes the
  first set slot of bool, int, double, string, ... and throws on none.
- rclcpp/src/rclcpp/detail/resolve_parameter_overrides.cpp (55-61): later values
  of the same parameter overwrite earlier ones.
- launch_ros/launch_ros/parameter_descriptions.py ``ParameterFile.evaluate``
  (227-247): with ``allow_substs=True`` the whole text goes through launch's
  substitution parser first, so ``$(var namespace)/slam_toolbox:`` becomes
  ``/slam_toolbox:`` for an empty namespace. A plain path in ``Node(parameters=[...])``
  becomes ``ParameterFile(path)`` without substitutions (utilities/normalize_parameters.py
  191): the key then reaches rcl as is and fails its name validation (the node does not
  start), so a file holding ``$(var ...)`` keys was launched with substitutions.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from mapkeeper.errors import ErrorItem, SpecError
from mapkeeper.schema.rclscalar import rcl_scalar

__all__ = [
    "PARAMS_KEY",
    "Block",
    "Entry",
    "Resolved",
    "RosValue",
    "matches",
    "parse_param_text",
    "raise_refused",
    "rcl_scalar",
    "read_param_file",
    "resolve_node",
    "substitute_launch_vars",
    "validate_block_name",
    "validate_node_fqn",
]

PARAMS_KEY = "ros__parameters"

Kind = Literal["bool", "integer", "double", "string", "bool_array", "integer_array", "double_array", "string_array"]

# rclcpp parameter_map.cpp 97-140: the first slot that is set wins.
_SLOT_ORDER: tuple[Kind, ...] = (
    "bool",
    "integer",
    "double",
    "string",
    "bool_array",
    "integer_array",
    "double_array",
    "string_array",
)


@dataclass(frozen=True)
class RosValue:
    """A parameter value as rclcpp hands it to the node: its ROS type and the Python value."""

    kind: Kind
    value: Any
    line: int

    def describe(self) -> str:
        """``an integer 8``, ``a double 0.5``, ``a string '1e400'``: how ROS reads the value."""
        article = "an" if self.kind[0] in "aeiou" else "a"
        return f"{article} {self.kind.replace('_', ' ')} {self.value!r}"


@dataclass
class Entry:
    """One parameter of one rcl node block: its (possibly renamed) name and the slots rcl filled."""

    name: str
    line: int
    slots: dict[Kind, Any] = field(default_factory=dict)


@dataclass
class Block:
    """One node entry of rcl's result: the node name as written (joined keys) and its parameters."""

    name: str
    line: int
    entries: list[Entry] = field(default_factory=list)
    lines: list[int] = field(default_factory=list)
    """Lines of every ``ros__parameters`` key that added to this entry (repeated blocks merge)."""

    @property
    def fqn_pattern(self) -> str:
        """The name with the leading ``/`` rclcpp adds (parameter_map.cpp 52-58)."""
        return self.name if self.name.startswith("/") else "/" + self.name


@dataclass(frozen=True)
class Resolved:
    """The parameters one node gets from a file, and which blocks gave them."""

    fqn: str
    values: dict[str, RosValue]
    used: tuple[Block, ...]
    ignored: tuple[Block, ...]
    shadowed: tuple[tuple[str, RosValue, RosValue], ...]
    """``(name, earlier, later)`` for parameters set by more than one matching block: the later wins."""


# ------------------------------------------------------------------------------------------ names


def _validate_node_name(name: str) -> str | None:
    """rmw_validate_node_name (rmw/src/validate_node_name.c 40-90)."""
    if not name:
        return "node name must not be empty"
    if not re.fullmatch(r"[A-Za-z0-9_]+", name):
        return "node name must not contain characters other than alphanumerics or '_'"
    if name[0].isdigit():
        return "node name must not start with a number"
    if len(name) > 255:
        return "node name length should not exceed '255'"
    return None


def _validate_namespace(ns: str) -> str | None:
    """rmw_validate_namespace (rmw/src/validate_namespace.c 40-124) of an absolute namespace."""
    if ns == "/":
        return None
    if not ns:
        return "namespace must not be empty"
    if not ns.startswith("/"):
        return "namespace must be absolute, it must lead with a '/'"
    if ns.endswith("/"):
        return "namespace must not end with a '/', unless only a '/'"
    if not re.fullmatch(r"[A-Za-z0-9_/]+", ns):
        return "namespace must not contain characters other than alphanumerics, '_', or '/'"
    if "//" in ns:
        return "namespace must not contain repeated '/'"
    if re.search(r"/[0-9]", ns):
        return "namespace must not have a token that starts with a number"
    if len(ns) > 245:
        return "namespace should not exceed '245'"
    return None


def validate_block_name(name: str) -> str | None:
    """Why rcl refuses ``name`` (the joined keys before ``ros__parameters``) as a node name, or None.

    parse.c ``_validate_name`` (485-575): ``/**`` and ``/*`` are accepted alone; otherwise the part
    after the last ``/`` is ``*``, ``**`` or a node name, and every ``/token`` of the part before it
    (made absolute) is ``/**``, ``/*`` or a valid namespace; an empty token is a repeated ``/``.
    """
    if name in ("/**", "/*"):
        return None
    head, sep, node = name.rpartition("/")
    if sep:
        ns = head + "/"
        if not ns.startswith("/"):
            ns = "/" + ns
        tokens = ns[1:-1].split("/") if len(ns) > 1 else []
        if len(ns) > 1:
            for tok in tokens:
                if tok == "":
                    return f"{ns} contains repeated forward slash"
                if tok in ("**", "*"):
                    continue
                why = _validate_namespace("/" + tok)
                if why is not None:
                    return why
        else:
            why = _validate_namespace("/")
            if why is not None:  # pragma: no cover - the root namespace is always valid
                return why
    if node in ("*", "**"):
        return None
    return _validate_node_name(node)


def validate_node_fqn(fqn: str) -> str | None:
    """Why ``fqn`` is not a node's fully qualified name (``/ns/name``), or None."""
    if not fqn.startswith("/"):
        return "a node's fully qualified name starts with '/' (e.g. /slam_toolbox)"
    ns, _, name = fqn.rpartition("/")
    return _validate_namespace(ns or "/") or _validate_node_name(name)


def _pattern(block_name: str) -> re.Pattern[str]:
    """rclcpp's regex for a block name (parameter_map.cpp 60-63): ``/*`` -> ``(/\\w+)``, left to right."""
    with_slash = block_name if block_name.startswith("/") else "/" + block_name
    return re.compile(with_slash.replace("/*", r"(/\w+)"), re.ASCII)


def matches(block_name: str, fqn: str) -> bool:
    """Whether rclcpp applies the block ``block_name`` to the node ``fqn`` (std::regex_match)."""
    return _pattern(block_name).fullmatch(fqn) is not None


# ------------------------------------------------------------------------------- launch substitutions

_VAR = re.compile(r"\$\(var (?P<name>[^ '\"$()\\]+)\)")
_ANY_SUBST = re.compile(r"\$\((?P<kind>[A-Za-z][A-Za-z0-9_-]*)")


def substitute_launch_vars(text: str, launch_vars: dict[str, str]) -> tuple[str, list[tuple[int, str]]]:
    """``text`` with ``$(var NAME)`` replaced as launch_ros's ``ParameterFile(allow_substs=True)`` would.

    A variable missing from ``launch_vars`` is read as ``''`` (the default most launch files declare
    for ``namespace``), and said so. Other substitutions (``$(find-pkg-share ...)``, ``$(env ...)``)
    are left in place: their value exists only on the robot. Returns the text and ``(line, note)``
    pairs. Lines do not move: a substitution never spans lines.
    """
    notes: list[tuple[int, str]] = []
    if "$(" not in text:
        return text, notes
    out_lines: list[str] = []
    for i, raw in enumerate(text.split("\n"), start=1):

        def repl(m: re.Match[str], line: int = i) -> str:
            name = m["name"]
            if name in launch_vars:
                notes.append((line, f"$(var {name}) read as {launch_vars[name]!r} (--var)"))
                return launch_vars[name]
            notes.append(
                (
                    line,
                    f"$(var {name}) read as '' (the usual launch argument default; the file only works when "
                    f"launched with ParameterFile(allow_substs=True)); give --var {name}=VALUE for another value",
                )
            )
            return ""

        if raw.lstrip().startswith("#"):  # substituted too, but nothing to say about a comment
            out_lines.append(_VAR.sub(lambda m: launch_vars.get(m["name"], ""), raw))
            continue
        line_text = _VAR.sub(repl, raw)
        for m in _ANY_SUBST.finditer(line_text):
            notes.append((i, f"$({m['kind']} ...) is left as written: only the robot's launch can evaluate it"))
        out_lines.append(line_text)
    return "\n".join(out_lines), notes


# ------------------------------------------------------------------------------------------ parsing


class _Rcl:
    """The state of parse.c's ``parse_file_events`` (739-905) and its namespace tracker (namespace.c)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.is_key = True
        self.is_seq = False
        self.seq_kind: str | None = None
        self.map_level = 1  # MAP_NODE_NAME_LVL; 2 = MAP_PARAMS_LVL (impl/types.h 36-38)
        self.map_depth = 0
        self.is_new_map = False
        self.node_ns: str | None = None
        self.num_node_ns = 0
        self.param_ns: str | None = None
        self.num_param_ns = 0
        self.blocks: list[Block] = []
        self.node_idx = 0
        self.param_idx = 0

    def fail(self, message: str, line: int) -> SpecError:
        return SpecError(f"rcl cannot parse this parameter file: {message}", path=self.path, line=line)

    # namespace.c add_name_to_ns (19-85) / rem_name_from_ns (89-154)
    @staticmethod
    def _add(ns: str | None, count: int, name: str, sep: str) -> tuple[str, int]:
        if count == 0 or ns is None:
            return name, count + 1
        return (ns + name if ns.endswith(sep) else ns + sep + name), count + 1

    @staticmethod
    def _rem(ns: str | None, count: int, sep: str) -> tuple[str | None, int]:
        if count == 0:
            return ns, 0
        if count == 1 or ns is None:
            return None, 0
        cut = ns.rfind(sep)
        return (ns[:cut] if cut >= 0 else ns), count - 1

    def key(self, value: str, line: int) -> None:
        """parse.c ``parse_key`` (583-735)."""
        if not value:
            raise self.fail(f"No key at line {line}", line)
        if self.map_level == 1:
            if not value.startswith(PARAMS_KEY):
                self.node_ns, self.num_node_ns = self._add(self.node_ns, self.num_node_ns, value, "/")
                return
            if self.num_node_ns == 0 or self.node_ns is None:
                raise self.fail(f"There are no node names before {PARAMS_KEY} at line {line}", line)
            why = validate_block_name(self.node_ns)
            if why is not None:
                raise self.fail(f"node name {self.node_ns!r}: {why}", line)
            for i, b in enumerate(self.blocks):
                if b.name == self.node_ns:
                    self.node_idx = i
                    break
            else:
                self.blocks.append(Block(self.node_ns, line))
                self.node_idx = len(self.blocks) - 1
            self.blocks[self.node_idx].lines.append(line)
            self.node_ns, self.num_node_ns = self._rem(self.node_ns, self.num_node_ns, "/")
            self.map_level += 1
            return
        entries = self.blocks[self.node_idx].entries
        if self.is_new_map:
            if self.param_idx >= len(entries):  # a NULL name in the zero-allocated table (node_params.c:41)
                raise self.fail(
                    f"Internal error creating param namespace at line {line} (rcl loses track of a node key that "
                    f"follows {PARAMS_KEY} in the same mapping: give that node its own top-level block)",
                    line,
                )
            self.param_ns, self.num_param_ns = entries[self.param_idx].name, self.num_param_ns + 1
            self.is_new_map = False
        lookup = value if self.param_ns is None else self.param_ns
        self.param_idx = self._find_param(entries, lookup, line)
        if self.param_ns is not None:
            entries[self.param_idx].name = f"{self.param_ns}.{value}"
        entries[self.param_idx].line = line

    @staticmethod
    def _find_param(entries: list[Entry], name: str, line: int) -> int:
        """parse.c ``find_parameter`` (964-1003): the first entry of that name, else a new one."""
        for i, e in enumerate(entries):
            if e.name == name:
                return i
        entries.append(Entry(name, line))
        return len(entries) - 1

    def value(self, value: str, quoted: bool, line: int) -> None:
        """parse.c ``parse_value`` (213-445)."""
        if not quoted and not value:
            raise self.fail(f"No value at line {line}", line)
        kind, v = rcl_scalar(value, quoted)
        entry = self.blocks[self.node_idx].entries[self.param_idx]
        if not self.is_seq:
            entry.slots[kind] = v
            return
        array: Kind = f"{kind}_array"  # type: ignore[assignment]
        if self.seq_kind is None:
            self.seq_kind = kind
            entry.slots[array] = [v]
            return
        if self.seq_kind != kind:
            raise self.fail(
                f"Sequence should be of same type. Value type '{kind}' do not belong at line_num {line}", line
            )
        entry.slots[array].append(v)

    def scalar(self, node: yaml.ScalarNode) -> None:
        line = node.start_mark.line + 1
        quoted = node.style in ("'", '"')
        if self.is_key:
            self.key(node.value, line)
            self.is_key = False
            return
        if self.map_level < 2 or not self.blocks or not self.blocks[self.node_idx].entries:
            raise self.fail(f"Cannot have a value before {PARAMS_KEY} at line {line}", line)
        self.value(node.value, quoted, line)
        if not self.is_seq:
            self.is_key = True

    def seq_start(self, line: int) -> None:
        if self.is_key:
            raise self.fail(f"Sequences cannot be key at line {line}", line)
        if self.map_level < 2:
            raise self.fail(f"Sequences can only be values and not keys in params. Error at line {line}", line)
        self.is_seq = True
        self.seq_kind = None

    def seq_end(self) -> None:
        self.is_seq = False
        self.is_key = True

    def map_start(self) -> None:
        self.map_depth += 1
        self.is_new_map = True
        self.is_key = True
        if self.map_level == 2 and self.map_depth - (self.num_node_ns + 1) == 2:
            self.is_new_map = False

    def map_end(self) -> None:
        if self.map_level == 2:
            if self.num_param_ns > 0:
                self.param_ns, self.num_param_ns = self._rem(self.param_ns, self.num_param_ns, ".")
            else:
                self.map_level -= 1
        elif self.map_level == 1 and self.map_depth == self.num_node_ns + 1:
            self.node_ns, self.num_node_ns = self._rem(self.node_ns, self.num_node_ns, "/")
        self.map_depth -= 1


_END = object()


def parse_param_text(root: yaml.Node | None, path: Path) -> list[Block]:
    """Run rcl's event loop over a composed YAML document; every node block in rcl's order.

    Walks the tree without recursion (a deeply nested file cannot exhaust the stack) and refuses an
    alias the way rcl does, at the first node reached twice, before anything is expanded.
    """
    rcl = _Rcl(path)
    if root is None:
        return rcl.blocks
    seen: set[int] = set()
    stack: list[Any] = [root]
    while stack:
        item = stack.pop()
        if isinstance(item, tuple):  # (_END, node)
            if isinstance(item[1], yaml.MappingNode):
                rcl.map_end()
            else:
                rcl.seq_end()
            continue
        node: yaml.Node = item
        if id(node) in seen:
            line = node.start_mark.line + 1
            raise rcl.fail(f"Will not support aliasing (the anchor at line {line} is used again by an alias)", line)
        seen.add(id(node))
        if isinstance(node, yaml.ScalarNode):
            rcl.scalar(node)
        elif isinstance(node, yaml.MappingNode):
            rcl.map_start()
            stack.append((_END, node))
            for k, v in reversed(node.value):
                stack.append(v)
                stack.append(k)
        elif isinstance(node, yaml.SequenceNode):
            rcl.seq_start(node.start_mark.line + 1)
            stack.append((_END, node))
            stack.extend(reversed(node.value))
    return rcl.blocks


def read_param_file(
    path: Path, launch_vars: dict[str, str] | None = None
) -> tuple[str, list[Block], list[tuple[int, str]]]:
    """Read ``path`` as a node started with it would: ``(text after substitution, blocks, notes)``.

    The YAML is composed by the spec loader (the same limits and error messages), then interpreted
    by rcl's rules; SpecError names the file and line of anything rcl would refuse.
    """
    from mapkeeper.schema.loader import compose_node, read_text_file

    raw = read_text_file(Path(path), "parameter")
    text, notes = substitute_launch_vars(raw, launch_vars or {})
    root = compose_node(text, Path(path), ros_params=True)
    return text, parse_param_text(root, Path(path)), notes


def _rclcpp_value(entry: Entry, path: Path) -> RosValue:
    """rclcpp ``parameter_value_from`` (parameter_map.cpp 91-147)."""
    for kind in _SLOT_ORDER:
        if kind in entry.slots:
            return RosValue(kind, entry.slots[kind], entry.line)
    raise SpecError(
        f"{entry.name}: no value (an empty list?): rclcpp throws 'No parameter value set' and the node does not start",
        path=path,
        line=entry.line,
    )


def resolve_node(blocks: list[Block], fqn: str, path: Path) -> Resolved:
    """The parameters node ``fqn`` gets: matching blocks in rcl's order, later values winning."""
    values: dict[str, RosValue] = {}
    used: list[Block] = []
    ignored: list[Block] = []
    shadowed: list[tuple[str, RosValue, RosValue]] = []
    for block in blocks:
        if not matches(block.name, fqn):
            ignored.append(block)
            continue
        used.append(block)
        for entry in block.entries:
            v = _rclcpp_value(entry, path)
            if entry.name in values and values[entry.name] != v:
                shadowed.append((entry.name, values[entry.name], v))
            values[entry.name] = v
    return Resolved(fqn, values, tuple(used), tuple(ignored), tuple(shadowed))


def raise_refused(source: str, errors: list[dict[str, Any]], who: str) -> None:
    """SpecError (exit 2) listing every refused value of an imported file (``who``: "the node", "a Nav2 node").

    ``errors`` are ``{"message", "line", "field"}`` items, as the importers collect them; nothing when empty.
    """
    if not errors:
        return
    items = [ErrorItem(e["message"], source, e["line"], e["field"]) for e in errors]
    raise SpecError(
        f"{len(items)} value(s) {who} would refuse, nothing imported:\n  " + "\n  ".join(i.format() for i in items),
        path=source,
        problems=items,
    )
