"""robot.schema.json is generated from the models; the committed copy must not go stale."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mapkeeper.schema.jsonschema import SCHEMA_PATH, schema_text
from tests.helpers import run_cli


def test_committed_schema_is_up_to_date() -> None:
    assert SCHEMA_PATH.read_text(encoding="utf-8") == schema_text(), (
        "robot.schema.json is stale: run `mapkeeper schema`"
    )


def test_schema_describes_the_sections_and_forbids_unknown_keys() -> None:
    doc = json.loads(schema_text())
    assert doc["$schema"].startswith("https://json-schema.org/")
    assert set(doc["required"]) >= {"robot", "lidar", "frames", "slam", "maps", "keepout", "services"}
    assert doc["additionalProperties"] is False
    assert doc["$defs"]["Lidar"]["additionalProperties"] is False


def test_schema_command_writes_and_checks(tmp_path: Path) -> None:
    out = tmp_path / "robot.schema.json"
    r = run_cli("schema", "--out", out)
    assert r.code == 0, r.err
    assert out.read_text(encoding="utf-8") == schema_text()
    assert run_cli("schema", "--out", out, "--check").code == 0
    out.write_text("{}\n", encoding="utf-8")
    r = run_cli("schema", "--out", out, "--check")
    assert r.code == 1
    assert "stale" in r.err


def test_the_seed_spec_validates_against_the_schema_and_a_typo_does_not() -> None:
    jsonschema = pytest.importorskip("jsonschema")  # comes with ansible-lint in the dev tools
    import yaml

    from tests.helpers import REPO

    validator = jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text(encoding="utf-8")))
    data = yaml.safe_load((REPO / "specs" / "rosorin.yaml").read_text(encoding="utf-8"))
    assert list(validator.iter_errors(data)) == []
    data["lidar"]["modle"] = "typo"
    assert [e.validator for e in validator.iter_errors(data)] == ["additionalProperties"]
