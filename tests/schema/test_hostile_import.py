"""`mapkeeper import` of hostile parameter files (issue 14.10): exit 2, `error:` naming file and line.

The spec loader's cases (tests/schema/test_hostile_yaml.py) read as rcl reads them: tags are no
types to rcl (the scalar's text is typed by get_value, parse.c 74-207), `<<` is a key like any other,
a key is a name whatever YAML would make of it. Each is what a node would refuse, so the import is
refused with the parameter's line; never a traceback, nothing on stdout but the --json document.
Also the findings of tests/fuzz/test_fuzz_spec.py: raw control characters from the file reached
the terminal, and a quoted number was said to be "out of range". (14.9, a FIFO: test_hostile_yaml.py.)
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.helpers import run_cli

_RAW_CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u2028\u2029]")


def _params(tmp_path: Path, body: str) -> Path:
    src = tmp_path / "slam.yaml"
    src.write_text("slam_toolbox:\n  ros__parameters:\n    base_frame: base_link\n" + body, encoding="utf-8")
    return src


def _refused(src: Path, line: int | None, *needles: str) -> None:
    """Exit 2 with one `error:` line (and its problem lines) naming ``src``:``line``, as text and as --json."""
    r = run_cli("import", src, timeout=30)
    assert r.code == 2, (r.code, r.out, r.err)
    assert r.out == "" and "Traceback" not in r.err
    assert not _RAW_CONTROL.search(r.err), r.err
    lines = [x for x in r.err.splitlines() if not x.startswith("warning: ")]
    assert lines[0].startswith(f"error: {src}") and all(x.startswith(f"  {src}:") for x in lines[1:]), r.err
    where = f"{src}:{line}:" if line is not None else f"{src}:"
    [hit] = [x for x in lines if where in x and all(n in x for n in needles)]
    assert hit, r.err
    j = run_cli("import", src, "--json", timeout=30)
    assert j.code == 2
    doc = json.loads(j.out)
    assert doc["ok"] is False and any(needles[-1] in f"{e['field']}: {e['message']}" for e in doc["errors"]), doc


@pytest.mark.parametrize(
    ("body", "line", "needles"),
    [
        # non-text keys are names to rcl; slam_toolbox declares none of them
        ("    1: 0.5\n", 4, ("1: slam_toolbox 2.6.10 has no parameter '1'",)),
        ("    true: 0.5\n", 4, ("has no parameter 'true'",)),
        ("    ? [a, b]\n    : 0.5\n", 4, ("Sequences cannot be key",)),
        # a merge key is the parameter namespace '<<' to rcl
        ("    <<: {resolution: 0.1}\n", 4, ("has no parameter '<<.resolution'",)),
        # tags: rcl types the text, the tag is not read
        ("    resolution: !!float abc\n", 4, ("resolution: declared as double, but rcl reads a string 'abc'",)),
        ("    resolution: !!timestamp x\n", 4, ("resolution: declared as double, but rcl reads a string 'x'",)),
        ("    resolution: !evil 0.1\n", None, ()),  # rcl reads 0.1: a valid file, see below
        # integers past Python's 4300-digit int() limit, and a 400-digit override value
        (f"    throttle_scans: {'9' * 5000}\n", 4, ("throttle_scans: declared as integer", "out of range")),
        (f"    resolution: {'4' * 400}\n", 4, ("resolution: declared as double", "out of range")),
        # a quoted number is a string to rcl: say so, not "out of range"
        ('    resolution: "0.05"\n', 4, ("rcl reads a string '0.05'", "it is quoted")),
        # control characters from the file: in a name, in a value, raw in the text
        ('    "max\\rlaser": 8.0\n', 4, ("'max\\rlaser': slam_toolbox 2.6.10 has no parameter",)),
        ('    "\\x1b[31m": 1\n', 4, ("'\\x1b[31m': slam_toolbox 2.6.10 has no parameter",)),
        ('    map_name: "/map\\rUser=root"\n', 4, ("map_name", "contains the control character '\\r'")),
        ("    map_name: /m\x00ap\n", 4, ("not valid YAML: control characters are not allowed: U+0000 at column 17",)),
    ],
)
def test_hostile_parameter_files_are_refused_with_file_and_line(
    body: str, line: int | None, needles: tuple[str, ...], tmp_path: Path
) -> None:
    src = _params(tmp_path, body)
    if not needles:  # what rcl accepts imports
        r = run_cli("import", src)
        assert r.code == 0 and "resolution:\n      value: 0.1" in r.out, r.err
        return
    _refused(src, line, *needles)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["slam.yaml"]  # nothing written
