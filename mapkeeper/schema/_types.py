"""Constrained types of the robot spec, named in the domain's language.

Models read as ``base: FrameId`` or ``scan_topic: TopicName`` rather than bare
strings; each alias carries its rule and the reason for it.

Every string of the spec ends up in a rendered file (a unit, a launch file, slam.yaml, a
script, a comment), so every string type here is built on :data:`Text`, the one rule that
refuses control characters: systemd reads ``\r`` as a line end and takes what follows as a
directive of its own (``ExecStartPre=+...``), YAML and Python comments end at any line break,
and NUL truncates C strings. Patterns are matched whole (``fullmatch``): ``$`` would also
match before a final newline.
"""

from __future__ import annotations

import posixpath
import re
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BeforeValidator, Field, Strict

__all__ = [
    "NAV2_PARAM",
    "AbsPath",
    "Bytes",
    "DomainId",
    "FrameId",
    "HostName",
    "Meters",
    "MetersPositive",
    "PackageName",
    "ParamName",
    "Ratio",
    "RespawnDelay",
    "RmwImplementation",
    "SafeName",
    "Seconds",
    "StrictChoice",
    "Text",
    "TopicName",
    "UnitName",
    "WatchdogSeconds",
    "has_control",
    "refuse_control",
    "shown",
]

_SAFE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_TOPIC = re.compile(r"/?[A-Za-z_~][A-Za-z0-9_/~{}]*")
_FRAME = re.compile(r"[A-Za-z_][A-Za-z0-9_/]*")
_HOST = re.compile(r"[A-Za-z0-9][A-Za-z0-9.-]*")
_PACKAGE = re.compile(r"[a-z][a-z0-9_]*")
_PARAM = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
# rcl joins nested keys with '.' (parse.c 665-725), and Nav2 files also write them joined
# (`BaseObstacle.scale: 0.02`): a Nav2 parameter name is dot-separated parameter names.
NAV2_PARAM = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")
# C0 controls (NUL, TAB, LF, CR, ESC ...), DEL, C1 controls (NEL ...), and the Unicode line and
# paragraph separators, which YAML 1.1 and str.splitlines() treat as line breaks too.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def refuse_control(v: str) -> str:
    """``v`` unchanged, or ValueError naming the first control character in it (the one shared rule)."""
    m = _CONTROL.search(v)
    if m is not None:
        raise ValueError(
            f"contains the control character {m.group()!r} (U+{ord(m.group()):04X}) at position {m.start()}: "
            "spec strings are written into units, launch files, slam.yaml and scripts, where it would end "
            "or break the line (systemd reads \\r as a line end and the rest as a directive of its own)"
        )
    return v


def has_control(v: str) -> bool:
    """Whether ``v`` holds a character :func:`refuse_control` refuses (for messages that quote input)."""
    return _CONTROL.search(v) is not None


def shown(v: str) -> str:
    """``v`` as a message quotes a name from the input: as is, or as its repr when it holds a control
    character, so that the message stays one line and cannot move a terminal's cursor."""
    return repr(v) if has_control(v) else v


def _whole(pattern: re.Pattern[str], v: str) -> bool:
    return pattern.fullmatch(v) is not None


NAME_MAX_CHARS = 200
"""Names become file names (with suffixes such as ``_keepout.yaml``) under Linux's 255-byte NAME_MAX, and
unit names (``.service`` added) under systemd's UNIT_NAME_MAX of 256 (src/basic/unit-name.h)."""


def _safe_name(v: str) -> str:
    if not _whole(_SAFE, v) or ".." in v:
        raise ValueError(
            f"{v!r} is not safe as a file or unit name: use letters, digits, '_', '-', '.' only "
            "(no path separators, spaces or shell metacharacters)"
        )
    if len(v) > NAME_MAX_CHARS:
        raise ValueError(
            f"{len(v)} characters: names become file names (with suffixes such as _keepout.yaml), "
            f"which Linux limits to 255 bytes; use at most {NAME_MAX_CHARS}"
        )
    return v


def _unit_name(v: str) -> str:
    base = v.removesuffix(".service")
    _safe_name(base)
    return base


def _topic(v: str) -> str:
    if not _whole(_TOPIC, v) or "//" in v or v.endswith("/"):
        raise ValueError(f"{v!r} is not a valid ROS 2 topic name")
    return v


def _frame(v: str) -> str:
    if v.startswith("/"):
        raise ValueError(f"{v!r}: tf2 frame ids must not start with '/' (tf2 rejects them)")
    if not _whole(_FRAME, v):
        raise ValueError(f"{v!r} is not a valid frame id")
    return v


def _pattern(pattern: re.Pattern[str], what: str) -> AfterValidator:
    """The check of a whole-string pattern."""

    def check(v: str) -> str:
        if not _whole(pattern, v):
            raise ValueError(f"{v!r} is not {what}")
        return v

    return AfterValidator(check)


def _schema(pattern: re.Pattern[str]) -> Any:
    """The same pattern in the JSON Schema, for editors."""
    return Field(json_schema_extra={"pattern": f"^{pattern.pattern}$"})


