"""Read slam_toolbox's parameters from its C++ source: every ``declare_parameter`` call, typed.

rclcpp's ``declare_parameter(name, default)`` deduces the parameter's type from the C++ type of
``default`` (rclcpp/node.hpp, ``template<typename ParameterT> declare_parameter``), and the type is
static for the node's life: a YAML value of another type throws at start. So a parameter's type is
the type of the expression handed in: a literal, ``std::string(...)``, an
``rclcpp::ParameterType::PARAMETER_*`` (declared without a default), or a variable whose declaration
(a local of the enclosing function, or a member of its class in the headers) gives the type, e.g.
``int throttle_scans_, scan_queue_size_;`` (include/slam_toolbox/slam_toolbox_common.hpp:148) for
``scan_queue_size``. The code default is the variable's last assignment before the call.

This is a small tokenizer for the shape of slam_toolbox's code (ROS 2 style: function heads at
column 0, bodies indented), not a C++ parser: anything it cannot type raises, so a new upstream
pattern stops the generator instead of being guessed.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

__all__ = ["CppFile", "Declaration", "ParamSource", "scan_source"]

SCANNED = ("src", "lib", "solvers")
"""Folders whose ``declare_parameter`` calls are slam_toolbox's (rviz_plugin/ declares the panel's own)."""

_HEADERS = ("include", "lib", "solvers")
_CPP_SUFFIXES = (".cpp", ".hpp", ".h")

_CPP_TYPES = {
    "bool": "bool",
    "int": "int",
    "long": "int",
    "int64_t": "int",
    "double": "double",
    "float": "double",
    "std::string": "string",
    "std::vector<double>": "double_array",
}
_ENUM_TYPES = {
    "PARAMETER_BOOL": "bool",
    "PARAMETER_INTEGER": "int",
    "PARAMETER_DOUBLE": "double",
    "PARAMETER_STRING": "string",
    "PARAMETER_DOUBLE_ARRAY": "double_array",
}
_CALL = re.compile(r"\bdeclare_parameter\s*(?:<(?P<targ>[^>]*)>)?\s*\(")
_GET = re.compile(r"\bget_parameter\s*\(\s*\"(?P<name>[^\"]+)\"")
_SET = re.compile(r"\bset_parameter\s*\(\s*(?:rclcpp::Parameter\s*\(|\{)\s*\"(?P<name>[^\"]+)\"")
# A function head starts at column 0 (ROS 2 style); bodies and statements are indented.
_HEAD = re.compile(
    r"^(?=[A-Za-z_~])(?!namespace\b|class\b|struct\b|template\b|typedef\b|using\b|return\b)"
    r"(?:[\w:<>*&,]+[ \t*&]+)*?(?:(?P<cls>\w+)::)?(?P<fn>~?\w+)\s*\(",
    re.M,
)
_NODE_INIT = re.compile(r"\bNode\s*\(\s*\"(?P<node>[^\"]+)\"")
_STRING_CALL = re.compile(r'^std::string\s*\(\s*"(?P<s>(?:[^"\\]|\\.)*)"\s*\)$')
_STRING_LIT = re.compile(r'^"(?P<s>(?:[^"\\]|\\.)*)"$')
_INT_LIT = re.compile(r"^[+-]?\d+$")
_FLOAT_LIT = re.compile(r"^[+-]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][+-]?\d+)?$")
# A declaration statement: [access label] [qualifiers] TYPE NAME [= init] [, NAME [= init]]...
_DECL = re.compile(
    r"\s*(?:(?:public|private|protected)\s*:\s*)*(?:(?:static|const|mutable)\s+)*"
    r"(?P<type>std::vector\s*<\s*double\s*>|[A-Za-z_][\w:]*)\s+(?=[A-Za-z_])"
)
_NOT_TYPES = frozenset({"return", "delete", "else", "throw", "case", "goto", "new", "typedef", "using", "namespace"})
_IDENT = re.compile(r"^[A-Za-z_]\w*$")

Value = bool | int | float | str | None


@dataclass
class CppFile:
    """A source file with comments blanked (``code``) and string contents blanked too (``masked``).

    Both keep every offset and newline of the original, so a match in ``masked`` slices ``code``.
    """

    rel: str
    code: str
    masked: str

    @classmethod
    def read(cls, root: Path, path: Path) -> CppFile:
        """Read ``path`` (below ``root``) and blank its comments."""
        code, masked = _blank(path.read_text(encoding="utf-8", errors="replace"))
        return cls(path.relative_to(root).as_posix(), code, masked)

    def line(self, offset: int) -> int:
        """1-based line of ``offset``."""
        return self.code.count("\n", 0, offset) + 1

    def where(self, offset: int) -> str:
        """``file:line`` of ``offset``."""
        return f"{self.rel}:{self.line(offset)}"


_TOKEN = re.compile(r"//[^\n]*|/\*.*?\*/|\"(?:\\.|[^\"\\\n])*\"|'(?:\\.|[^'\\\n])*'", re.S)


def _blank(text: str) -> tuple[str, str]:
    """(comments as spaces, comments and string/char literal contents as spaces); newlines kept."""

    def spaces(s: str) -> str:
        return "".join(ch if ch == "\n" else " " for ch in s)

    def comment(m: re.Match[str]) -> str:
        t = m.group()
        return spaces(t) if t.startswith("/") else t

    def literal(m: re.Match[str]) -> str:
        t = m.group()
        return spaces(t) if t.startswith("/") else t[0] + spaces(t[1:-1]) + t[-1]

    return _TOKEN.sub(comment, text), _TOKEN.sub(literal, text)


def _matching(masked: str, open_at: int) -> int:
    """Offset of the bracket closing the one at ``open_at``."""
    pairs = {"(": ")", "[": "]", "{": "}"}
    stack: list[str] = []
    for i in range(open_at, len(masked)):
        ch = masked[i]
        if ch in pairs:
            stack.append(pairs[ch])
        elif stack and ch == stack[-1]:
            stack.pop()
            if not stack:
                return i
    raise ValueError(f"unbalanced bracket at offset {open_at}")


def _split_args(masked: str, start: int, end: int) -> list[tuple[int, int]]:
    """Spans of the top-level comma-separated pieces of ``masked[start:end]``."""
    spans: list[tuple[int, int]] = []
    depth, begin = 0, start
    for i in range(start, end):
        ch = masked[i]
        if ch in "([{":
            depth += 1
        elif ch in ")]}":
            depth -= 1
        elif ch == "," and depth == 0:
            spans.append((begin, i))
            begin = i + 1
    spans.append((begin, end))
    return spans


@dataclass(frozen=True)
class Declaration:
    """One ``declare_parameter`` call, typed."""

    name: str
    type: str
    default: Value
    """The code default (typed), None when declared without one or defaulting to another parameter."""
    default_from: str
    """The parameter whose value is the default (``tmp_val`` chains), or ''."""
    where: str
    type_from: str
    """``file:line`` of the declaration that fixes the type (the call itself for literals)."""
    cls: str
    node: str


@dataclass
class ParamSource:
    """What the source says about one parameter name of one node."""

    name: str
    node: str
    declarations: list[Declaration] = field(default_factory=list)
    read_at: list[str] = field(default_factory=list)
    set_by_node: bool = False

    @property
    def type(self) -> str:
        """The declared type (every declaration agrees, checked by :func:`scan_source`)."""
        return self.declarations[0].type


class _Source:
    """Every C++ file of the tree, with class lookups across them."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.files = [
            CppFile.read(root, p)
            for top in sorted({*SCANNED, *_HEADERS})
            if (root / top).is_dir()
            for p in sorted((root / top).rglob("*"))
            if p.suffix in _CPP_SUFFIXES and p.is_file()
        ]
        self._nodes: dict[str | None, str] = {}
        self._classes: dict[str, tuple[CppFile, int, int, list[str]] | None] = {}

    def scanned(self) -> list[CppFile]:
        """The files whose declare_parameter calls are read, src/ first."""
        top = {name: i for i, name in enumerate(SCANNED)}
        scanned = [f for f in self.files if f.rel.split("/", 1)[0] in top]
        return sorted(scanned, key=lambda f: top[f.rel.split("/", 1)[0]])

    def class_body(self, name: str) -> tuple[CppFile, int, int, list[str]] | None:
        """(file, body start, body end, base classes) of ``class name { ... }``."""
        if name not in self._classes:
            self._classes[name] = self._find_class(name)
        return self._classes[name]

    def _find_class(self, name: str) -> tuple[CppFile, int, int, list[str]] | None:
        pattern = re.compile(rf"\bclass\s+{name}\s*(?::\s*(?P<bases>[^{{;]*))?\{{")
        for f in self.files:
            if name not in f.masked:
                continue
            m = pattern.search(f.masked)
            if m is not None:
                bases = [b.split()[-1].split("::")[-1] for b in (m["bases"] or "").split(",") if b.strip()]
                return f, m.end(), _matching(f.masked, m.end() - 1), bases
        return None

    def member(self, cls: str, var: str) -> tuple[str, str | None, str] | None:
        """(C++ type, in-class initializer or None, ``file:line``) of member ``var`` of ``cls`` or its bases."""
        found = self.class_body(cls)
        if found is None:
            return None
        f, start, end, bases = found
        for s, e in _statements(f.masked, start, end):
            decl = _declares(f, s, e, var)
            if decl is not None:
                return decl
        for base in bases:
            hit = self.member(base, var)
            if hit is not None:
                return hit
        return None

    def node_of(self, cls: str | None) -> str:
        """The ROS node a class declares on: its constructor's ``Node("name")`` (or its base's).

        Classes that are no Node (SMapper, LaserAssistant, the solver plugin ...) declare on the node
        handed to them, which is slam_toolbox's; so does ``main()``'s temporary node named slam_toolbox.
        """
        if cls not in self._nodes:
            self._nodes[cls] = self._node_of(cls)
        return self._nodes[cls]

    def _node_of(self, cls: str | None) -> str:
        if cls is None:
            return "slam_toolbox"
        ctor = re.compile(rf"\b{cls}::{cls}\s*\(")
        for f in self.files:
            if f"{cls}::{cls}" not in f.masked:
                continue
            for m in ctor.finditer(f.masked):
                close = _matching(f.masked, m.end() - 1)
                body = f.masked.find("{", close)
                init = f.code[close + 1 : body]
                node = _NODE_INIT.search(init)
                if node:
                    return node["node"]
        found = self.class_body(cls)
        for base in found[3] if found else []:
            if base != "Node":
                return self.node_of(base)
        return "slam_toolbox"


