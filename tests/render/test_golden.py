"""Golden cases as data: tests/render/cases/<generator>/<case>/case.yaml, one case per folder.

Each case patches the seed spec and names its outcome for that generator:
- ``change``: the generator's files differ from the seed's by exactly ``expected.diff``;
- ``noop``: the generator's files are byte-identical to the seed's (apart from the spec hash in headers);
- ``error``: the spec is refused with a message containing ``error``.
``UPDATE_GOLDEN=1 pytest tests/render/test_golden.py`` rewrites the expected.diff files (review them!).
"""

from __future__ import annotations

import difflib
import os
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from mapkeeper.errors import SpecError
from mapkeeper.render import GENERATORS, context, render_generator
from mapkeeper.schema import parse_spec
from tests.schema.patching import patched_spec_text

CASES = Path(__file__).with_name("cases")
_HASH = re.compile(r"\(sha256 [0-9a-f]{12}\)")


def _cases() -> list[Path]:
    return sorted(p.parent for p in CASES.glob("*/*/case.yaml"))


def _render(patch: dict[str, Any], generator: str) -> dict[str, str]:
    loaded = parse_spec(patched_spec_text(patch), Path("robot.yaml"))
    files = render_generator(generator, context(loaded))
    return {p: _HASH.sub("(sha256 <spec>)", t) for p, t in files.items()}


def _diff(before: dict[str, str], after: dict[str, str]) -> str:
    out: list[str] = []
    for rel in sorted(set(before) | set(after)):
        a = before.get(rel, "").splitlines(keepends=True)
        b = after.get(rel, "").splitlines(keepends=True)
        out.extend(difflib.unified_diff(a, b, fromfile=f"seed/{rel}", tofile=f"case/{rel}"))
    return "".join(out)


def test_every_generator_has_change_noop_and_error_cases() -> None:
    outcomes: dict[str, set[str]] = {g: set() for g in GENERATORS}
    for case in _cases():
        outcomes[case.parent.name].add(yaml.safe_load((case / "case.yaml").read_text())["outcome"])
    assert outcomes == {g: {"change", "noop", "error"} for g in GENERATORS}


@pytest.mark.parametrize("case", _cases(), ids=lambda p: f"{p.parent.name}/{p.name}")
def test_golden_case(case: Path) -> None:
    data = yaml.safe_load((case / "case.yaml").read_text(encoding="utf-8"))
    generator = case.parent.name
    assert generator in GENERATORS, f"{case}: no generator named {generator}"
    assert set(data) <= {"description", "patch", "outcome", "error"}, case
    patch = data.get("patch") or {}
    outcome = data["outcome"]
    if outcome == "error":
        with pytest.raises(SpecError) as exc:
            _render(patch, generator)
        assert data["error"] in str(exc.value)
        return
    diff = _diff(_render({}, generator), _render(patch, generator))
    expected_file = case / "expected.diff"
    if outcome == "noop":
        assert diff == "", f"{case}: expected no change, got\n{diff}"
        assert not expected_file.exists()
        return
    assert outcome == "change", case
    if os.environ.get("UPDATE_GOLDEN"):
        expected_file.write_text(diff, encoding="utf-8")
    assert diff, f"{case}: the patch changed nothing"
    assert diff == expected_file.read_text(encoding="utf-8")
