"""Options and helpers shared by the command groups.

``--json`` has one way in and one way out: :func:`add_json` adds the option, :func:`emit_json` prints
a command's document and :func:`emit_errors` the error document the CLI's error boundary prints
when a ``--json`` command fails (``{"ok": false, "errors": [{file, line, field, message}]}``, exit
code unchanged). A command module never prints JSON itself, so stdout carries one document.
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from mapkeeper import printer
from mapkeeper.errors import ErrorItem, UsageError

__all__ = ["add_json", "add_spec_option", "allow_negative_numbers", "emit_errors", "emit_json", "spec_path"]


def add_spec_option(p: argparse.ArgumentParser, *, required: bool = True) -> None:
    """Add ``--spec PATH`` (default: $MAPKEEPER_SPEC)."""
    p.add_argument(
        "--spec",
        type=Path,
        default=None,
        help="robot spec (default: $MAPKEEPER_SPEC)" + ("" if required else "; optional"),
    )
    p.set_defaults(_spec_required=required)


def spec_path(args: argparse.Namespace) -> Path | None:
    """The spec path from --spec or $MAPKEEPER_SPEC; a UsageError when required and absent."""
    path: Path | None = args.spec
    if path is None and os.environ.get("MAPKEEPER_SPEC"):
        path = Path(os.environ["MAPKEEPER_SPEC"])
    if path is None and getattr(args, "_spec_required", True):
        raise UsageError("no robot spec: pass --spec PATH or set MAPKEEPER_SPEC")
    return path


_NEGATIVE_NUMBER = re.compile(r"^-(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?|inf|infinity|nan)$", re.IGNORECASE)


def allow_negative_numbers(p: argparse.ArgumentParser) -> None:
    """Read a word like ``-1e3``, ``-1.`` or ``-inf`` as a value (``--from -inf 0``, ``--pose -2 0 -1.5e0``).

    argparse takes a word that starts with ``-`` for an option unless its own pattern calls it a
    negative number, which knows only ``-1`` and ``-.5`` (argparse.py, ``_negative_number_matcher``,
    Python 3.10-3.13); any other number ended in a usage error, "expected 2 arguments". No option of
    mapkeeper looks like a number, so widening the pattern changes nothing else (argparse.py
    ``_parse_optional``: a word it matches is a positional value while no option looks like one).
    """
    p._negative_number_matcher = _NEGATIVE_NUMBER


def add_json(p: argparse.ArgumentParser, help_: str = "print one JSON document on stdout") -> None:
    """Add ``--json``: print one JSON document on stdout and nothing else there (errors too)."""
    p.add_argument("--json", action="store_true", help=help_)


def emit_json(doc: Mapping[str, object]) -> None:
    """Print a ``--json`` command's one document on stdout."""
    printer.emit_json(doc)


def emit_errors(items: Sequence[ErrorItem]) -> None:
    """Print the error document of a failed ``--json`` command, unless it printed its document already."""
    if printer.json_documents() == 0:
        printer.emit_json({"ok": False, "errors": [i.to_json() for i in items]})
