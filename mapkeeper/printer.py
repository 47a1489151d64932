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
from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    import rich.console

__all__ = ["Progress", "emit_json", "error", "info", "json_documents", "line", "progress", "table", "warn"]


def line(text: str = "") -> None:
    """Print one line of human output on stdout."""
    sys.stdout.write(text + "\n")


def info(text: str) -> None:
    """Print a line for the person at the terminal on stderr (a prompt, a step), not on stdout.

    What a ``--json`` command has to tell the person running it while it runs (the mapper's "drive
    the room") belongs here: stdout is the program's, and it is not a warning either.
    """
    sys.stderr.write(text + "\n")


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


_json_documents = 0


def emit_json(doc: object) -> None:
    """Print ``doc`` as the single JSON document of a ``--json`` command.

    Commands call :func:`mapkeeper.commands._common.emit_json`, which lands here; the count lets the
    CLI's error boundary know whether a document is out already (a check may print its findings and
    then fail with exit 1), so that stdout never carries two.
    """
    global _json_documents  # noqa: PLW0603 - one process runs one command; main() resets it
    sys.stdout.write(json.dumps(doc, indent=2, sort_keys=True, default=_default) + "\n")
    _json_documents += 1


def json_documents(*, reset: bool = False) -> int:
    """How many JSON documents this command printed so far (``reset``: start counting again)."""
    global _json_documents  # noqa: PLW0603
    count = _json_documents
    if reset:
        _json_documents = 0
    return count


def table(
    title: str | None, columns: Sequence[str], rows: Sequence[Sequence[object]], *, keep: Sequence[str] = ()
) -> None:
    """Print a table in which nothing is ever cut.

    Drawn with rich when every column fits with its longest word whole (the width is the terminal's
    or $COLUMNS; a file or a pipe has no limit): the ``keep`` columns (values a user copies into the
    next command, such as a stamp) never wrap, the others wrap between words. When it does not fit,
    each row becomes a record: its ``keep`` values (else its first) as a heading, then the other
    cells as ``column: value`` pairs on indented lines.
    """
    from rich.table import Table

    Console = _console_class()
    cells = [["" if v is None else str(v) for v in r] for r in rows]
    width = _width()
    t = Table(title=title, show_lines=False)
    for c in columns:
        t.add_column(c, no_wrap=c in keep, overflow="fold")
    for r in cells:
        t.add_row(*r)
    if Console(width=_UNLIMITED).measure(t).minimum <= width:
        Console(soft_wrap=True, width=width).print(t)
        return
    if title:
        line(title)
    heads = [i for i, c in enumerate(columns) if c in keep] or [0]
    for r in cells:
        line(" ".join(r[i] for i in heads))
        pairs = [f"{c}: {v}" for i, (c, v) in enumerate(zip(columns, r, strict=True)) if i not in heads and v]
        current = ""
        for pair in pairs:  # a pair is never split; one longer than the width gets a line of its own
            if current and 4 + len(current) + 2 + len(pair) > width:
                line("    " + current)
                current = ""
            current = f"{current}  {pair}" if current else pair
        if current:
            line("    " + current)


_UNLIMITED = 100_000


def _width() -> int:
    """Columns to fit: $COLUMNS or the terminal's; unlimited for a file or a pipe without $COLUMNS."""
    import os
    import shutil

    if not os.environ.get("COLUMNS") and not sys.stdout.isatty():
        return _UNLIMITED
    return shutil.get_terminal_size().columns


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
    Console = _console_class()
    from rich.progress import Progress as RichProgress

    with RichProgress(console=Console(stderr=True), transient=True) as prog:
        task = prog.add_task(description, total=total)
        yield _RichProgress(prog, task)


def _console_class() -> type[rich.console.Console]:
    """rich's Console, except that a closed stdout reaches the CLI's one boundary (mapkeeper/cli.py, exit 141)
    as BrokenPipeError instead of rich's own ``SystemExit(1)`` (rich.console.Console.on_broken_pipe)."""
    from rich.console import Console

    class _Console(Console):
        def on_broken_pipe(self) -> None:
            raise BrokenPipeError

    return _Console
