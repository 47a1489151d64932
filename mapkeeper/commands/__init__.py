"""Command groups of the CLI. Each module exposes ``register(subparsers)``.

Registration imports nothing heavy; handlers import what they need when run.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from mapkeeper.commands import bag, keepout, map, maps, robot, spec

__all__ = ["GROUPS", "Register"]

Register = Callable[["argparse._SubParsersAction[Any]"], None]

GROUPS: list[Register] = [
    spec.register,
    map.register,
    keepout.register,
    maps.register,
    bag.register,
    robot.register,
]
