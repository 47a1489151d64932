"""The user-facing error types of mapkeeper.

Every error a user can cause (a bad spec, a bad map, a refused restore) is a
:class:`MapkeeperError`. The CLI catches this one type once, prints its message
(one or two lines naming the file, the field and the reason) and exits with
:attr:`MapkeeperError.exit_code`; with ``--json`` it prints the error's
:meth:`~MapkeeperError.items` as the command's one JSON document. Anything else is
a bug and keeps its traceback.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "BagError",
    "CheckFailed",
    "ErrorItem",
    "MapFileError",
    "MapkeeperError",
    "RenderError",
    "SlamError",
    "SpecError",
    "StoreError",
    "StoreLocked",
    "UsageError",
]


@dataclass(frozen=True)
class ErrorItem:
    """One located problem: an entry of ``errors`` in a ``--json`` error document (None where unknown)."""

    message: str
    file: str | None = None
    line: int | None = None
    field: str | None = None

    def format(self) -> str:
        """``file:line: field: message`` with the parts that are known."""
        where = "" if self.file is None else f"{self.file}:{self.line}: " if self.line is not None else f"{self.file}: "
        return where + (f"{self.field}: {self.message}" if self.field else self.message)

    def to_json(self) -> dict[str, object]:
        """The stable keys ``file``, ``line``, ``field``, ``message``."""
        return {"file": self.file, "line": self.line, "field": self.field, "message": self.message}


class MapkeeperError(Exception):
    """Base of every error meant for the user; exit code 2 (bad input) unless a subclass says otherwise."""

    exit_code: int = 2

    def __init__(
        self, message: str, *, path: Path | str | None = None, line: int | None = None, field: str | None = None
    ) -> None:
        self.message = message
        self.path = Path(path) if path is not None else None
        self.line = line
        self.field = field
        super().__init__(self.where() + (f"{field}: {message}" if field else message))

    def where(self) -> str:
        """Return the ``file:line: `` prefix, or an empty string when no file is involved."""
        if self.path is None:
            return ""
        return f"{self.path}:{self.line}: " if self.line is not None else f"{self.path}: "

    def items(self) -> list[ErrorItem]:
        """The located problems this error stands for (one, unless a subclass carries several)."""
        file = str(self.path) if self.path is not None else None
        return [ErrorItem(self.message, file, self.line, self.field)]


class UsageError(MapkeeperError):
    """The command line itself is wrong (missing --spec, conflicting options)."""


class SpecError(MapkeeperError):
    """A robot spec failed to load or validate; may carry several located problems."""

    def __init__(
        self,
        message: str,
        *,
        path: Path | str | None = None,
        line: int | None = None,
        field: str | None = None,
        problems: Sequence[ErrorItem] = (),
    ) -> None:
        self.problems = list(problems)
        super().__init__(message, path=path, line=line, field=field)

    def items(self) -> list[ErrorItem]:
        """Every problem of the spec, each with its file, line and field."""
        return self.problems or super().items()


class RenderError(MapkeeperError):
    """A template failed to render (names the template file and line)."""


class MapFileError(MapkeeperError):
    """A map YAML or image is missing, malformed or rejected the way Nav2 would reject it."""


class StoreError(MapkeeperError):
    """The map store refused an operation or found it unsafe (the kept map stays untouched)."""


class StoreLocked(StoreError):
    """Another writer (supervisor, CLI, playbook) holds the store lock."""


class SlamError(MapkeeperError):
    """A slam_toolbox call failed or answered in a way that must not be trusted."""


class BagError(MapkeeperError):
    """A recorded bag cannot be read (not a bag, missing files, unknown message types)."""


class CheckFailed(MapkeeperError):
    """A check ran and found a problem (drift, failed bag check, corrupt store): exit code 1."""

    exit_code = 1
