"""Fuzz the spec loader and `import` (issue 14, "A fuzz suite that keeps it so").

Inputs are mutations of specs/rosorin.yaml and of real slam_toolbox parameter files (the stock
2.6.10 configs in ../shared, tests/schema/import_fixtures):

- as data: any field replaced by a hostile value (every control character, huge and non-finite
  numbers, long strings, path and template tricks), swapped to another type (a scalar for a list, a
  mapping for a number ...), deleted, or joined by a key of a hostile name; then dumped as YAML;
- as text: a value replaced by hostile YAML (tags, anchors and aliases, merge keys, directives,
  escapes, 5000-digit numbers, deep nesting), hostile lines inserted (an alias bomb, non-text keys),
  lines deleted, repeated or re-indented, the file truncated;
- as bytes: non-UTF-8 bytes, BOMs, NULs, UTF-16, CR or CRLF line ends, random bytes, a file over the
  size limit.

A spec goes through `validate`, `diff` against a rendered folder, `render --out` into a folder that
does not exist and into one rendered before; a parameter file through `import` (with other node
names and launch variables now and then). Each case runs in a forked child (tests/fuzz/forked.py)
with a deadline and a memory limit. Every command must end in exit 0, 1 or 2 with no traceback;
a refusal prints `error:` lines that name the file and no raw control character, writes nothing
(no output folder, the rendered folder unchanged); `--json` prints one strict JSON document. The
commands must agree: a spec `validate` accepts renders, one it refuses is refused by `render` and
`diff` too; a rendered file holds no control character; a fragment `import` prints merges into the
seed spec and validates.

The cases are fixed (derandomized) so CI is stable; MAPKEEPER_FUZZ_RANDOM=1 draws new ones,
MAPKEEPER_FUZZ_SCALE=N runs N times as many and MAPKEEPER_FUZZ_EXAMPLES=N exactly N per test. The
number of cases tried is printed at the end.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import tempfile
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests.fuzz.forked import in_child, print_cases, run_cli_here
from tests.helpers import REPO, SHARED
from tests.schema.patching import SEED_SPEC, merged_spec

pytestmark = pytest.mark.fuzz

CASE_DEADLINE_S = 30.0  # a case runs four commands on a few KB; each takes well under a second
SCALE = max(1, int(os.environ.get("MAPKEEPER_FUZZ_SCALE", "1")))
EXAMPLES = int(os.environ.get("MAPKEEPER_FUZZ_EXAMPLES", "0"))  # per test, as the other fuzz suites take it
RANDOM = os.environ.get("MAPKEEPER_FUZZ_RANDOM", "") not in ("", "0")
TRIED: Counter[str] = Counter()

STOCK_CONFIG = SHARED / "reference" / "slam_toolbox-2.6.10" / "config"
IMPORT_FIXTURES = REPO / "tests" / "schema" / "import_fixtures"
SEED_TEXT = SEED_SPEC.read_text(encoding="utf-8")
SEED_DATA: dict[str, Any] = yaml.safe_load(SEED_TEXT)

# what a refusal may print on stderr, and what no line of stderr may hold (a raw control character
# would end the line on a terminal or in the journal, or move the cursor)
_RAW_CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u2028\u2029]")
_RENDERED_CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u2028\u2029]")


def _settings(examples: int) -> settings:
    return settings(
        max_examples=EXAMPLES or examples * SCALE,
        deadline=None,  # the forked child has its own, and kills a hang
        database=None,
        derandomize=not RANDOM,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.large_base_example],
    )


@pytest.fixture(scope="module", autouse=True)
def _report_cases(request: pytest.FixtureRequest) -> Iterator[None]:
    """Print how many cases ran (past pytest's capture, so it shows in every run)."""
    yield
    print_cases(request, "spec/import fuzz", TRIED)


# --- what every command run must do ----------------------------------------------------------------------


def _strict_json(text: str) -> Any:
    def refuse(constant: str) -> None:
        raise AssertionError(f"--json printed {constant}, which is not JSON")

    return json.loads(text, parse_constant=refuse)


def _check_run(name: str, args: list[str], file: Path) -> tuple[int, str, str]:
    """Run one command in this (child) process and hold it to the rules; (code, stdout, stderr)."""
    code, out, err = run_cli_here(args)
    where = (name, args, code, err[-3000:])
    assert code in (0, 1, 2), where
    assert "Traceback" not in err, where
    assert not _RAW_CONTROL.search(err), ("a raw control character on stderr", *where)
    lines = err.splitlines()
    errors = [x for x in lines if x.startswith("error: ")]
    if code == 2:
        assert errors, ("exit 2 without an error: line", *where)
        assert all(len(x) > len("error: ") for x in errors), where
        named = [x for x in errors if str(file) in x or x.startswith("error: --")]  # the file, or an option
        assert named == errors, ("an error line that names neither the file nor an option", *where)
        # each line a warning, an `error:` line or one of its indented problems (`  file:line: field: why`)
        assert all(x.startswith(("error: ", "warning: ", f"  {file}")) for x in lines), where
        if name != "validate":  # validate prints one error line per problem; the others one error
            assert len(errors) == 1, where
    else:
        assert not errors, where
    if "--json" in args:
        doc = _strict_json(out)
        assert isinstance(doc, dict), where
        if code == 2:
            assert doc["ok"] is False and doc["errors"], where
            for item in doc["errors"]:
                assert set(item) >= {"file", "line", "field", "message"}, where
    return code, out, err


def _snapshot(folder: Path) -> dict[str, tuple[int, int, bytes]]:
    """Every entry below ``folder``: its mode, modification time and bytes (b"" for a folder)."""
    out: dict[str, tuple[int, int, bytes]] = {}
    for p in sorted(folder.rglob("*")):
        st_ = p.lstat()
        out[str(p.relative_to(folder))] = (st_.st_mode, st_.st_mtime_ns, p.read_bytes() if p.is_file() else b"")
    return out


def _warm_up() -> None:
    """Import in the parent what every case needs, so that each forked child starts warm."""
    import jinja2
    import pydantic

    import mapkeeper.cli
    import mapkeeper.commands.spec
    import mapkeeper.render
    import mapkeeper.schema
    import mapkeeper.schema.slam_import
    from mapkeeper.render import environment

    environment()
    del jinja2, pydantic, mapkeeper


# --- spec cases ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def rendered(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The seed spec rendered once: the folder `diff` compares with and `render` writes over."""
    out = tmp_path_factory.mktemp("fuzz-spec") / "rendered"
    code, _, err = run_cli_here(["render", str(SEED_SPEC), "--out", str(out)])
    assert code == 0, err
    return out


def _spec_case(data: bytes, rendered: Path, as_json: tuple[bool, bool, bool]) -> list[tuple[str, int]]:
    """validate, diff, render into a new and into a rendered folder; the rules and their agreement."""
    with tempfile.TemporaryDirectory(prefix="mk-fuzz-spec-") as tmp:
        folder = Path(tmp)
        os.chdir(folder)  # a write to a relative path would land here and show below
        spec = folder / "robot.yaml"
        spec.write_bytes(data)
        old = folder / "old"
        shutil.copytree(rendered, old, copy_function=shutil.copy2)
        before = _snapshot(folder)
        j = [["--json"] if flag else [] for flag in as_json]
        v, _, _ = _check_run("validate", ["validate", *j[0], str(spec)], spec)
        assert v in (0, 2)
        d, _, _ = _check_run("diff", ["diff", *j[1], str(spec), str(old)], spec)
        assert _snapshot(folder) == before, "diff wrote"
        assert (d == 2) == (v == 2), ("validate and diff disagree", v, d)
        new = folder / "new"
        r, _, _ = _check_run("render", ["render", *j[2], str(spec), "--out", str(new)], spec)
        assert r == v, ("validate and render disagree", v, r)
        r_old, _, _ = _check_run("render", ["render", str(spec), "--out", str(old)], spec)
        assert r_old == v, ("validate and render disagree", v, r_old)
        if v == 2:
            assert _snapshot(folder) == before, "a refused render wrote"
        else:
            manifest = _strict_json((new / "MANIFEST.json").read_text(encoding="utf-8"))
            files = sorted(str(p.relative_to(new)) for p in new.rglob("*") if p.is_file())
            assert files == sorted([*manifest, "MANIFEST.json"]), "render wrote other files than its manifest lists"
            for rel in files:
                m = _RENDERED_CONTROL.search((new / rel).read_text(encoding="utf-8"))
                assert m is None, f"{rel} holds the control character {m.group()!r}"
    return [("validate", v), ("diff", d), ("render", r)]


def run_case(kind: str, case: Callable[[], list[tuple[str, int]]]) -> None:
    """One case in a forked child (which may chdir: the parent's cwd stays); exit codes become events."""
    TRIED[kind] += 1
    for name, code in in_child(case, deadline_s=CASE_DEADLINE_S, warm_up=_warm_up):
        event(f"{name}: exit {code}")


# --- hostile values -----------------------------------------------------------------------------------

CONTROL_CHARS = [chr(c) for c in [*range(0x20), *range(0x7F, 0xA0)]] + ["\u2028", "\u2029", "\ufeff", "\ufffe"]
SPECIAL_STRINGS = [
    "", " ", "/", "//", "/home/../etc", "/home/u/./maps", "relative/path", "~", "-", "--json", ".", "..",
    "$(var namespace)", "$(env HOME)", "{{ 7 * 7 }}", "{% raw %}", "{#", "%i", "%%", "${HOME}", "`id`", "'\"",
    "\\", "a" * 300, "a" * 5000, "rosorin\n", "/home/u\rExecStartPre=+/tmp/x", "/home/u/maps\rUser=root",
    "ünïcødé", "日本語", "\U0001f600", "null", "true", "0x10", "1e999", "nan", "2.6.10", "safe", "seed",
    "pgm", "global_costmap", "base_link", "/scan", "ros2", "sim",
]  # fmt: skip
SPECIAL_NUMBERS: list[Any] = [
    0, -1, 1, 2, 4, 8, 10, 255, 256, 1000, 1001, 2**31, 2**32, 2**63 - 1, 2**63, -(2**63) - 1, 10**19,
    int("9" * 4000), 0.0, -0.0, 0.5, 1.5, 1e-320, 5e-324, 1e308, float("inf"), float("-inf"), float("nan"),
    0.0004, 0.0005, 1e300, 3600.0, 3601.0, -0.17, 7.94, 100.0, 1000000.0,
]  # fmt: skip

hostile_strings = st.one_of(
    st.tuples(st.text(max_size=8), st.sampled_from(CONTROL_CHARS), st.text(max_size=8)).map("".join),
    st.sampled_from(SPECIAL_STRINGS),
    st.text(max_size=40),
)
hostile_numbers = st.one_of(
    st.sampled_from(SPECIAL_NUMBERS), st.integers(), st.floats(), st.integers(-(10**40), 10**40)
)
hostile_scalars = st.one_of(hostile_strings, hostile_numbers, st.booleans(), st.none())
hostile_values = st.recursive(
    hostile_scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.one_of(hostile_strings, st.just("value")), inner, max_size=3)
    ),
    max_leaves=8,
)