def _abs_path(v: str) -> str:
    if not v.startswith("/"):
        raise ValueError(f"{v!r} must be an absolute path (systemd units and ROS launch files do not expand ~)")
    if any(c in v for c in " \t\n'\"$`;&|<>*?\\"):
        raise ValueError(f"{v!r} contains spaces or shell metacharacters; unsafe in units and scripts")
    normal = posixpath.normpath(v)
    if v.startswith("//") or normal != v:
        better = "/" + normal.lstrip("/")
        raise ValueError(
            f"{v!r} is not a normalised absolute path (no '//', '.', '..' or trailing '/'): the store, the "
            f"units and the playbooks would disagree about which folder it is; write {better!r}"
        )
    return v


def _strict_choice(v: Any) -> Any:
    # A Literal[0, 1] or Literal[4, 8] would take YAML's `true` as 1 and `4.0` as 4.
    if isinstance(v, bool | float):
        raise ValueError(f"{v!r} is not an integer: write the number itself")
    return v


WATCHDOG_MIN_S = 1.0
WATCHDOG_MAX_S = 3600.0


def _watchdog(v: float) -> float:
    if not WATCHDOG_MIN_S <= v <= WATCHDOG_MAX_S:
        raise ValueError(
            f"{v!r} is outside [{WATCHDOG_MIN_S:g}, {WATCHDOG_MAX_S:g}] s: WatchdogSec=0 switches the watchdog "
            "off (the unit is written in milliseconds, so anything below 0.0005 s would be 0), and a value of "
            "2^64 microseconds or more is one systemd's parse_sec refuses and ignores (off as well); below a "
            "second the supervisor, kicking at half the interval between slam_toolbox calls, would be killed "
            "healthy on a busy robot, and above an hour a hung supervisor would go unnoticed for a day of driving"
        )
    return v


Text = Annotated[str, AfterValidator(refuse_control)]
"""Free text that is written into rendered files (comments, descriptions): anything but control characters."""

SafeName = Annotated[Text, AfterValidator(_safe_name)]
"""A name used as a file name, unit name or ROS node name: no separators, spaces or metacharacters."""

UnitName = Annotated[Text, AfterValidator(_unit_name)]
"""A systemd service name, stored without its ``.service`` suffix."""

TopicName = Annotated[Text, AfterValidator(_topic)]
"""A ROS 2 topic name."""

FrameId = Annotated[Text, AfterValidator(_frame)]
"""A tf2 frame id (no leading slash)."""

AbsPath = Annotated[Text, Field(min_length=2), AfterValidator(_abs_path)]
"""An absolute path on the robot, safe to put in units and scripts unquoted."""

HostName = Annotated[
    Text, Field(min_length=1), _schema(_HOST), _pattern(_HOST, "a host name (letters, digits, '.', '-')")
]
"""An inventory host name."""

PackageName = Annotated[
    Text, _schema(_PACKAGE), _pattern(_PACKAGE, "a ROS package name (REP 144: lowercase letters, digits, '_')")
]
"""A ROS package name."""

ParamName = Annotated[Text, _schema(_PARAM), _pattern(_PARAM, "a ROS parameter name (letters, digits, '_')")]
"""A ROS parameter name (a key of slam.overrides)."""

# ROS 2 maps a domain to UDP ports 7400 + 250 * domain (+ 2 per participant, DDS-RTPS 9.6.1.1); on Linux
# the kernel hands out ephemeral ports from 32768, so above domain 101 the ports of a domain's
# participants can collide with them (docs.ros.org Humble, "The ROS_DOMAIN_ID", "Choosing a domain ID").
DOMAIN_ID_MAX = 101

DomainId = Annotated[int, Strict(), Field(ge=0, le=DOMAIN_ID_MAX)]
"""A ROS_DOMAIN_ID that is safe on Linux (0 to 101): nodes talk only to nodes of the same domain."""

RmwImplementation = Literal[
    "rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp", "rmw_cyclonedds_cpp", "rmw_connextdds", "rmw_gurumdds_cpp"
]
"""An RMW_IMPLEMENTATION of ROS 2 Humble (rmw_fastrtps_cpp is the default that rmw_implementation picks when
none is set: rmw_implementation_cmake/cmake/get_default_rmw_implementation.cmake 33-41)."""

RESPAWN_DELAY_MAX_S = 5.0
"""Half of Nav2 humble's lifecycle manager ``bond_respawn_max_duration`` default (10 s,
nav2_lifecycle_manager/src/lifecycle_manager.cpp:45): a server must be back well within it."""

RespawnDelay = Annotated[float, Strict(), Field(gt=0, le=RESPAWN_DELAY_MAX_S, allow_inf_nan=False)]
"""Seconds ``ros2 launch`` waits before it starts a died node again (launch_ros Node ``respawn_delay``)."""

# Numbers are strict (Strict()): YAML's `true` is not 1.0 and a quoted "0.5" is not a number; an integer
# is still accepted where a float is expected.
Meters = Annotated[float, Strict(), Field(allow_inf_nan=False)]
"""A length or coordinate in metres."""

MetersPositive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
"""A strictly positive length in metres."""

Seconds = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
"""A strictly positive duration in seconds."""

WatchdogSeconds = Annotated[Seconds, AfterValidator(_watchdog)]
"""A systemd WatchdogSec that really arms the watchdog (see :func:`_watchdog` for the bounds and why)."""

Ratio = Annotated[float, Strict(), Field(ge=0, le=1, allow_inf_nan=False)]
"""A value in [0, 1]."""

Bytes = Annotated[int, Strict(), Field(ge=0)]
"""A size in bytes."""

StrictChoice = BeforeValidator(_strict_choice)
"""For a Literal of integers: refuse booleans and floats that would compare equal to a choice."""
