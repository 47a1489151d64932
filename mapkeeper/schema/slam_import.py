"""Turn an existing robot's slam.yaml into spec overrides against the stock parameter set.

Every parameter whose value differs from the stock mapper_params_online_async.yaml
of the chosen release (or that the stock file does not set) becomes an override;
its reason is taken from the line's own comment (``# rosorin: why``) when there is
one. Unknown keys are reported with a did-you-mean, values of the wrong type are
reported as ROS would reject them, and stock parameters the file does not set are
reported too: the robot ran them at slam_toolbox's code default, which is not
always the stock file's value (minimum_distance_penalty 0.05 vs 0.5, ...).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from mapkeeper.errors import SpecError
from mapkeeper.schema.slam import (
    DERIVED,
    MAX_RANGE_SLACK_M,
    MAX_RANGE_SLACK_RATIO,
    check_declared,
    check_value,
    table,
)

__all__ = ["ImportResult", "import_slam_yaml"]

_KEY_LINE = re.compile(r"^\s*(?P<name>[A-Za-z_][A-Za-z0-9_]*)\s*:(?P<rest>.*)$")
_ROBOT_PREFIX = re.compile(r"^[A-Za-z0-9_.-]+:\s*")


@dataclass
class ImportResult:
    """What an imported slam.yaml amounts to in the spec's terms."""

    source: str
    version: str
    overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    derived: dict[str, Any] = field(default_factory=dict)
    unknown: list[dict[str, Any]] = field(default_factory=list)
    invalid: list[dict[str, Any]] = field(default_factory=list)
    missing: list[dict[str, Any]] = field(default_factory=list)

    def spec_section(self) -> dict[str, Any]:
        """The ``slam:`` section of a spec with these overrides."""
        return {"slam": {"version": self.version, "overrides": self.overrides}}

    def derived_hints(self) -> list[str]:
        """What the rest of the spec must say for the imported values of derived parameters to be accepted."""
        hints: list[str] = []
        for name, info in self.derived.items():
            v, source = info["value"], info["from"]
            if name == "min_laser_range":
                hints.append(f"{name} {v} is derived from {source}: it needs {source} <= {v}")
            elif name == "max_laser_range":
                low = max(v - MAX_RANGE_SLACK_M, v / MAX_RANGE_SLACK_RATIO)
                hints.append(f"{name} {v} is derived from {source}: it needs {source} between {low:.2f} and {v}")
            else:
                hints.append(f"{name} {v!r} is derived from {source}: it needs {source}: {v}")
        return hints

    def to_json(self) -> dict[str, Any]:
        """The whole result as one JSON-able document."""
        return {
            "source": self.source,
            "version": self.version,
            "slam": self.spec_section()["slam"],
            "derived": self.derived,
            "derived_hints": self.derived_hints(),
            "unknown": self.unknown,
            "invalid": self.invalid,
            "missing": self.missing,
        }


def _comments(text: str) -> dict[str, tuple[int, str]]:
    """name -> (line, comment text) of every ``name: value  # comment`` line (comment lines themselves skipped)."""
    out: dict[str, tuple[int, str]] = {}
    for i, raw in enumerate(text.splitlines(), start=1):
        if raw.lstrip().startswith("#"):
            continue
        m = _KEY_LINE.match(raw)
        if not m:
            continue
        rest = m["rest"]
        comment = ""
        # a '#' starts a comment only after whitespace, and not inside quotes (good enough for ROS files)
        cm = re.search(r"\s#(.*)$", rest)
        if cm and rest.count("'") % 2 == 0 and rest.count('"') % 2 == 0:
            comment = cm.group(1).strip()
        out.setdefault(m["name"], (i, comment))
    return out


def _reason(comment: str, stock_comment: str) -> str:
    """The reason written on a changed line: ``# rosorin: why`` -> ``why``; a bare marker or the stock
    file's own comment left on the line says nothing."""
    if not comment or comment == stock_comment:
        return ""
    m = _ROBOT_PREFIX.match(comment)
    if m:
        return comment[m.end() :].strip()
    if re.fullmatch(r"[A-Za-z0-9_.-]+", comment):
        return ""
    return comment.replace("#", "").strip()


def _parameters(data: Any, path: Path) -> dict[str, Any]:
    if isinstance(data, dict):
        if "ros__parameters" in data and isinstance(data["ros__parameters"], dict):
            return data["ros__parameters"]
        nodes = [v for v in data.values() if isinstance(v, dict) and "ros__parameters" in v]
        if len(nodes) == 1 and isinstance(nodes[0]["ros__parameters"], dict):
            return nodes[0]["ros__parameters"]
        if len(nodes) > 1:
            raise SpecError("holds parameters of several nodes; import one node's slam.yaml", path=path)
        if data and not any(isinstance(v, dict) for v in data.values()):
            return data
    raise SpecError("no slam_toolbox parameters found (expected slam_toolbox: ros__parameters: ...)", path=path)


def import_slam_yaml(path: Path, version: str = "2.6.10") -> ImportResult:
    """Read ``path`` (a slam.yaml from a robot) and express it as overrides against ``version``'s stock set."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError("no such file", path=path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read: {exc}", path=path) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise SpecError(
            f"not valid YAML: {getattr(exc, 'problem', exc)}", path=path, line=mark.line + 1 if mark else None
        ) from None
    params = _parameters(data, Path(path))
    tbl = table(version)
    stock = tbl.stock_values()
    stock_comments = {e.name: e.comment.lstrip("#").strip() for e in tbl.stock if e.kind == "param"}
    comments = _comments(text)
    result = ImportResult(source=str(path), version=version)
    default_reason = f"imported from {Path(path).name}"
    for name, value in params.items():
        line, comment = comments.get(name, (None, ""))
        problem = check_declared(name, tbl)
        if problem is not None:
            result.unknown.append({"name": name, "line": line, "message": problem})
            continue
        typed, why = check_value(tbl.params[name], value)
        if why is not None:
            result.invalid.append({"name": name, "line": line, "message": why})
            continue
        if name in stock and typed == stock[name]:
            continue
        reason = _reason(comment, stock_comments.get(name, "")) or default_reason
        if name in DERIVED:
            result.derived[name] = {"value": typed, "from": DERIVED[name]}
        result.overrides[name] = {"value": typed, "reason": reason}
    for name, stock_value in stock.items():
        if name not in params:
            p = tbl.params[name]
            result.missing.append(
                {
                    "name": name,
                    "stock": stock_value,
                    "code_default": p.default,
                    "message": f"not set: slam_toolbox ran it at its code default {p.default}; "
                    f"the rendered slam.yaml writes the stock value {stock_value!r}",
                }
            )
    return result
