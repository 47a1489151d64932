"""`mapkeeper bag ...`: recorded-drive checks and map export."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register this group's commands (none yet)."""