def _deep(depth: int, kind: str) -> Any:
    value: Any = 1
    for _ in range(depth):
        value = [value] if kind == "list" else {"k": value}
    return value


def _paths(node: Any, here: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Every path to a node of a loaded YAML tree (mapping keys and list indexes), the root's children on."""
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in children:
        yield (*here, key)
        yield from _paths(child, (*here, key))


def _swapped(draw: st.DrawFn, value: Any) -> Any:
    """``value`` as another type: a list for a scalar, a scalar for a mapping, text for a number ..."""
    if isinstance(value, dict):
        return draw(st.sampled_from([list(value.values()), list(value), "text", 1, None, []]))
    if isinstance(value, list):
        return draw(st.sampled_from([value[0] if value else 0, ", ".join(map(str, value)), {"k": value}, {}]))
    if isinstance(value, bool):
        return draw(st.sampled_from([int(value), str(value).lower(), "yes", [value]]))
    if isinstance(value, (int, float)):
        return draw(st.sampled_from([str(value), float(value), int(value), True, [value], {"value": value}]))
    if isinstance(value, str):
        return draw(st.sampled_from([[value], {value: value} if value else {"": 1}, 1, 1.0, False, None, ""]))
    return draw(st.sampled_from(["text", 0, [None]]))


def _same_type(value: Any) -> st.SearchStrategy[Any]:
    if isinstance(value, bool):
        return st.booleans()
    if isinstance(value, int):
        return st.one_of(st.sampled_from([v for v in SPECIAL_NUMBERS if isinstance(v, int)]), st.integers())
    if isinstance(value, float):
        return st.one_of(st.sampled_from([v for v in SPECIAL_NUMBERS if isinstance(v, float)]), st.floats())
    if isinstance(value, str):
        return hostile_strings
    if isinstance(value, list):
        return st.lists(_same_type(value[0]) if value else hostile_scalars, max_size=len(value) + 2)
    return hostile_values


@st.composite
def mutated_tree(draw: st.DrawFn, base: Any) -> bytes:
    """``base`` with up to three fields given another value (of the same type, a hostile one, another type),
    deleted or joined by a new key, dumped as YAML."""
    data = copy.deepcopy(base)
    for _ in range(draw(st.integers(0, 3))):
        paths = list(_paths(data))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = data
        for key in path[:-1]:
            parent = parent[key]
        key = path[-1]
        action = draw(st.sampled_from(["retype", "retype", "replace", "replace", "swap", "delete", "add", "deep"]))
        if action == "retype":  # another value of the same type: what may still validate, at its edges
            parent[key] = draw(_same_type(parent[key]))
        elif action == "replace":
            parent[key] = draw(hostile_values)
        elif action == "swap":
            parent[key] = _swapped(draw, parent[key])
        elif action == "delete":
            del parent[key]
        elif action == "add" and isinstance(parent, dict):
            parent[draw(hostile_strings)] = draw(hostile_values)
        elif action == "deep":
            parent[key] = _deep(
                draw(st.sampled_from([10, 63, 64, 65, 100, 150])), draw(st.sampled_from(["list", "map"]))
            )
    text = yaml.safe_dump(
        data,
        sort_keys=False,
        allow_unicode=draw(st.booleans()),
        default_flow_style=draw(st.sampled_from([False, None, True])),
        width=draw(st.sampled_from([80, 1_000_000])),
    )
    return text.encode("utf-8")


YAML_SCALARS = [
    "&a x", "*a", "*undefined", "&a [1, *a]", "!!binary aGk=", "!!python/object/apply:os.system ['true']",
    "!!python/name:os.system", "!!str 1", "!!int 0x10", "!!int abc", "!!float abc", "!!float 1e999", "!!float .nan",
    "!!timestamp x", "!!timestamp 2001-12-14", "!!set {a}", "!!omap [a: 1]", "!!pairs [a: 1]", "!!null x",
    "!!bool maybe", "!!merge x", "!!value x", "!unknown x", "!<tag:x,2000:y> z", "!e!x y", "<<", "=",
    "{<<: {a: 1}}", "2026-09-28", "12:30:00", "190:20:30.15", "0o17", "0b101", "0x_1", "1_000", "+1", ".5",
    "5.", "1e5", "1.0e+5", "-.inf", ".NaN", "~", "null", "Null", "", "''", '""', "yes", "no", "on", "off", "y",
    "n", "'quoted'", '"dq \\r x"', '"\\x00"', '"\\0"', '"\\ud800"', '"\\U0010FFFF"', '"\\U00110000"', '"\\e"',
    '"\\N"', '"\\L"', '"\\P"', '"\\_"', '"\\q"', "9" * 5000, "-" + "9" * 30, "1" + "0" * 400 + ".0",
    "0." + "0" * 400 + "1", "1.0e-400", "1.0e+400", "[" * 100 + "]" * 100, "[" * 1000, "{a: " * 70 + "1" + "}" * 70,
    "[1, 2", "'unterminated", '"unterminated', "|\n  block\n", ">-\n  folded", "? complex", "- item", "a: b: c",
    "@x", "`x", "\t1", "x #", "&", "*", "!", "%", "{", "}", "[", "]", ",", "'", "x\u2028y", "x\x85y", "x\x00y",
    "x\x1by", "\ufeffx", "&a\n*a",
]  # fmt: skip
BOMB = 'a: &a ["l", "l", "l", "l", "l", "l", "l", "l", "l"]\n' + "".join(
    f"{n}: &{n} [" + ",".join([f"*{p}"] * 9) + "]\n" for p, n in zip("abcdefgh", "bcdefghi", strict=True)
)
YAML_LINES = [
    "<<: {a: 1}", "<<: *a", "<<: [*a, *a]", "x: &a [1, 2]", "y: [*a, *a, *a]", "z: *a", BOMB, "? [a, b]\n: c",
    "1: one", "true: x", "null: x", "~: x", "2026-01-01: x", '"\\r": x', '"\\x00": x', "deep: " + "[" * 200 + "]" * 200,
    "deep: " + "{a: " * 70 + "1" + "}" * 70, "%TAG ! tag:evil.com,2000:", "%YAML 1.1", "--- !!map", "---", "...",
    "key with spaces: 1", "\ufeffrobot: x", "\t", "- a", "x" * 100_000, "robot: {name: other}", "robot:",
    "spec_version: 2", "a: !!python/object/new:os.system [true]",
]  # fmt: skip
_KEY_VALUE = re.compile(r"^(?P<indent>\s*)(?P<key>[\w\"'-]+):(?P<sep>\s+)(?P<value>[^#\s][^#]*?)(?P<comment>\s+#.*)?$")

yaml_scalars = st.one_of(
    st.sampled_from(YAML_SCALARS),
    st.integers(1, 6000).map(lambda n: "9" * n),
    st.floats().map(repr),
    st.sampled_from(CONTROL_CHARS).map(lambda c: '"' + c.encode("unicode_escape").decode() + '"'),
    st.sampled_from(CONTROL_CHARS).map(lambda c: f"a{c}b"),
    st.text(max_size=30),
)


@st.composite
def mutated_text(draw: st.DrawFn, base: str) -> bytes:
    """``base`` with one to three lines changed (hostile values and lines, deleted, repeated, re-indented)."""
    lines = base.split("\n")
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, max(0, len(lines) - 1)))
        action = draw(st.sampled_from(["value", "value", "value", "insert", "insert", "delete", "repeat", "indent"]))
        m = _KEY_VALUE.match(lines[i])
        if action == "value":
            candidates = [k for k, line in enumerate(lines) if _KEY_VALUE.match(line)]
            if candidates:
                k = draw(st.sampled_from(candidates))
                m = _KEY_VALUE.match(lines[k])
                assert m is not None
                lines[k] = f"{m['indent']}{m['key']}:{m['sep']}{draw(yaml_scalars)}{m['comment'] or ''}"
        elif action == "insert":
            indent = re.match(r"\s*", lines[i])
            prefix = indent.group() if indent and draw(st.booleans()) else ""
            lines.insert(i, "\n".join(prefix + part for part in draw(st.sampled_from(YAML_LINES)).split("\n")))
        elif action == "delete":
            del lines[i]
        elif action == "repeat":
            lines.insert(i, lines[i])
        elif action == "indent" and m is not None:
            lines[i] = draw(st.sampled_from(["", " ", "   ", "\t", "    " * 20])) + lines[i].lstrip()
    text = "\n".join(lines)
    if draw(st.integers(0, 7)) == 0:  # truncated anywhere
        text = text[: draw(st.integers(0, len(text)))]
    return text.encode("utf-8", "surrogatepass")


