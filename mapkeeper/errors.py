"""The user-facing error types of mapkeeper.

Every error a user can cause (a bad spec, a bad map, a refused restore) is a
:class:`MapkeeperError`. The CLI catches this one type once, prints its message
(one or two lines naming the file, the field and the reason) and exits with
:attr:`MapkeeperError.exit_code`. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "BagError",
    "CheckFailed",
    "MapFileError",
    "MapkeeperError",
    "RenderError",
    "SlamError",
    "SpecError",
    "StoreError",
    "StoreLocked",
    "UsageError",
]


class MapkeeperError(Exception):
    """Base of every error meant for the user; exit code 2 (bad input) unless a subclass says otherwise."""

    exit_code: int = 2

    def __init__(self, message: str, *, path: Path | str | None = None, line: int | None = None) -> None:
        self.message = message
        self.path = Path(path) if path is not None else None
        self.line = line
        super().__init__(self.where() + message)

    def where(self) -> str:
        """Return the ``file:line: `` prefix, or an empty string when no file is involved."""
        if self.path is None:
            return ""
        return f"{self.path}:{self.line}: " if self.line is not None else f"{self.path}: "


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
        problems: list[str] | None = None,
    ) -> None:
        self.problems = problems or []
        super().__init__(message, path=path, line=line)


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