def _statements(masked: str, start: int, end: int) -> list[tuple[int, int]]:
    """Spans of the complete statements in ``masked[start:end]`` (split at ``;``, ``{`` and ``}``).

    An unterminated tail (the statement that holds the call being read) is left out.
    """
    spans: list[tuple[int, int]] = []
    begin = start
    depth = 0
    for i in range(start, end):
        ch = masked[i]
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        elif ch in ";{}" and depth == 0:
            if masked[begin:i].strip():
                spans.append((begin, i))
            begin = i + 1
    return spans


def _declares(f: CppFile, s: int, e: int, var: str) -> tuple[str, str | None, str] | None:
    """(C++ type, initializer text or None, ``file:line``) when statement ``[s, e)`` declares ``var``."""
    m = _DECL.match(f.masked, s, e)
    if m is None or m["type"] in _NOT_TYPES:
        return None
    for a, b in _split_args(f.masked, m.end(), e):
        name, _, init = f.code[a:b].partition("=")
        if not _IDENT.match(name.strip()):
            return None
        if name.strip() == var:
            return re.sub(r"\s+", "", m["type"]), (" ".join(init.split()) or None), f.where(m.start("type"))
    return None


def _literal(expr: str, ctype: str) -> Value:
    """The value of a default expression, converted as C++ converts it to ``ctype``."""
    expr = expr.strip()
    s = _STRING_CALL.match(expr) or _STRING_LIT.match(expr)
    if s is not None and ctype == "string":
        return s["s"]
    if expr in ("true", "false") and ctype == "bool":
        return expr == "true"
    if _FLOAT_LIT.match(expr) and ctype in ("int", "double"):
        number = float(expr)
        if ctype == "int":
            return int(number)  # C++ truncates a double assigned to an int member (scan_queue_size_ = 1.0)
        return number
    raise ValueError(f"cannot evaluate {expr!r} as a {ctype} default")


