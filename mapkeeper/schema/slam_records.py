"""The records of a slam_toolbox version table: one declared parameter, one line of the stock file.

The generated tables (``slam_<version>.py``) are made of these; :mod:`.slam` reads them by field
name, never by position.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

__all__ = ["Param", "ParamType", "SlamLine"]

ParamType = Literal["string", "double", "int", "bool", "double_array"]


class Param(NamedTuple):
    """One parameter the slam_toolbox node declares, as its C++ source declares it."""

    name: str
    type: ParamType
    """rclcpp's static type, deduced from the C++ type of the default handed to declare_parameter."""
    default: str
    """The code default for people: ``0.05``, ``true``, ``(not set)``, ``(value of transform_timeout)``."""
    code_default: bool | int | float | str | None
    """The code default typed as declared; None when declared without one or defaulting to another parameter."""
    default_from: str
    """The parameter whose value is the default (``minimum_time_interval``: ``transform_timeout``), or ''."""
    kind: Literal["node", "lifelong", "state"]
    """node: a setting; lifelong: read only by the lifelong node; state: set by the node to mirror its state."""
    declared_at: tuple[str, ...]
    """``file:line`` of each declare_parameter call in the source tree."""
    type_from: str
    """``file:line`` of the declaration that fixes the type (member, local, or the call's literal)."""
    read_at: tuple[str, ...]
    """``file:line`` of each get_parameter call reading it besides the declaration."""
    notes: str
    """What the parameter does and when it is read (parameters.csv)."""


class SlamLine(NamedTuple):
    """One line of the body of a slam.yaml: a blank line, a comment, or ``name: value  # comment``."""

    kind: Literal["blank", "comment", "param"]
    text: str = ""
    name: str = ""
    value: Any = None
    comment: str = ""
