"""The one printer of human and machine output.

Human output (lines, tables, warnings, progress) goes through here so that
``--json`` commands can guarantee exactly one JSON document on stdout. rich is
imported only when a table or a progress bar is actually drawn, which keeps the
start-up of `mapkeeper validate` / `render` light.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, Protocol

__all__ = ["Progress", "emit_json", "error", "line", "progress", "table", "warn"]


def line(text: str = "") -> None:
    """Print one line of human output on stdout."""
    sys.stdout.write(text + "\n")


def warn(text: str) -> None:
    """Print a warning on stderr (never on stdout, which --json keeps clean)."""
    sys.stderr.write(f"warning: {text}\n")


def error(text: str) -> None:
    """Print an error on stderr."""
    sys.stderr.write(f"error: {text}\n")


def _default(obj: object) -> Any:
    if hasattr(obj, "model_dump"):
        return obj.model_dump(mode="json")
    if hasattr(obj, "__fspath__"):
        return str(obj)
    if hasattr(obj, "tolist"):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def emit_json(doc: object) -> None:
    """Print ``doc`` as the single JSON document of a ``--json`` command."""
    sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True, default=_default) + "\n")


def table(title: str | None, columns: Sequence[str], rows: Sequence[Sequence[object]]) -> None:
    """Print a table with rich (plain columns when stdout is not a terminal)."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title, show_lines=False)
    for c in columns:
        t.add_column(c)
    for r in rows:
        t.add_row(*("" if v is None else str(v) for v in r))
    Console(soft_wrap=True).print(t)


class Progress(Protocol):
    """What a long task reports to: advance by a number of units (bytes, messages)."""

    def advance(self, amount: float) -> None: ...


class _Silent:
    def advance(self, amount: float) -> None:
        pass


class _RichProgress:
    def __init__(self, prog: Any, task: Any) -> None:
        self._prog = prog
        self._task = task

    def advance(self, amount: float) -> None:
        self._prog.advance(self._task, amount)


@contextmanager
def progress(description: str, total: float | None, *, enabled: bool = True) -> Iterator[Progress]:
    """A progress bar on stderr for long work; silent when disabled or stderr is not a terminal."""
    if not enabled or not sys.stderr.isatty():
        yield _Silent()
        return
    from rich.console import Console
    from rich.progress import Progress as RichProgress

    with RichProgress(console=Console(stderr=True), transient=True) as prog:
        task = prog.add_task(description, total=total)
        yield _RichProgress(prog, task)
