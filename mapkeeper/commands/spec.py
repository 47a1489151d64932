"""Commands whose subject is the spec: validate, render, diff, import, schema."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["register"]


def _validate(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.schema import load_spec

    loaded = load_spec(args.spec)
    if args.json:
        printer.emit_json(
            {
                "spec": str(loaded.path),
                "sha256": loaded.sha256,
                "robot": loaded.spec.robot.name,
                "warnings": [w.format(loaded.path) for w in loaded.warnings],
            }
        )
    else:
        for w in loaded.warnings:
            printer.warn(w.format(loaded.path))
        printer.line(f"{loaded.path}: robot {loaded.spec.robot.name} is valid (spec {loaded.short_hash})")
    return 0


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register validate (render, diff, import and schema follow with the generator)."""
    p = sub.add_parser("validate", help="check a robot spec; exit 0 valid, 2 invalid (nothing is written)")
    p.add_argument("spec", type=Path, help="robot spec YAML (e.g. specs/rosorin.yaml)")
    p.add_argument("--json", action="store_true", help="print one JSON document on stdout")
    p.set_defaults(handler=_validate)
