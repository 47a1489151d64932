"""Constrained types of the robot spec, named in the domain's language.

Models read as ``base: FrameId`` or ``scan_topic: TopicName`` rather than bare
strings; each alias carries its rule and the reason for it.
"""

from __future__ import annotations

import re
from typing import Annotated

from pydantic import AfterValidator, Field

__all__ = [
    "AbsPath",
    "Bytes",
    "FrameId",
    "Meters",
    "MetersPositive",
    "Ratio",
    "SafeName",
    "Seconds",
    "TopicName",
    "UnitName",
]

_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_TOPIC = re.compile(r"^/?[A-Za-z_~][A-Za-z0-9_/~{}]*$")
_FRAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_/]*$")


def _safe_name(v: str) -> str:
    if not _SAFE.match(v) or ".." in v:
        raise ValueError(
            f"{v!r} is not safe as a file or unit name: use letters, digits, '_', '-', '.' only "
            "(no path separators, spaces or shell metacharacters)"
        )
    return v


def _unit_name(v: str) -> str:
    base = v.removesuffix(".service")
    _safe_name(base)
    return base


def _topic(v: str) -> str:
    if not _TOPIC.match(v) or "//" in v or v.endswith("/"):
        raise ValueError(f"{v!r} is not a valid ROS 2 topic name")
    return v


def _frame(v: str) -> str:
    if v.startswith("/"):
        raise ValueError(f"{v!r}: tf2 frame ids must not start with '/' (tf2 rejects them)")
    if not _FRAME.match(v):
        raise ValueError(f"{v!r} is not a valid frame id")
    return v


def _abs_path(v: str) -> str:
    if not v.startswith("/"):
        raise ValueError(f"{v!r} must be an absolute path (systemd units and ROS launch files do not expand ~)")
    if any(c in v for c in " \t\n'\"$`;&|<>*?\\"):
        raise ValueError(f"{v!r} contains spaces or shell metacharacters; unsafe in units and scripts")
    return v


SafeName = Annotated[str, AfterValidator(_safe_name)]
"""A name used as a file name, unit name or ROS node name: no separators, spaces or metacharacters."""

UnitName = Annotated[str, AfterValidator(_unit_name)]
"""A systemd service name, stored without its ``.service`` suffix."""

TopicName = Annotated[str, AfterValidator(_topic)]
"""A ROS 2 topic name."""

FrameId = Annotated[str, AfterValidator(_frame)]
"""A tf2 frame id (no leading slash)."""

AbsPath = Annotated[str, Field(min_length=2), AfterValidator(_abs_path)]
"""An absolute path on the robot, safe to put in units and scripts unquoted."""

Meters = Annotated[float, Field(allow_inf_nan=False)]
"""A length or coordinate in metres."""

MetersPositive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
"""A strictly positive length in metres."""

Seconds = Annotated[float, Field(gt=0, allow_inf_nan=False)]
"""A strictly positive duration in seconds."""

Ratio = Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)]
"""A value in [0, 1]."""

Bytes = Annotated[int, Field(ge=0)]
"""A size in bytes."""
