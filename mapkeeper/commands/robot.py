"""Robot-side processes: `mapkeeper supervise`, `mapkeeper mapper`."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register this group's commands (none yet)."""
