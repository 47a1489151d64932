"""The command line: parse, call, print. Nothing here computes.

Commands are grouped as in DESIGN.md (`mapkeeper NOUN VERB`, plus top-level
verbs for the spec). Each group lives in :mod:`mapkeeper.commands` and only
registers its parser here; handlers import their heavy modules lazily so that
`mapkeeper validate` and `render` start fast. One user-facing error type
(:class:`~mapkeeper.errors.MapkeeperError`) is caught once, printed as one or two
lines, and turned into its exit code.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from mapkeeper import __version__
from mapkeeper.commands import registrars
from mapkeeper.errors import MapkeeperError

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """argparse with exit code 2 and a one-line message for usage errors (its default too, made explicit)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.print_usage(sys.stderr)
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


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


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; return its exit code (0 done, 1 check found a problem, 2 bad input)."""
    args_list = list(argv if argv is not None else sys.argv[1:])
    first = args_list[0] if args_list and not args_list[0].startswith("-") else None
    parser = build_parser(first)
    args = parser.parse_args(args_list)
    handler = getattr(args, "handler", None)
    if handler is None:  # a group given without its verb: show that group's usage, exit 2
        group = getattr(args, "group_parser", None)
        (group if isinstance(group, argparse.ArgumentParser) else parser).print_help(sys.stderr)
        return 2
    try:
        code = handler(args)
        sys.stdout.flush()  # a reader that went away shows here, not as a traceback at exit
    except BrokenPipeError:
        if not _stdout_closed():
            raise
        return _quiet_exit_on_closed_stdout()
    except MapkeeperError as exc:
        sys.stderr.write(f"error: {exc}\n")
        if os.environ.get("MAPKEEPER_DEBUG"):
            raise
        return exc.exit_code
    except KeyboardInterrupt:
        return 130
    return int(code or 0)


# --- stdout closed by its reader (`mapkeeper bag check BAG | head -1`) -------------------------------
# Python's advice for SIGPIPE (library/signal.html, "Note on SIGPIPE"): catch BrokenPipeError, point
# stdout at devnull so the flush at interpreter exit cannot raise again, and exit 1 as Python does on
# EPIPE (rich's Console does the same when a table meets a closed pipe).


def _stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader is gone (POLLERR), so a BrokenPipeError was stdout's own."""
    import select

    try:
        poller = select.poll()
        poller.register(sys.stdout.fileno(), select.POLLOUT)
    except (AttributeError, OSError, ValueError):  # no poll (Windows) or no real stdout (captured)
        return False
    return any(events & select.POLLERR for _fd, events in poller.poll(0))


def _quiet_exit_on_closed_stdout() -> int:
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 1
