"""The CLI frame: version, usage errors, a group without its verb."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import run_cli, run_cli_into_closed_pipe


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


def test_the_command_table_matches_what_the_groups_register() -> None:
    """cli.py builds only the invoked group's parser; the table it uses must name every command."""
    import argparse

    from mapkeeper.commands import COMMANDS, GROUP_MODULES, registrars

    seen: dict[str, str] = {}
    for module, register in zip(GROUP_MODULES, registrars(), strict=True):
        sub = argparse.ArgumentParser().add_subparsers()
        register(sub)
        seen.update(dict.fromkeys(sub.choices, module))
    assert seen == COMMANDS


def test_help_lists_every_group() -> None:
    r = run_cli("--help")
    assert r.code == 0
    for command in ("validate", "render", "map", "keepout", "maps", "bag", "supervise", "mapper"):
        assert command in r.out


def _json_commands() -> list[tuple[str, ...]]:
    """Every command that takes --json, found in the parsers the groups register (new ones included)."""
    import argparse

    from mapkeeper.cli import build_parser

    found: list[tuple[str, ...]] = []

    def walk(parser: argparse.ArgumentParser, path: tuple[str, ...]) -> None:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        for action in subs:
            for name, child in action.choices.items():
                walk(child, (*path, name))
        if not subs and any("--json" in a.option_strings for a in parser._actions):
            found.append(path)

    walk(build_parser(), ())
    return found


def _bad_invocation(command: tuple[str, ...], tmp: Path) -> list[str]:
    """The command with --json and bad input: every path it reads is a file of broken YAML."""
    import argparse

    from mapkeeper.cli import build_parser

    bad = tmp / "broken.yaml"
    bad.write_text("robot: {name: [unclosed\n", encoding="utf-8")
    parser = build_parser(command[0])
    for name in command:
        [sub] = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        parser = sub.choices[name]
    argv = [*command, "--json"]
    for a in parser._actions:
        if a.option_strings and not a.required and a.dest != "spec":
            continue
        if isinstance(a, argparse._HelpAction):
            continue
        value = str(tmp / "out" / "x") if a.dest in {"out", "output"} else str(bad)
        count = a.nargs if isinstance(a.nargs, int) else 1
        argv += ([a.option_strings[0]] if a.option_strings else []) + [value] * count
    return argv


def test_every_json_command_is_found() -> None:
    """The scan below covers the commands the issue names (and would cover new ones)."""
    found = set(_json_commands())
    for named in [("validate",), ("diff",), ("maps", "restore"), ("bag", "check"), ("keepout", "make"), ("mapper",)]:
        assert named in found
    assert len(found) >= 17


@pytest.mark.parametrize("command", _json_commands(), ids=" ".join)
def test_json_errors_are_one_json_document(command: tuple[str, ...], tmp_path: Path) -> None:
    """Issue 13.5: with --json, bad input printed nothing on stdout; now one document, exit code still 2."""
    argv = _bad_invocation(command, tmp_path)
    r = run_cli(*argv)
    assert r.code == 2, (argv, r.out, r.err)
    doc = json.loads(r.out)  # exactly one document: json.loads refuses trailing data
    assert doc["ok"] is False
    assert doc["errors"], r.err
    for e in doc["errors"]:
        assert set(e) == {"file", "line", "field", "message"}
        assert isinstance(e["message"], str) and e["message"]
    assert r.err.startswith("error: ") or "\nerror: " in r.err, "the human line stays on stderr"
    assert "Traceback" not in r.err


def test_json_errors_of_an_invalid_spec_name_each_field_and_line(tmp_path: Path, rosorin_spec: Path) -> None:
    text = rosorin_spec.read_text(encoding="utf-8")
    text = text.replace("  range_max: 7.94", "  range_max: far").replace("  odom: odom\n", "  odom: odom\n  bsae: x\n")
    spec = tmp_path / "robot.yaml"
    spec.write_text(text, encoding="utf-8")
    r = run_cli("validate", spec, "--json")
    assert r.code == 2
    errors = json.loads(r.out)["errors"]
    lines = text.splitlines()
    by_field = {e["field"]: e for e in errors}
    assert set(by_field) == {"lidar.range_max", "frames.bsae"}, errors
    for field, needle in (("lidar.range_max", "range_max: far"), ("frames.bsae", "bsae: x")):
        e = by_field[field]
        assert e["file"] == str(spec) and needle in lines[e["line"] - 1]
    assert "unknown key" in by_field["frames.bsae"]["message"]


def test_a_usage_error_with_json_is_a_json_document_too() -> None:
    r = run_cli("validate", "--json")  # the spec argument is missing
    assert r.code == 2
    [e] = json.loads(r.out)["errors"]
    assert "the following arguments are required: spec" in e["message"] and e["file"] is None


def test_a_check_that_printed_its_document_prints_no_second_one(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A check prints its findings, then fails with exit 1 (as `keepout check --json` does): one document."""
    import argparse
    from typing import Any

    from mapkeeper import cli
    from mapkeeper.commands._common import add_json, emit_json
    from mapkeeper.errors import CheckFailed

    def handler(args: argparse.Namespace) -> int:
        emit_json({"ok": False, "problems": ["the mask is 2 cells off"]})
        raise CheckFailed("1 mismatch between the mask and the map")

    def register(sub: argparse._SubParsersAction[Any]) -> None:
        p = sub.add_parser("probe")
        add_json(p)
        p.set_defaults(handler=handler)

    monkeypatch.setattr(cli, "registrars", lambda command=None: [register])
    assert cli.main(["probe", "--json"]) == 1
    out, err = capsys.readouterr()
    assert json.loads(out) == {"ok": False, "problems": ["the mask is 2 cells off"]}
    assert err == "error: 1 mismatch between the mask and the map\n"
    assert cli.main(["probe"]) == 1, "without --json: the same exit code"


@pytest.mark.parametrize(
    "args",
    [
        ("map", "info", "maps/example_room.yaml"),
        ("render", "specs/rosorin.yaml", "--out", "{tmp}"),
        ("map", "info", "--json"),
    ],
)
def test_a_reader_that_went_away_ends_the_command_quietly(args: tuple[str, ...], tmp_path: Path) -> None:
    """Issue 13.7: `| head -1` gave a BrokenPipeError traceback about one run in three."""
    r = run_cli_into_closed_pipe(*(a.format(tmp=tmp_path) for a in args))
    assert r.code == 141, r.err  # as a command killed by SIGPIPE
    assert "Traceback" not in r.err and "BrokenPipe" not in r.err and "Exception ignored" not in r.err


def test_json_is_printed_only_through_the_helper() -> None:
    """Issue 12.7: every --json document goes through commands/_common.emit_json (errors: emit_errors)."""
    import re

    from tests.helpers import REPO

    direct = [
        f"{p.relative_to(REPO)}:{n}"
        for p in sorted((REPO / "mapkeeper").rglob("*.py"))
        if p.name not in {"_common.py", "printer.py"}
        for n, text in enumerate(p.read_text(encoding="utf-8").splitlines(), 1)
        if re.search(r"printer\.emit_json\(|json\.dumps?\(.*sys\.stdout|print\(json\.", text)
    ]
    assert direct == [], "print JSON through mapkeeper.commands._common.emit_json"
