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
