"""Load a robot spec file: YAML with line numbers -> validated :class:`RobotSpec`, slam resolved once.

This is the one boundary where pydantic's ValidationError and the slam rules' findings
become a :class:`~mapkeeper.errors.SpecError` whose lines read
``specs/rosorin.yaml:14: slam.overrides.max_laser_range: <why>``. The spec it returns
carries its resolved slam parameter set (``spec.resolved_slam``).
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from mapkeeper.errors import ErrorItem, SpecError
from mapkeeper.schema._types import shown
from mapkeeper.schema.models import RobotSpec
from mapkeeper.schema.nav2 import nav2_findings
from mapkeeper.schema.resolve import resolve_slam

__all__ = ["MAX_FILE_BYTES", "LoadedSpec", "Located", "compose_node", "load_spec", "parse_spec", "read_text_file"]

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

MAX_FILE_BYTES = 1 << 20
"""A spec is a few KB, a robot's slam.yaml or Nav2 parameter file some tens of KB."""
MAX_NODES = 20_000
"""YAML nodes of a file once its aliases are expanded (the seed spec has about 150)."""
MAX_DEPTH = 64
"""Nesting of a file (the spec nests five levels deep)."""
_MAX_INT_DIGITS = 20  # 2^63 has 19 digits: a longer integer is refused before Python converts it

