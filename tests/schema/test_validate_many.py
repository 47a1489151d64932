"""`mapkeeper validate specs/*.yaml`: a fleet's specs in one process, one line each (issue 13.15)."""

from __future__ import annotations

import json
from pathlib import Path

from tests.helpers import run_cli
from tests.schema.patching import SEED_SPEC


def _fleet(tmp_path: Path) -> list[Path]:
    seed = SEED_SPEC.read_text(encoding="utf-8")
    good_a = tmp_path / "a.yaml"
    good_a.write_text(seed.replace("name: rosorin", "name: robot_a"), encoding="utf-8")
    bad = tmp_path / "b.yaml"
    bad.write_text(
        seed.replace("  range_max: 7.94", "  range_max: !!float abc").replace("history: 10", "history: true")
    )
    good_c = tmp_path / "c.yaml"
    good_c.write_text(seed.replace("name: rosorin", "name: robot_c"), encoding="utf-8")
    return [good_a, bad, tmp_path / "missing.yaml", good_c]


def test_one_line_per_spec_and_exit_2_when_any_is_invalid(tmp_path: Path) -> None:
    a, b, missing, c = _fleet(tmp_path)
    r = run_cli("validate", a, b, missing, c)
    assert r.code == 2
    lines = r.out.splitlines()
    assert len(lines) == 4
    assert lines[0].startswith(f"{a}: robot robot_a is valid (spec ")
    assert lines[1] == f"{b}: invalid (1 problem)"
    assert lines[2] == f"{missing}: invalid (1 problem)"
    assert lines[3].startswith(f"{c}: robot robot_c is valid (spec ")
    b_line = next(i for i, line in enumerate(b.read_text().splitlines(), 1) if line.startswith("  range_max: !!float"))
    assert f"error: {b}:{b_line}: lidar.range_max: 'abc' is not a number" in r.err
    assert f"error: {missing}: no such spec file" in r.err
    assert "Traceback" not in r.err


def test_all_valid_is_exit_0(tmp_path: Path) -> None:
    a, _, _, c = _fleet(tmp_path)
    r = run_cli("validate", a, c, SEED_SPEC)
    assert (r.code, r.err) == (0, "")
    assert len(r.out.splitlines()) == 3


def test_json_is_one_document_with_every_spec_and_its_errors(tmp_path: Path) -> None:
    a, b, missing, c = _fleet(tmp_path)
    r = run_cli("validate", "--json", a, b, missing, c)
    assert r.code == 2
    doc = json.loads(r.out)
    assert doc["ok"] is False
    assert [s["spec"] for s in doc["specs"]] == [str(a), str(b), str(missing), str(c)]
    assert [s["ok"] for s in doc["specs"]] == [True, False, False, True]
    assert doc["specs"][0]["robot"] == "robot_a" and doc["specs"][0]["errors"] == []
    b_line = next(i for i, line in enumerate(b.read_text().splitlines(), 1) if line.startswith("  range_max: !!float"))
    assert doc["specs"][1]["errors"] == [
        {"file": str(b), "line": b_line, "field": "lidar.range_max", "message": "'abc' is not a number"}
    ]
    assert doc["specs"][2]["errors"] == [
        {"file": str(missing), "line": None, "field": None, "message": "no such spec file"}
    ]
    assert doc["errors"] == doc["specs"][1]["errors"] + doc["specs"][2]["errors"]
    # stderr carries the same problems as lines, as the CLI's error boundary does for one failing command
    assert r.err.splitlines() == [
        f"error: {b}:{b_line}: lidar.range_max: 'abc' is not a number",
        f"error: {missing}: no such spec file",
    ]