BAD_BYTES = [b"\xff", b"\xfe", b"\xc3", b"\xc3\x28", b"\xed\xa0\x80", b"\xc0\xaf", b"\xf4\x90\x80\x80", b"\x80", b"\0"]


@st.composite
def mutated_bytes(draw: st.DrawFn, base: bytes) -> bytes:
    """``base`` with its encoding broken: bad bytes, BOMs, NULs, UTF-16/32, line ends, random bytes, size."""
    action = draw(
        st.sampled_from(["truncate", "bom", "bom-mid", "utf16", "utf32", "insert", "flip", "crlf", "cr", "size"])
    )
    at = draw(st.integers(0, len(base)))
    if action == "truncate":
        return base[:at]
    if action == "bom":
        return b"\xef\xbb\xbf" * draw(st.integers(1, 2)) + base
    if action == "bom-mid":
        return base[:at] + b"\xef\xbb\xbf" + base[at:]
    if action == "utf16":
        return base.decode("utf-8").encode(draw(st.sampled_from(["utf-16", "utf-16-le", "utf-16-be"])))
    if action == "utf32":
        return base.decode("utf-8").encode("utf-32")
    if action == "insert":
        return base[:at] + draw(st.sampled_from(BAD_BYTES)) + base[at:]
    if action == "flip":
        buf = bytearray(base)
        for _ in range(draw(st.integers(1, 8))):
            buf[draw(st.integers(0, len(buf) - 1))] = draw(st.integers(0, 255))
        return bytes(buf)
    if action == "crlf":
        return base.replace(b"\n", b"\r\n")
    if action == "cr":
        return base.replace(b"\n", b"\r")
    limit = 1 << 20  # the loader's MAX_FILE_BYTES: a file just under it, at it and over it
    pad = limit - len(base) + draw(st.sampled_from([-2, 0, 1]))
    return base + b"#" + b"x" * (pad - 2) + b"\n"