def _type_of_expr(expr: str) -> str | None:
    """The parameter type of a literal expression (None when it is not a literal)."""
    expr = expr.strip()
    if expr.startswith("rclcpp::ParameterType::"):
        enum = expr.rsplit("::", 1)[-1]
        if enum not in _ENUM_TYPES:
            raise ValueError(f"unsupported parameter type {enum}")
        return _ENUM_TYPES[enum]
    if _STRING_CALL.match(expr) or _STRING_LIT.match(expr):
        return "string"
    if expr in ("true", "false"):
        return "bool"
    if _INT_LIT.match(expr):
        return "int"
    if _FLOAT_LIT.match(expr):
        return "double"
    return None


def _enclosing(f: CppFile, offset: int) -> tuple[str | None, int]:
    """(class, body start) of the function holding ``offset``."""
    heads = [m for m in _HEAD.finditer(f.masked, 0, offset)]
    if not heads:
        raise ValueError(f"{f.where(offset)}: declare_parameter outside any function")
    head = heads[-1]
    body = f.masked.find("{", _matching(f.masked, head.end() - 1))
    return head["cls"], body + 1


def _declaration(src: _Source, f: CppFile, call: re.Match[str]) -> Declaration:
    open_at = call.end() - 1
    close = _matching(f.masked, open_at)
    args = [(a, b) for a, b in _split_args(f.masked, open_at + 1, close) if f.masked[a:b].strip()]
    where = f.where(call.start())
    name_m = _STRING_LIT.match(f.code[args[0][0] : args[0][1]].strip()) if args else None
    if name_m is None:
        raise ValueError(f"{where}: declare_parameter without a literal name")
    name = name_m["s"]
    cls, body = _enclosing(f, call.start())
    node = src.node_of(cls)
    if len(args) < 2:
        raise ValueError(f"{where}: {name} declared without a default or a type")
    expr = " ".join(f.code[args[1][0] : args[1][1]].split())
    if call["targ"]:
        ptype = _CPP_TYPES.get(call["targ"].strip())
        if ptype is None:
            raise ValueError(f"{where}: {name}: unsupported template type {call['targ']}")
        return Declaration(name, ptype, _literal(expr, ptype), "", where, where, cls or "", node)
    literal_type = _type_of_expr(expr)
    if literal_type is not None:
        default = None if expr.startswith("rclcpp::ParameterType::") else _literal(expr, literal_type)
        return Declaration(name, literal_type, default, "", where, where, cls or "", node)
    if not _IDENT.match(expr):
        raise ValueError(f"{where}: {name}: cannot type the default expression {expr!r}")
    return _from_variable(src, _Site(f, body, call.start(), name, cls, node), expr)


