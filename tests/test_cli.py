"""The CLI frame: version, usage errors, a group without its verb."""

from __future__ import annotations

from tests.helpers import run_cli


def test_version() -> None:
    r = run_cli("--version")
    assert r.code == 0
    assert r.out.startswith("mapkeeper ")


def test_unknown_command_is_usage_error() -> None:
    r = run_cli("frobnicate")
    assert r.code == 2
    assert "invalid choice" in r.err


def test_no_command_is_usage_error() -> None:
    r = run_cli()
    assert r.code == 2
