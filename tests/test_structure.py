"""The shape of the mapkeeper package: small modules, small functions, no import circle, imports in their room.

Limits (issue 12): no module of mapkeeper/ over 600 lines and no function over 80 lines. Generated
modules are exempt from both: they are recognised by the ``DO NOT EDIT: generated`` header in their
module docstring (the slam_toolbox parameter table, schema/slam_2_6_10.py), which a staleness test
keeps true to its source; nobody edits them by hand, so their length costs no reader anything.

Import circles are found on the module graph built from the AST of every module (``import a.b`` and
``from a.b import c`` are edges to ``a.b``, or to ``a.b.c`` when that is a module; a package's
``__init__`` is its own node and importing a submodule is no edge to the package). Two graphs:

* the import-time graph: module-level imports only, ``if TYPE_CHECKING:`` blocks left out. A circle
  here makes the import order matter (a half-initialised module at start-up). None is allowed;
* the dependency graph: the same plus imports inside functions (deferred to keep the CLI's start-up
  fast) and ``TYPE_CHECKING`` imports. Deferring an import hides a circle from the interpreter, not
  from the design: two modules that need each other are one module in two files, and neither can be
  read or changed alone. Type-only imports count for the same reason, and because pydantic resolves
  annotations at run time. Known circles of this graph are allowlisted below.

Offenders that other engineers are fixing now are in the allowlists below, each naming its offender and
its owner; when an offender is fixed the test fails until its entry is removed, so the lists only shrink.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "mapkeeper"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 80
GENERATED_MARK = "DO NOT EDIT: generated"

LONG_MODULES: dict[str, str] = {
    # module -> owner. Remove the entry with the fix. (bags/checks.py was split for issue 12.6.)
}
LONG_FUNCTIONS: dict[str, str] = {
    # "module:function" -> owner. Remove the entry with the fix.
}
IMPORT_CIRCLES: dict[frozenset[str], str] = {
    # the modules of one circle -> owner. Remove the entry with the fix. (schema.models <-> schema.slam: 12.1)
}
CONFINED_IMPORTS = {
    # top-level package -> the one module of mapkeeper/ that may import it (ruff's banned-api says the same)
    "rclpy": "mapkeeper.components.ros2",
    "systemd": "mapkeeper.components.notify",
}


@dataclass(frozen=True)
class Module:
    """One module of the package: its dotted name, file, source lines and syntax tree."""

    name: str
    path: Path
    lines: int
    tree: ast.Module

    @property
    def rel(self) -> str:
        return self.path.relative_to(REPO).as_posix()

    @property
    def generated(self) -> bool:
        doc = ast.get_docstring(self.tree) or ""
        return GENERATED_MARK in doc


def modules() -> dict[str, Module]:
    """Every module of mapkeeper/, by dotted name (``mapkeeper.store`` for store/__init__.py)."""
    out: dict[str, Module] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(REPO).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        text = path.read_text(encoding="utf-8")
        name = ".".join(parts)
        out[name] = Module(name, path, len(text.splitlines()), ast.parse(text, filename=str(path)))
    return out


def functions(tree: ast.AST) -> Iterator[ast.FunctionDef | ast.AsyncFunctionDef]:
    """Every function and method, nested ones included."""
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield node


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _imports(body: list[ast.stmt], *, deferred: bool) -> Iterator[ast.Import | ast.ImportFrom]:
    """Import statements of ``body``: the import-time ones, and with ``deferred`` also those inside
    functions and under ``if TYPE_CHECKING:``."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If) and _is_type_checking(node):
            yield from _imports([*node.body, *node.orelse] if deferred else node.orelse, deferred=deferred)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            if deferred:
                yield from _imports(node.body, deferred=deferred)
        elif isinstance(node, ast.ClassDef):
            yield from _imports(node.body, deferred=deferred)
        else:
            for field in ("body", "orelse", "finalbody", "handlers"):
                inner = getattr(node, field, None)
                if isinstance(inner, list):
                    stmts = [s for s in inner if isinstance(s, ast.stmt)]
                    for h in inner:
                        if isinstance(h, ast.ExceptHandler):
                            stmts.extend(h.body)
                    yield from _imports(stmts, deferred=deferred)