@dataclass(frozen=True)
class _Site:
    """Where a declare_parameter call is: file, enclosing function body, offset, and what it declares."""

    f: CppFile
    body: int
    at: int
    name: str
    cls: str | None
    node: str


def _from_variable(src: _Source, site: _Site, var: str) -> Declaration:
    """A declaration whose default is variable ``var``: type from its declaration, default from its last
    assignment before the call."""
    f, body, at, name, cls, node = site.f, site.body, site.at, site.name, site.cls, site.node
    where = f.where(at)
    ctype: str | None = None
    type_from = ""
    assigned: str | None = None
    for s, e in _statements(f.masked, body, at):
        decl = _declares(f, s, e, var)
        if decl is not None:
            ctype, type_from = decl[0], decl[2]
            assigned = decl[1] if decl[1] is not None else assigned
            continue
        lhs, eq, rhs = f.code[s:e].partition("=")
        if eq and lhs.strip() == var and not rhs.startswith("="):
            assigned = " ".join(rhs.split())
    if ctype is None:
        member = src.member(cls, var) if cls else None
        if member is None:
            raise ValueError(f"{where}: {name}: no declaration of {var} in the function or its class")
        ctype, initializer, type_from = member[0], member[1], member[2]
        if assigned is None:
            assigned = initializer
    ptype = _CPP_TYPES.get(ctype)
    if ptype is None:
        raise ValueError(f"{where}: {name}: {var} has unsupported C++ type {ctype}")
    if assigned is None:
        raise ValueError(f"{where}: {name}: {var} is never assigned before the call")
    chained = re.search(r'declare_parameter\s*\(\s*"(?P<from>[^"]+)"', assigned)
    if chained:
        return Declaration(name, ptype, None, chained["from"], where, type_from, cls or "", node)
    return Declaration(name, ptype, _literal(assigned, ptype), "", where, type_from, cls or "", node)


def scan_source(root: Path) -> tuple[dict[tuple[str, str], ParamSource], list[str]]:
    """Every parameter declared under ``root`` (the source tree), by (node, name); and the files read.

    Raises ValueError when two declarations of one parameter disagree on type or default.
    """
    src = _Source(root)
    found: dict[tuple[str, str], ParamSource] = {}
    for f in src.scanned():
        for call in _CALL.finditer(f.masked):
            d = _declaration(src, f, call)
            entry = found.setdefault((d.node, d.name), ParamSource(d.name, d.node))
            first = entry.declarations[0] if entry.declarations else d
            if (first.type, first.default, first.default_from) != (d.type, d.default, d.default_from):
                raise ValueError(
                    f"{d.where}: {d.name} declared as {d.type} {d.default!r}, at {first.where} "
                    f"as {first.type} {first.default!r}"
                )
            entry.declarations.append(d)
    for f in src.scanned():
        for pattern, is_set in ((_GET, False), (_SET, True)):
            for m in pattern.finditer(f.code):
                for entry in found.values():
                    if entry.name == m["name"] and entry.node == "slam_toolbox":
                        if is_set:
                            entry.set_by_node = True
                        else:
                            entry.read_at.append(f.where(m.start()))
    return found, [f.rel for f in src.files]
