"""Generate the slam_toolbox version table module from the release's C++ source.

Every parameter's type, code default and the places it is declared and read come from the
``declare_parameter`` calls and member declarations in ``source/`` (see :mod:`._slamsource`); the
stock mapper_params_online_async.yaml is read line by line from ``source/config/``. parameters.csv
beside the source contributes only its notes, and is cross-checked: a row whose type, default,
source file or kind disagrees with the code, or a parameter only one side knows, stops the
generator (the csv once said scan_queue_size was a double; the code says ``int``).

The table is committed as generated Python so that `mapkeeper validate` / `render` read it with a
plain import and never need ../shared. Regenerate with::

    python -m mapkeeper.schema._slamgen ../shared/reference/slam_toolbox-2.6.10

tests/schema/test_slam_table.py regenerates it from the source and fails on any difference.
"""

from __future__ import annotations

import csv
import fnmatch
import hashlib
import io
import re
import sys
from pathlib import Path
from typing import Any

import yaml

from mapkeeper.schema._slamsource import ParamSource, scan_source
from mapkeeper.schema.slam_records import Param, SlamLine

__all__ = ["generate", "module_path", "parse_stock_yaml", "table_params"]

_PARAM_LINE = re.compile(r"^    (?P<name>[a-z_]+):\s*(?P<value>[^#]*?)\s*(?P<comment>#.*)?$")
_COMMENT_LINE = re.compile(r"^\s*(?P<comment>#.*)$")
_OTHER_NODE_ROW = re.compile(r"^(?P<name>\w+) \((?P<where>[\w.]+)\)$")
_LINE_LENGTH = 120  # ruff's line-length: the committed file must stay as `ruff format` writes it
_LIFELONG_CLASS = "LifelongSlamToolbox"  # src/experimental/slam_toolbox_lifelong.cpp; not installed by apt
_STOCK = "config/mapper_params_online_async.yaml"


def module_path(version: str) -> Path:
    """Where the committed table of ``version`` lives in the package."""
    return Path(__file__).with_name(f"slam_{version.replace('.', '_')}.py")


# ---------------------------------------------------------------------------------------------- source


def _display(p: ParamSource) -> str:
    d = p.declarations[0]
    if d.default_from:
        return f"(value of {d.default_from})"
    if d.default is None:
        return "(not set)"
    if isinstance(d.default, bool):
        return "true" if d.default else "false"
    if d.default == "":
        return '""'
    return str(d.default)


def _kind(p: ParamSource) -> str:
    if p.set_by_node:
        return "state"
    if all(d.cls == _LIFELONG_CLASS for d in p.declarations):
        return "lifelong"
    return "node"


def table_params(source: Path, notes: dict[str, str]) -> list[Param]:
    """The slam_toolbox node's parameters declared under ``source``, in the order the code declares them."""
    found, _ = scan_source(source)
    params: list[Param] = []
    for p in found.values():
        if p.node != "slam_toolbox":
            continue
        first = p.declarations[0]
        params.append(
            Param(
                name=p.name,
                type=first.type,  # type: ignore[arg-type]  # _slamsource only yields the five table types
                default=_display(p),
                code_default=first.default,
                default_from=first.default_from,
                kind=_kind(p),  # type: ignore[arg-type]
                declared_at=tuple(d.where for d in p.declarations),
                type_from=first.type_from,
                read_at=tuple(p.read_at),
                notes=notes.get(p.name, ""),
            )
        )
    return params


# ---------------------------------------------------------------------------------------------- csv


def _csv_default_matches(text: str, p: Param) -> bool:
    """Whether parameters.csv's default column says what the code says."""
    if text.startswith("("):
        if p.default_from:
            return text.startswith(f"(value of {p.default_from}")
        return p.code_default is None
    expected: Any
    if p.type in ("double", "int"):
        try:
            expected = float(text) if p.type == "double" else int(text)
        except ValueError:
            return False
    elif p.type == "bool":
        expected = {"true": True, "false": False}.get(text)
    else:
        expected = "" if text == '""' else text
    return p.code_default is not None and expected == p.code_default and type(expected) is type(p.code_default)