def _targets(mod: Module, node: ast.Import | ast.ImportFrom, known: set[str]) -> Iterator[str]:
    """The modules an import statement names (of the package only)."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            yield alias.name
        return
    assert isinstance(node, ast.ImportFrom)
    if node.level:
        is_pkg = mod.path.name == "__init__.py"
        base = mod.name.split(".")
        base = base if is_pkg else base[:-1]
        base = base[: len(base) - (node.level - 1)]
        source = ".".join([*base, node.module] if node.module else base)
    else:
        source = node.module or ""
    for alias in node.names:
        sub = f"{source}.{alias.name}"
        yield sub if sub in known else source


def import_graph(*, deferred: bool) -> dict[str, set[str]]:
    """Module -> the package modules it imports (see the module docstring for what counts)."""
    mods = modules()
    known = set(mods)
    graph: dict[str, set[str]] = {name: set() for name in mods}
    for name, mod in mods.items():
        for node in _imports(mod.tree.body, deferred=deferred):
            for target in _targets(mod, node, known):
                if target in known and target != name:
                    graph[name].add(target)
    return graph


def circles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components with more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp: set[str] = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def long_modules() -> dict[str, int]:
    return {m.rel: m.lines for m in modules().values() if m.lines > MAX_MODULE_LINES and not m.generated}


def long_functions() -> dict[str, int]:
    out: dict[str, int] = {}
    for m in modules().values():
        if m.generated:
            continue
        for f in functions(m.tree):
            n = (f.end_lineno or f.lineno) - f.lineno + 1
            if n > MAX_FUNCTION_LINES:
                out[f"{m.rel}:{f.name}"] = n
    return out


def test_no_module_over_600_lines() -> None:
    found = long_modules()
    assert {k: v for k, v in found.items() if k not in LONG_MODULES} == {}
    assert [k for k in LONG_MODULES if k not in found] == [], "fixed: remove these from LONG_MODULES"


def test_no_function_over_80_lines() -> None:
    found = long_functions()
    assert {k: v for k, v in found.items() if k not in LONG_FUNCTIONS} == {}
    assert [k for k in LONG_FUNCTIONS if k not in found] == [], "fixed: remove these from LONG_FUNCTIONS"


def test_no_import_circle_at_import_time() -> None:
    assert [sorted(c) for c in circles(import_graph(deferred=False))] == []


def test_no_import_circle_through_deferred_or_type_imports() -> None:
    found = circles(import_graph(deferred=True))
    assert [sorted(c) for c in found if c not in IMPORT_CIRCLES] == []
    assert [sorted(c) for c in IMPORT_CIRCLES if c not in found] == [], "fixed: remove these from IMPORT_CIRCLES"


def test_confined_imports_stay_in_their_module() -> None:
    strays: list[str] = []
    for m in modules().values():
        for node in _imports(m.tree.body, deferred=True):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
            for n in names:
                home = CONFINED_IMPORTS.get(n.split(".")[0])
                if home is not None and getattr(node, "level", 0) == 0 and m.name != home:
                    strays.append(f"{m.rel}:{node.lineno}: {n} (only {home})")
    assert strays == []


def test_the_checks_can_fail() -> None:
    """The graph and the limits see what they claim to: a made-up circle and a long function are found."""
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [frozenset({"a", "b", "c"})]
    assert circles({"a": {"b"}, "b": set()}) == []
    tree = ast.parse("def f():\n" + "    x = 1\n" * MAX_FUNCTION_LINES)
    assert [(f.end_lineno or 0) - f.lineno + 1 for f in functions(tree)] == [MAX_FUNCTION_LINES + 1]
    hidden = ast.parse("def f():\n    try:\n        pass\n    except OSError:\n        from systemd import daemon\n")
    assert [getattr(n, "module", None) for n in _imports(hidden.body, deferred=True)] == ["systemd"]
    graph = import_graph(deferred=True)
    assert "mapkeeper.store.core" in graph["mapkeeper.store.bundle"], "from-imports are edges"
    assert "mapkeeper.maps" in graph["mapkeeper.store.images"], "imports inside functions are edges"
    assert "mapkeeper.maps" not in import_graph(deferred=False)["mapkeeper.store.images"]
    assert "mapkeeper.schema.loader" in graph["mapkeeper.store.core"], "TYPE_CHECKING imports are, there"
    assert "mapkeeper.schema.loader" not in import_graph(deferred=False)["mapkeeper.store.core"]
