"""The command line: parse, call, print. Nothing here computes.

Commands are grouped as in DESIGN.md (`mapkeeper NOUN VERB`, plus top-level
verbs for the spec). Each group lives in :mod:`mapkeeper.commands` and only
registers its parser here; handlers import their heavy modules lazily so that
`mapkeeper validate` and `render` start fast.

:func:`main` is the CLI's one error boundary. A user-facing error
(:class:`~mapkeeper.errors.MapkeeperError`, usage errors included) is caught there
once, printed as one or two lines on stderr and turned into its exit code; when
``--json`` was given it is also the command's one JSON document on stdout
(``{"ok": false, "errors": [...]}``). A reader that goes away (``| head -1``)
ends the command quietly.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from mapkeeper import __version__, printer
from mapkeeper.commands import registrars
from mapkeeper.commands._common import emit_errors
from mapkeeper.errors import MapkeeperError, UsageError

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors reach the error boundary as a UsageError (exit 2, JSON with --json)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        raise UsageError(message)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """Build the parser: only ``command``'s group when it names one, else every group (help, errors)."""
    parser = _Parser(
        prog="mapkeeper",
        description="One typed spec per ROS 2 robot: render its slam_toolbox / Nav2 / systemd files, "
        "keep its map safe, check its recorded drives.",
    )
    parser.add_argument("--version", action="version", version=f"mapkeeper {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for register in registrars(command):
        register(sub)
    for choice in sub.choices.values():
        choice.set_defaults(group_parser=choice)
    return parser


def _wants_json(args_list: Sequence[str]) -> bool:
    """Whether --json was given: read from the words, since a usage error stops parsing half-way."""
    words = args_list[: args_list.index("--")] if "--" in args_list else args_list
    return "--json" in words


def _quiet_broken_pipe() -> int:
    """The reader of stdout went away (``| head -1``): stop without a traceback, as a SIGPIPE'd tool would."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())  # the interpreter's last flush must not fail again
    os.close(devnull)
    return 128 + 13  # 141, the shell's code for a command killed by SIGPIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; return its exit code (0 done, 1 check found a problem, 2 bad input)."""
    args_list = list(argv if argv is not None else sys.argv[1:])
    json_mode = _wants_json(args_list)
    printer.json_documents(reset=True)
    try:
        try:
            code = _run(args_list)
            sys.stdout.flush()
        except MapkeeperError as exc:
            sys.stderr.write(f"error: {exc}\n")
            if json_mode:
                emit_errors(exc.items())
            sys.stdout.flush()
            if os.environ.get("MAPKEEPER_DEBUG"):
                raise
            return exc.exit_code
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except KeyboardInterrupt:
        return 130
    return code


def _run(args_list: list[str]) -> int:
    first = args_list[0] if args_list and not args_list[0].startswith("-") else None
    parser = build_parser(first)
    args = parser.parse_args(args_list)
    handler = getattr(args, "handler", None)
    if handler is None:  # a group given without its verb: show that group's usage, exit 2
        group = getattr(args, "group_parser", None)
        (group if isinstance(group, argparse.ArgumentParser) else parser).print_help(sys.stderr)
        return 2
    return int(handler(args) or 0)