def cross_check(csv_text: str, params: list[Param], other_nodes: dict[tuple[str, str], ParamSource]) -> list[str]:
    """Every disagreement between parameters.csv and the source (empty when they agree)."""
    problems: list[str] = []
    by_name = {p.name: p for p in params}
    seen: set[str] = set()
    for row in csv.DictReader(io.StringIO(csv_text)):
        name, ptype, default = row["name"].strip(), row["type"].strip(), row["default"].strip()
        files = [f.strip() for f in row["source_file"].split("+")]
        other = _OTHER_NODE_ROW.match(name)
        if other:  # "resolution (merge_maps_kinematic)": another node's parameter of that name
            hits = [s for s in other_nodes.values() if s.name == other["name"] and other["where"] in files[0]]
            if not hits or hits[0].type != ptype:
                declared = hits[0].type if hits else "nothing"
                problems.append(f"{name}: parameters.csv says {ptype}, the source declares {declared}")
            continue
        seen.add(name)
        p = by_name.get(name)
        if p is None:
            problems.append(f"{name}: in parameters.csv, but the source never declares it")
            continue
        if p.type != ptype:
            problems.append(f"{name}: parameters.csv says {ptype}, the source declares {p.type} ({p.type_from})")
        if not _csv_default_matches(default, p):
            problems.append(f"{name}: parameters.csv default {default!r}, the code's {p.default} ({p.declared_at[0]})")
        for where in p.declared_at:
            if not any(fnmatch.fnmatch(where.split(":")[0], pattern) for pattern in files):
                problems.append(f"{name}: declared in {where}, parameters.csv names {row['source_file']}")
        if (p.kind == "state") != row["notes"].startswith("STATE MIRROR"):
            problems.append(f"{name}: the source says kind {p.kind}, parameters.csv's notes disagree")
        if (p.kind == "lifelong") != name.startswith("lifelong_"):
            problems.append(f"{name}: the source says kind {p.kind}, parameters.csv's name disagrees")
    problems.extend(
        f"{p.name}: declared in {p.declared_at[0]}, not in parameters.csv" for p in params if p.name not in seen
    )
    return problems


def _notes(csv_text: str) -> dict[str, str]:
    return {row["name"].strip(): row["notes"].strip() for row in csv.DictReader(io.StringIO(csv_text))}


# ---------------------------------------------------------------------------------------------- stock file


def parse_stock_yaml(text: str) -> list[SlamLine]:
    """The body of ``slam_toolbox: ros__parameters:`` line by line (values typed as YAML reads them)."""
    lines = text.splitlines()
    if lines[:2] != ["slam_toolbox:", "  ros__parameters:"]:
        raise ValueError("stock YAML does not start with slam_toolbox: / ros__parameters:")
    out: list[SlamLine] = []
    for raw in lines[2:]:
        line = raw.rstrip()
        if not line:
            if out and out[-1].kind != "blank":
                out.append(SlamLine("blank"))
            continue
        m = _PARAM_LINE.match(line)
        if m:
            value = yaml.safe_load(m["value"])
            out.append(SlamLine("param", name=m["name"], value=value, comment=(m["comment"] or "").strip()))
            continue
        c = _COMMENT_LINE.match(line)
        if c:
            out.append(SlamLine("comment", text=c["comment"]))
            continue
        raise ValueError(f"stock YAML: cannot read line {raw!r}")
    while out and out[0].kind == "blank":
        out.pop(0)
    while out and out[-1].kind == "blank":
        out.pop()
    return out


# ---------------------------------------------------------------------------------------------- writing


def _lit(v: Any) -> str:
    """A Python literal quoted the way ruff format writes it."""
    if isinstance(v, str):
        if '"' in v and "'" not in v:
            return "'" + v.replace("\\", "\\\\") + "'"
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    return repr(v)


def _call(indent: int, head: str, args: list[tuple[str, Any]], tail: str = ",") -> list[str]:
    """``head(args)`` on one line when it fits, else one argument per line with a magic trailing comma."""
    parts = [f"{k}={_value(v, indent + 4)}" if k else _value(v, indent + 4) for k, v in args]
    one = " " * indent + f"{head}({', '.join(parts)}){tail}"
    if len(one) <= _LINE_LENGTH and "\n" not in one:
        return [one]
    out = [" " * indent + f"{head}("]
    for k, v in args:
        value = _value(v, indent + 4, exploded_prefix=f"{k}=" if k else "")
        out.append(value if "\n" in value else " " * (indent + 4) + (f"{k}=" if k else "") + value + ",")
    out.append(" " * indent + ")" + tail)
    return out


