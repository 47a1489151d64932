"""Options and helpers shared by the command groups."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from mapkeeper.errors import UsageError

__all__ = ["add_json", "add_spec_option", "spec_path"]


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


def add_json(p: argparse.ArgumentParser) -> None:
    """Add ``--json``: print one JSON document on stdout and nothing else there."""
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
