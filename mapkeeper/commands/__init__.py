"""Command groups of the CLI. Each module exposes ``register(subparsers)``.

Registration imports nothing heavy; handlers import what they need when run. A run builds only
the parser of the group it invokes (``COMMANDS`` maps each top-level command to its group), since
importing and building every group costs `mapkeeper validate` a tenth of its start-up; help and
unknown commands build them all. A test keeps ``COMMANDS`` equal to what the groups register.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["COMMANDS", "GROUP_MODULES", "Register", "registrars"]

Register = Callable[["argparse._SubParsersAction[Any]"], None]

GROUP_MODULES = ("spec", "map", "keepout", "maps", "bag", "robot")
"""Group modules in help order."""

COMMANDS: dict[str, str] = {
    "validate": "spec",
    "render": "spec",
    "diff": "spec",
    "import": "spec",
    "schema": "spec",
    "map": "map",
    "keepout": "keepout",
    "maps": "maps",
    "bag": "bag",
    "supervise": "robot",
    "mapper": "robot",
}
"""Top-level command -> the group module that registers it."""


def _register_of(module: str) -> Register:
    mod = importlib.import_module(f"mapkeeper.commands.{module}")
    register: Register = mod.register
    return register


def registrars(command: str | None = None) -> list[Register]:
    """The register functions to run: the invoked command's group alone when known, else every group."""
    if command in COMMANDS:
        return [_register_of(COMMANDS[command])]
    return [_register_of(m) for m in GROUP_MODULES]