@_settings(120)
@given(data=mutated_tree(SEED_DATA), as_json=st.tuples(st.booleans(), st.booleans(), st.booleans()))
def test_spec_fields_hostile_swapped_deleted(rendered: Path, data: bytes, as_json: tuple[bool, bool, bool]) -> None:
    run_case("spec-tree", lambda: _spec_case(data, rendered, as_json))


@_settings(120)
@given(data=mutated_text(SEED_TEXT), as_json=st.tuples(st.booleans(), st.booleans(), st.booleans()))
def test_spec_text_hostile_yaml(rendered: Path, data: bytes, as_json: tuple[bool, bool, bool]) -> None:
    run_case("spec-text", lambda: _spec_case(data, rendered, as_json))


@_settings(60)
@given(data=mutated_bytes(SEED_TEXT.encode("utf-8")), as_json=st.tuples(st.booleans(), st.booleans(), st.booleans()))
def test_spec_bytes_broken_encoding(rendered: Path, data: bytes, as_json: tuple[bool, bool, bool]) -> None:
    run_case("spec-bytes", lambda: _spec_case(data, rendered, as_json))


# --- import cases -------------------------------------------------------------------------------------


class ParamFiles(dict[str, str]):
    """name -> text of the parameter files; a short repr, since hypothesis prints a failing case's arguments."""

    def __repr__(self) -> str:
        return f"<{len(self)} parameter files: {', '.join(self)}>"


