"""Load a robot spec file: YAML with line numbers -> validated :class:`RobotSpec`, slam resolved once.

This is the one boundary where pydantic's ValidationError and the slam rules' findings
become a :class:`~mapkeeper.errors.SpecError` whose lines read
``specs/rosorin.yaml:14: slam.overrides.max_laser_range: <why>``. The spec it returns
carries its resolved slam parameter set (``spec.resolved_slam``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from mapkeeper.errors import ErrorItem, SpecError
from mapkeeper.schema.models import RobotSpec
from mapkeeper.schema.resolve import resolve_slam

__all__ = ["LoadedSpec", "Located", "load_spec", "parse_spec"]

# CPython's own SHA-256: hashlib would first initialise OpenSSL, a noticeable part of `validate`'s start-up.
try:
    from _sha256 import sha256 as _sha256  # type: ignore[import-not-found, unused-ignore]  # Python <= 3.11
except ImportError:  # pragma: no cover - other Pythons
    try:
        from _sha2 import sha256 as _sha256  # type: ignore[import-not-found, no-redef, unused-ignore]
    except ImportError:
        from hashlib import sha256 as _sha256  # type: ignore[assignment, no-redef, unused-ignore]

Loc = tuple[str | int, ...]


@dataclass(frozen=True)
class Located:
    """A finding with its place in the file."""

    field: str
    message: str
    line: int | None

    def format(self, path: Path) -> str:
        """``file:line: field: message``."""
        where = f"{path}:{self.line}" if self.line is not None else f"{path}"
        return f"{where}: {self.field}: {self.message}" if self.field else f"{where}: {self.message}"


@dataclass(frozen=True)
class LoadedSpec:
    """A validated spec with where it came from: path, content hash and warnings."""

    spec: RobotSpec
    path: Path
    sha256: str
    warnings: list[Located] = field(default_factory=list)
    lines: dict[Loc, int] = field(default_factory=dict, repr=False)

    @property
    def short_hash(self) -> str:
        """First 12 hex digits of the spec file's sha256 (written into generated headers)."""
        return self.sha256[:12]

    def with_maps_dir(self, maps_dir: Path | None) -> LoadedSpec:
        """This spec with ``maps.directory`` replaced (``--maps-dir``: a copy of a robot's store, tests).

        The hash stays the spec file's: the override is a property of the command, not of the spec.
        """
        if maps_dir is None:
            return self
        maps = self.spec.maps.model_copy(update={"directory": str(Path(maps_dir).resolve())})
        return replace(self, spec=self.spec.model_copy(update={"maps": maps}))

    def line_of(self, *loc: str | int) -> int | None:
        """Line of the deepest known key on ``loc`` (for messages raised after loading)."""
        return _line_for(self.lines, tuple(loc))


class _LineLoader(yaml.SafeLoader):
    """SafeLoader that refuses duplicate keys (the last one would silently win)."""


# libyaml's composer when PyYAML has it (same nodes and marks, several times faster); the scalars are
# constructed by one pure-Python SafeConstructor either way, so values are typed identically.
_COMPOSER: Any = getattr(yaml, "CSafeLoader", _LineLoader)
_CONSTRUCTOR = _LineLoader("")


def _compose(text: str, path: Path) -> tuple[Any, dict[Loc, int]]:
    try:
        node = yaml.compose(text, Loader=_COMPOSER)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise SpecError(f"not valid YAML: {problem}", path=path, line=line) from None
    lines: dict[Loc, int] = {}
    if node is None:
        return None, lines
    return _build(node, (), lines, path), lines


def _build(node: yaml.Node, loc: Loc, lines: dict[Loc, int], path: Path) -> Any:
    lines.setdefault(loc, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = _CONSTRUCTOR.construct_object(key_node, deep=True)
            if key in out:
                raise SpecError(
                    f"duplicate key {key!r}: YAML keeps only the last one, so the first is silently lost",
                    path=path,
                    line=key_node.start_mark.line + 1,
                )
            child: Loc = (*loc, key)
            lines[child] = key_node.start_mark.line + 1
            out[key] = _build(value_node, child, lines, path)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_build(v, (*loc, i), lines, path) for i, v in enumerate(node.value)]
    return _CONSTRUCTOR.construct_object(node, deep=True)


def _line_for(lines: dict[Loc, int], loc: Loc) -> int | None:
    while loc:
        if loc in lines:
            return lines[loc]
        loc = loc[:-1]
    return lines.get(())


def _dotted(loc: Loc) -> str:
    return ".".join(str(p) for p in loc)


def _clean_loc(loc: tuple[Any, ...]) -> Loc:
    # pydantic adds union-member and validator tags ("float", "list[int]", "function-after[...]")
    # to the location; they are not keys of the file.
    out: list[str | int] = []
    for part in loc:
        if isinstance(part, str) and ("[" in part or part in {"bool", "int", "float", "str"}):
            continue
        out.append(part)
    return tuple(out)


def _expand(exc: ValidationError) -> list[tuple[Loc, str]]:
    """(location, message) per problem pydantic found."""
    out: list[tuple[Loc, str]] = []
    for err in exc.errors(include_url=False):
        loc = _clean_loc(tuple(err["loc"]))
        if err["type"] == "extra_forbidden":
            out.append((loc, "unknown key (not part of the spec; check the spelling)"))
        else:
            out.append((loc, str(err["msg"]).removeprefix("Value error, ")))
    return out


def _loc(dotted: str) -> Loc:
    return tuple(int(p) if p.isdigit() else p for p in dotted.split("."))


def _spec_error(path: Path, found: list[tuple[Loc, str]], lines: dict[Loc, int]) -> SpecError:
    """One SpecError listing every problem as ``file:line: field: why`` (duplicates dropped)."""
    problems: list[str] = []
    items: list[ErrorItem] = []  # the same problems with their parts, for --json
    first_line: int | None = None
    for loc, msg in found:
        line = _line_for(lines, loc)
        item = Located(_dotted(loc), msg, line).format(path)
        if item in problems:
            continue
        problems.append(item)
        items.append(ErrorItem(msg, str(path), line, _dotted(loc) or None))
        if first_line is None:
            first_line = line
    summary = problems[0] if len(problems) == 1 else f"{path}: {len(problems)} problems\n  " + "\n  ".join(problems)
    return SpecError(summary, problems=items, line=first_line)


def parse_spec(text: str, path: Path) -> LoadedSpec:
    """Parse and validate spec ``text`` read from ``path``; raise SpecError listing every problem."""
    data, lines = _compose(text, path)
    try:
        spec = RobotSpec.model_validate(data)
    except ValidationError as exc:
        raise _spec_error(path, _expand(exc), lines) from None
    resolved = resolve_slam(spec)
    if resolved.errors:
        raise _spec_error(path, [(_loc(f.field), f.message) for f in resolved.errors], lines)
    warnings = [Located(f.field, f.message, _line_for(lines, _loc(f.field))) for f in resolved.findings if f.warning]
    digest = _sha256(text.encode("utf-8")).hexdigest()
    return LoadedSpec(spec=spec.with_resolved_slam(resolved), path=path, sha256=digest, warnings=warnings, lines=lines)


def load_spec(path: Path | str) -> LoadedSpec:
    """Read and validate the spec at ``path`` (SpecError on a missing file, bad YAML or invalid values)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise SpecError("no such spec file", path=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"cannot read spec: {exc}", path=p) from None
    return parse_spec(text, p)