_TAG = "tag:yaml.org,2002:"
_SCALAR_TAGS = {f"{_TAG}{t}" for t in ("str", "int", "float", "bool", "null")}
_KINDS = {f"{_TAG}int": "an integer", f"{_TAG}float": "a number", f"{_TAG}bool": "a boolean", f"{_TAG}null": "null"}
_TAG_HINTS = {
    f"{_TAG}merge": "'<<' merge keys are not supported: write the keys out",
    f"{_TAG}timestamp": "YAML 1.1 reads this as a date/time: quote it if it is text",
    f"{_TAG}value": "YAML 1.1 reads a lone '=' as a 'value' key: quote it",
}
_KIND = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def read_text_file(path: Path, what: str = "spec") -> str:
    """The UTF-8 text of the regular file ``path``; SpecError (exit 2) for anything else.

    Opened without blocking, then checked on the open file: a FIFO would block the reader until a writer
    appears (for ever), a device can be endless. Files over :data:`MAX_FILE_BYTES` are refused.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise SpecError(f"no such {what} file", path=path) from None
    except OSError as exc:
        raise SpecError(f"cannot read the {what}: {exc.strerror}", path=path) from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            kind = next((name for test, name in _KIND if test(mode)), "not a regular file")
            raise SpecError(f"is {kind}, not a regular file: a {what} is read from a file", path=path)
        data = os.read(fd, MAX_FILE_BYTES + 1)
        while len(data) <= MAX_FILE_BYTES and (more := os.read(fd, MAX_FILE_BYTES + 1 - len(data))):
            data += more
    except OSError as exc:
        raise SpecError(f"cannot read the {what}: {exc.strerror}", path=path) from None
    finally:
        os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        raise SpecError(f"larger than {MAX_FILE_BYTES >> 20} MiB: not a {what}", path=path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(f"not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})", path=path) from None


def compose_node(text: str, path: Path, *, ros_params: bool = False) -> yaml.Node | None:
    """The YAML node tree of ``text`` (None for an empty document), checked; SpecError with file:line:field.

    The one composition step of every YAML file mapkeeper reads (specs here, a robot's slam.yaml in
    :mod:`.slam_import`), so both get the same limits and messages: at most :data:`MAX_NODES` nodes
    with aliases expanded (counted without expanding them: an alias bomb is refused in milliseconds),
    :data:`MAX_DEPTH` levels, no recursive alias, only text keys, only the plain YAML types (no merge
    keys, timestamps or custom tags), integers within 64 bits, explicitly typed scalars that parse.

    With ``ros_params`` (a ROS 2 parameter file, :mod:`.rosparams`) only the limits apply and every
    alias is refused as rcl refuses it (rcl_yaml_param_parser/src/parse.c:879, ``YAML_ALIAS_EVENT``:
    "Will not support aliasing"); how scalars and keys read is then rcl's business, not the spec's.
    """
    try:
        node: yaml.Node | None = yaml.compose(text, Loader=_COMPOSER)
    except yaml.reader.ReaderError as exc:  # its text is two lines and has no line number: say it in one
        at = exc.position
        code = exc.character if isinstance(exc.character, int) else ord(exc.character)
        raise SpecError(
            f"not valid YAML: {exc.reason}: U+{code:04X} at column {at - text.rfind(chr(10), 0, at)} (where a text "
            'needs one, write it as an escape in double quotes, e.g. "\\x01")',
            path=path,
            line=text.count("\n", 0, at) + 1,
        ) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = " ".join(str(getattr(exc, "problem", None) or exc).split())  # one line, whatever the error
        raise SpecError(f"not valid YAML: {problem}", path=path, line=line) from None
    except RecursionError:
        raise SpecError(f"not valid YAML: nested deeper than {MAX_DEPTH} levels", path=path) from None
    if node is not None:
        _Checker(path, ros_params=ros_params).visit(node, (), 0)
    return node


class _Checker:
    """One pass over a composed node graph; every node is checked once however many aliases name it."""

    def __init__(self, path: Path, *, ros_params: bool = False) -> None:
        self.path = path
        self.ros_params = ros_params
        self.sizes: dict[int, int] = {}
        self.visiting: set[int] = set()

    def fail(self, node: yaml.Node, loc: Loc, why: str) -> SpecError:
        return SpecError(why, path=self.path, line=node.start_mark.line + 1, field=_dotted(loc) or None)

    def visit(self, node: yaml.Node, loc: Loc, depth: int) -> int:
        """The size of ``node`` with its aliases expanded."""
        key = id(node)
        if key in self.sizes:
            if self.ros_params:
                where = node.start_mark.line + 1
                raise self.fail(
                    node, loc, f"Will not support aliasing (the anchor at line {where} is used again by an alias)"
                )
            return self.sizes[key]
        if key in self.visiting:
            raise self.fail(node, loc, "an alias names a node that contains it (a recursive YAML structure)")
        if depth > MAX_DEPTH:
            raise self.fail(node, loc, f"nested deeper than {MAX_DEPTH} levels")
        total = 1
        self.visiting.add(key)
        if isinstance(node, yaml.MappingNode):
            self.tag(node, loc, f"{_TAG}map")
            for key_node, value_node in node.value:
                child = (*loc, self.key(key_node, loc))
                total += 1 + self.visit(value_node, child, depth + 1)
                self.bound(total, node, loc)
        elif isinstance(node, yaml.SequenceNode):
            self.tag(node, loc, f"{_TAG}seq")
            for i, item in enumerate(node.value):
                total += self.visit(item, (*loc, i), depth + 1)
                self.bound(total, node, loc)
        else:
            self.scalar(node, loc)
        self.visiting.discard(key)
        self.sizes[key] = total
        return total

    def bound(self, total: int, node: yaml.Node, loc: Loc) -> None:
        if total > MAX_NODES:
            raise self.fail(
                node, loc, f"more than {MAX_NODES} YAML nodes once its aliases are expanded (an alias bomb?)"
            )

    def tag(self, node: yaml.Node, loc: Loc, allowed: str) -> None:
        if self.ros_params:
            return
        if node.tag != allowed:
            hint = _TAG_HINTS.get(node.tag, "only text, numbers, true/false, null, lists and mappings are read")
            raise self.fail(node, loc, f"YAML tag {node.tag} is not allowed: {hint}")

    def key(self, node: yaml.Node, loc: Loc) -> str:
        if self.ros_params:
            return str(node.value) if isinstance(node, yaml.ScalarNode) else "?"
        if not isinstance(node, yaml.ScalarNode):
            raise self.fail(node, loc, "a mapping key must be text, not a list or a mapping")
        if node.tag == f"{_TAG}str":
            return str(node.value)
        if node.tag in _TAG_HINTS:
            raise self.fail(node, loc, _TAG_HINTS[node.tag])
        kind = _KINDS.get(node.tag, node.tag)
        raise self.fail(node, loc, f"the key {node.value!r} is read as {kind}, not text: keys are text (quote it)")

    def scalar(self, node: yaml.Node, loc: Loc) -> None:
        if self.ros_params:
            return
        if node.tag not in _SCALAR_TAGS:
            self.tag(node, loc, f"{_TAG}str")
        if node.tag == f"{_TAG}str":
            return
        digits = len(str(node.value).replace("_", "").lstrip("+-"))
        if node.tag == f"{_TAG}int" and digits > _MAX_INT_DIGITS:
            raise self.fail(node, loc, f"an integer of {digits} digits: outside the 64 bits of a ROS integer")
        try:
            value = _CONSTRUCTOR.construct_object(node, deep=True)
        except (ValueError, KeyError, OverflowError, yaml.YAMLError):
            raise self.fail(node, loc, f"{node.value!r} is not {_KINDS[node.tag]}") from None
        if isinstance(value, int) and not isinstance(value, bool) and not -(2**63) <= value < 2**63:
            raise self.fail(node, loc, f"{value} is outside the 64 bits of a ROS integer")


def _compose(text: str, path: Path) -> tuple[Any, dict[Loc, int]]:
    node = compose_node(text, path)
    lines: dict[Loc, int] = {}
    if node is None:
        return None, lines
    return _build(node, (), lines, path), lines


def _build(node: yaml.Node, loc: Loc, lines: dict[Loc, int], path: Path) -> Any:
    """Python values from a node tree that :func:`compose_node` checked (keys are text, tags plain)."""
    lines.setdefault(loc, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[str, Any] = {}
        for key_node, value_node in node.value:
            key = str(key_node.value)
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
    # a key holding a control character is quoted, so that the message stays one line
    return ".".join(shown(p) if isinstance(p, str) else str(p) for p in loc)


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
    nav2 = nav2_findings(spec)  # the navigation section's rules (schema/nav2.py)
    errors = [(_loc(f.field), f.message) for f in resolved.errors]
    errors += [(f.loc, f.message) for f in nav2 if not f.warning]
    if errors:
        raise _spec_error(path, errors, lines)
    warnings = [Located(f.field, f.message, _line_for(lines, _loc(f.field))) for f in resolved.findings if f.warning]
    warnings += [Located(f.field, f.message, _line_for(lines, f.loc)) for f in nav2 if f.warning]
    digest = _sha256(text.encode("utf-8")).hexdigest()
    return LoadedSpec(spec=spec.with_resolved_slam(resolved), path=path, sha256=digest, warnings=warnings, lines=lines)


def load_spec(path: Path | str) -> LoadedSpec:
    """Read and validate the spec at ``path`` (SpecError on a missing file, bad YAML or invalid values)."""
    p = Path(path)
    return parse_spec(read_text_file(p, "spec"), p)