def _value(v: Any, indent: int, exploded_prefix: str | None = None) -> str:
    """A value as an argument; a tuple too long for its line is exploded (only when ``exploded_prefix``)."""
    if not isinstance(v, tuple):
        return _lit(v)
    inner = ", ".join(_lit(x) for x in v)
    one = f"({inner},)" if len(v) == 1 else f"({inner})"
    if exploded_prefix is None or indent + len(exploded_prefix) + len(one) + 1 <= _LINE_LENGTH or len(v) < 2:
        return one
    pad = " " * indent
    body = "\n".join(f"{pad}    {_lit(x)}," for x in v)
    return f"{pad}{exploded_prefix}(\n{body}\n{pad}),"


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _source_digest(source: Path, files: list[str]) -> str:
    h = hashlib.sha256()
    for rel in sorted(files):
        h.update(rel.encode() + b"\0" + (source / rel).read_bytes() + b"\0")
    return h.hexdigest()


def generate(reference: Path, version: str) -> str:
    """The text of the table module for ``version`` from the reference folder of that release."""
    source = reference / "source"
    csv_text = (reference / "parameters.csv").read_text(encoding="utf-8")
    stock_text = (source / _STOCK).read_text(encoding="utf-8")
    found, files = scan_source(source)
    params = table_params(source, _notes(csv_text))
    others = {k: v for k, v in found.items() if v.node != "slam_toolbox"}
    problems = cross_check(csv_text, params, others)
    if problems:
        raise ValueError("parameters.csv disagrees with the source:\n  " + "\n  ".join(problems))
    stock = parse_stock_yaml(stock_text)
    declared = {p.name for p in params}
    for entry in stock:
        if entry.kind == "param" and entry.name not in declared:
            raise ValueError(f"stock YAML sets {entry.name!r}, which the source does not declare")
    w = [
        f'"""slam_toolbox {version}: declared parameters and the stock mapper_params_online_async.yaml.',
        "",
        "DO NOT EDIT: generated by `python -m mapkeeper.schema._slamgen` from "
        f"reference/slam_toolbox-{version}/source:",
        "the declare_parameter calls in src/, lib/ and solvers/ with the member declarations of their headers",
        f"({len(files)} files, sha256 {_source_digest(source, files)}), {_STOCK}",
        f"(sha256 {_sha(stock_text.encode())}) and the notes of parameters.csv",
        f"(sha256 {_sha(csv_text.encode())}), which is cross-checked against the source.",
        '"""',
        "",
        "# ruff: noqa: E501",
        "from __future__ import annotations",
        "",
        "from mapkeeper.schema.slam_records import Param, SlamLine",
        "",
        f"VERSION = {_lit(version)}",
        "",
        "# Every parameter the slam_toolbox node declares, in the order the source declares them.",
        "PARAMETERS: dict[str, Param] = {",
    ]
    for p in params:
        w.extend(_call(4, f"{_lit(p.name)}: Param", list(p._asdict().items())))
    w += ["}", "", "# The body of `slam_toolbox: ros__parameters:` in the stock file, line by line."]
    w.append("STOCK: tuple[SlamLine, ...] = (")
    for line in stock:
        args: list[tuple[str, Any]] = [("", line.kind)]
        if line.kind == "comment":
            args.append(("text", line.text))
        elif line.kind == "param":
            args += [("name", line.name), ("value", line.value), ("comment", line.comment)]
        w.extend(_call(4, "SlamLine", args))
    w.append(")")
    return "\n".join(w) + "\n"


def main(argv: list[str]) -> int:
    """Write the module for the release whose reference folder is ``argv[0]``."""
    if len(argv) != 1:
        sys.stderr.write("usage: python -m mapkeeper.schema._slamgen REFERENCE_DIR (e.g. slam_toolbox-2.6.10)\n")
        return 2
    reference = Path(argv[0])
    version = reference.name.rsplit("-", 1)[-1]
    module_path(version).write_text(generate(reference, version), encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
