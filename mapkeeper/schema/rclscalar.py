"""How rcl types one scalar of a ROS 2 parameter file (rcl_yaml_param_parser, Humble's rcl 5.3.7).

``get_value`` (rcl/rcl_yaml_param_parser/src/parse.c 74-207): a quoted scalar is a string; a plain one
is a bool (Y/y/yes/true/on ... 90-135), else a ``strtoll(value, 0)`` integer (137-156: ``0x1F``, octal
``017``), else a ``strtod`` double (158-201: ``1e-3``, ``.5``, ``inf``; out of range sets ERANGE and the
value stays a string), else a string. Tags are never looked at.

Kept apart from :mod:`.rosparams` (the whole file reader) so that the spec's own rules and render's YAML
writer can ask it without importing the reader and, through it, the spec loader.
"""

from __future__ import annotations

import math
import re
from typing import Any, Literal

__all__ = ["rcl_scalar"]

_TRUE = frozenset({"Y", "y", "yes", "Yes", "YES", "true", "True", "TRUE", "on", "On", "ON"})
_FALSE = frozenset({"N", "n", "no", "No", "NO", "false", "False", "FALSE", "off", "Off", "OFF"})
_YAML_SPECIAL = frozenset(
    {".nan", ".NaN", ".NAN", ".inf", ".Inf", ".INF", "+.inf", "+.Inf", "+.INF", "-.inf", "-.Inf", "-.INF"}
)
_C_SPACE = " \t\n\v\f\r"
# strtoll(value, &end, 0) consuming the whole value: C isspace, a sign, then hex, octal or decimal digits.
_STRTOLL = re.compile(
    r"[ \t\n\v\f\r]*(?P<sign>[+-]?)(?:0[xX](?P<hex>[0-9a-fA-F]+)|(?P<oct>0[0-7]*)|(?P<dec>[1-9][0-9]*))\Z"
)
# strtod(value, &end) consuming the whole value (C locale): decimal, hexadecimal, inf/infinity, nan(...).
_STRTOD_DEC = re.compile(r"[ \t\n\v\f\r]*[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
_STRTOD_HEX = re.compile(
    r"[ \t\n\v\f\r]*[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)(?:[pP][+-]?[0-9]+)?\Z"
)
_STRTOD_WORD = re.compile(r"[ \t\n\v\f\r]*[+-]?(?:inf(?:inity)?|nan(?:\([A-Za-z0-9_]*\))?)\Z", re.IGNORECASE)
_INT64 = (-(2**63), 2**63 - 1)
_MAX_INT_DIGITS = 40  # beyond int64 whatever the base; keeps int() away from huge digit strings


def _strtod(text: str) -> float | None:
    """glibc strtod of the whole text, or None when it stops early or sets ERANGE (overflow, underflow to 0)."""
    body = text.lstrip(_C_SPACE)
    if _STRTOD_WORD.match(text):
        word = body.lstrip("+-").lower()
        v = math.nan if word.startswith("nan") else math.inf
        return -v if body.startswith("-") else v
    if _STRTOD_HEX.match(text):
        try:
            v = float.fromhex(body)
        except OverflowError:
            return None
        mantissa = re.split(r"[pP]", body.lstrip("+-"))[0][2:]
    elif _STRTOD_DEC.match(text):
        v = float(body)
        if math.isinf(v):
            return None  # overflow: ERANGE
        mantissa = re.split(r"[eE]", body)[0]
    else:
        return None
    if v == 0.0 and re.search(r"[1-9a-fA-F]", mantissa):
        return None  # underflow to zero: ERANGE
    return v


def rcl_scalar(value: str, quoted: bool) -> tuple[Literal["bool", "integer", "double", "string"], Any]:
    """The type and value rcl's ``get_value`` (parse.c 74-207) gives a scalar."""
    if quoted:
        return "string", value
    if value in _TRUE:
        return "bool", True
    if value in _FALSE:
        return "bool", False
    m = _STRTOLL.match(value)
    if m:
        sign = -1 if m["sign"] == "-" else 1
        if m["hex"] is not None:
            digits, base = m["hex"].lstrip("0") or "0", 16
        elif m["oct"] is not None:
            digits, base = m["oct"].lstrip("0") or "0", 8
        else:
            digits, base = m["dec"], 10
        if len(digits) <= _MAX_INT_DIGITS:
            n = sign * int(digits, base)
            if _INT64[0] <= n <= _INT64[1]:
                return "integer", n
        # out of range: strtoll sets ERANGE and rcl tries strtod next (parse.c 141-143)
    if value in _YAML_SPECIAL:
        word = value.lstrip("+-.")
        v = math.nan if word.lower() == "nan" else math.inf
        return "double", -v if value.startswith("-") else v
    d = _strtod(value)
    if d is not None:
        return "double", d
    return "string", value