@pytest.fixture(scope="module")
def param_files() -> ParamFiles:
    """The stock 2.6.10 configs (../shared, read in place) and the import fixtures."""
    from tests.helpers import shared_path

    shared_path(str(STOCK_CONFIG.relative_to(SHARED)))
    files = sorted(STOCK_CONFIG.glob("*.yaml")) + sorted(IMPORT_FIXTURES.glob("*.yaml"))
    return ParamFiles({p.name: p.read_text(encoding="utf-8") for p in files})


NODES = ["/slam_toolbox", "/robot1/slam_toolbox", "", "/", "slam_toolbox", "/a//b", "/1a", "/slam_toolbox\n", "/**"]
VARS = ["namespace=robot1", "namespace=", "=x", "x", "namespace=a\nb: c", "namespace=$(var namespace)", "ns=\r"]
import_options: st.SearchStrategy[list[str]] = st.one_of(
    st.just([]),
    st.sampled_from(NODES).map(lambda n: ["--node", n]),
    st.lists(st.sampled_from(VARS), min_size=1, max_size=2).map(lambda vs: [a for v in vs for a in ("--var", v)]),
)


def _import_case(data: bytes, options: list[str]) -> list[tuple[str, int]]:
    """import and import --json; the rules, their agreement, and that the fragment validates."""
    from mapkeeper.schema import parse_spec

    with tempfile.TemporaryDirectory(prefix="mk-fuzz-import-") as tmp:
        folder = Path(tmp)
        os.chdir(folder)
        src = folder / "slam.yaml"
        src.write_bytes(data)
        before = _snapshot(folder)
        code, out, _ = _check_run("import", ["import", str(src), *options], src)
        code_j, out_j, _ = _check_run("import", ["import", "--json", str(src), *options], src)
        assert _snapshot(folder) == before, "import wrote"
        assert code == code_j and code in (0, 2), (code, code_j)
        if code == 0:
            fragment = yaml.safe_load(out)
            assert fragment == _strict_json(out_j)["fragment"]
            spec = yaml.safe_dump(merged_spec(fragment), sort_keys=False)
            parse_spec(spec, Path("merged.yaml"))  # a SpecError here: import printed a fragment that is refused
    return [("import", code)]


@st.composite
def param_tree(draw: st.DrawFn, texts: dict[str, str]) -> bytes:
    name = draw(st.sampled_from(sorted(texts)))
    return draw(mutated_tree(yaml.safe_load(texts[name])))


@st.composite
def param_text(draw: st.DrawFn, texts: dict[str, str]) -> bytes:
    return draw(mutated_text(texts[draw(st.sampled_from(sorted(texts)))]))


@st.composite
def param_bytes(draw: st.DrawFn, texts: dict[str, str]) -> bytes:
    return draw(mutated_bytes(texts[draw(st.sampled_from(sorted(texts)))].encode("utf-8")))


@_settings(100)
@given(data=st.data(), options=import_options)
def test_import_parameters_hostile_swapped_deleted(
    param_files: ParamFiles, data: st.DataObject, options: list[str]
) -> None:
    src = data.draw(param_tree(param_files))
    run_case("import-tree", lambda: _import_case(src, options))


@_settings(100)
@given(data=st.data(), options=import_options)
def test_import_text_hostile_yaml(param_files: ParamFiles, data: st.DataObject, options: list[str]) -> None:
    src = data.draw(param_text(param_files))
    run_case("import-text", lambda: _import_case(src, options))


@_settings(50)
@given(data=st.data(), options=import_options)
def test_import_bytes_broken_encoding(param_files: ParamFiles, data: st.DataObject, options: list[str]) -> None:
    src = data.draw(param_bytes(param_files))
    run_case("import-bytes", lambda: _import_case(src, options))
