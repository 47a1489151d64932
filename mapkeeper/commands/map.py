"""`mapkeeper map ...`: map files (info, show, convert)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from mapkeeper.commands._common import add_json, allow_negative_numbers, emit_json
from mapkeeper.errors import UsageError

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register `map info`, `map show` and `map convert`."""
    p = sub.add_parser("map", help="map files (YAML + image) exactly as Nav2 reads them")
    verbs = p.add_subparsers(dest="verb", metavar="VERB")

    info = verbs.add_parser("info", help="size, origin, free/occupied/unknown counts, warnings")
    info.add_argument("map", type=Path, metavar="MAP.yaml")
    add_json(info)
    info.set_defaults(handler=_info)

    show = verbs.add_parser("show", help="draw the map as a PNG (keepout overlay, poses, scale bar)")
    show.add_argument("map", type=Path, metavar="MAP.yaml")
    allow_negative_numbers(show)  # --pose -1e3 0 -inf
    show.add_argument(
        "--keepout",
        type=Path,
        metavar="MASK.yaml",
        help="overlay this keepout mask as Nav2 applies it: lethal cells red, free cells it leaves unconstrained amber",
    )
    show.add_argument(
        "--pose",
        nargs=3,
        type=float,
        action="append",
        default=[],
        metavar=("X", "Y", "YAW"),
        help="draw a pose arrow (map frame, metres and radians); repeatable: the first is drawn as home (green), "
        "the others as robot poses (blue)",
    )
    show.add_argument("--max-size", type=int, default=1600, help="longest side of the picture in pixels")
    show.add_argument("-o", "--output", type=Path, required=True, metavar="PNG")
    show.set_defaults(handler=_show)

    conv = verbs.add_parser("convert", help="load a map as Nav2 does and save it as map_saver would")
    conv.add_argument("map", type=Path, metavar="MAP.yaml")
    conv.add_argument("-o", "--output", type=Path, required=True, metavar="BASE", help="output name without extension")
    conv.add_argument("--format", choices=("pgm", "png"), default="pgm")
    conv.add_argument("--mode", choices=("trinary", "scale", "raw"), default="trinary")
    conv.add_argument(
        "--free-thresh",
        type=float,
        default=0.196,
        help="free_thresh written (default 0.196 keeps 205 unknown; map_saver writes 0.25)",
    )
    conv.add_argument("--occupied-thresh", type=float, default=0.65)
    conv.add_argument(
        "--origin-digits",
        type=int,
        default=None,
        help="significant digits of YAML numbers (map_saver: 3; default: exact)",
    )
    conv.set_defaults(handler=_convert)


def _info(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.maps import format_summary, load_map, map_stats, map_warnings

    m = load_map(args.map)
    stats = map_stats(m)
    warnings = map_warnings(m)
    if args.json:
        doc = stats.to_json()
        doc.update(
            {
                "yaml": str(m.yaml_path),
                "image": str(m.image_path),
                "image_kind": m.image_kind,
                "negate": m.negate,
                "occupied_thresh": m.occupied_thresh,
                "free_thresh": m.free_thresh,
                "unknown_keys": list(m.unknown_keys),
                "summary": format_summary(stats),
                "warnings": warnings,
            }
        )
        emit_json(doc)
        return 0
    printer.line(format_summary(stats))
    printer.line(
        f"image {m.image_path} ({m.image_kind}), mode {m.mode}, negate {int(m.negate)}, "
        f"occupied_thresh {m.occupied_thresh:g}, free_thresh {m.free_thresh:g}"
    )
    if stats.pixel_top:
        top = ", ".join(f"{v}: {n}" for v, n in stats.pixel_top)
        printer.line(
            f"pixels: {stats.pixel_values} grey levels, {stats.pixel_min}..{stats.pixel_max}; most common {top}"
        )
    for w in warnings:
        printer.warn(w)
    return 0


def _show(args: argparse.Namespace) -> int:
    import math

    from mapkeeper import printer
    from mapkeeper.fsutil import check_output_path
    from mapkeeper.maps import load_map
    from mapkeeper.maps.preview import render_map_png

    if args.max_size < 16:
        raise UsageError(f"--max-size {args.max_size} is too small for a readable picture (>= 16)")
    for pose in args.pose:
        if not all(math.isfinite(v) for v in pose):
            raise UsageError(f"--pose {' '.join(f'{v:g}' for v in pose)}: X, Y and YAW must be finite numbers")
    check_output_path(args.output, make_parents=True)  # before the map is even read
    m = load_map(args.map)
    mask = load_map(args.keepout) if args.keepout is not None else None
    poses = [(float(x), float(y), float(t)) for x, y, t in args.pose]
    size = render_map_png(m, args.output, mask=mask, poses=poses, max_size=args.max_size, make_parents=True)
    printer.line(f"wrote {args.output} ({size[0]}x{size[1]} px)")
    if mask is not None:
        from mapkeeper.maps.maskfilter import check_applied

        report = check_applied(mask, m)
        for text in report.warnings + report.problems:  # drawn anyway: red as Nav2 applies it, amber = loose
            printer.warn(f"{args.keepout}: {text}")
    return 0


def _convert(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.maps import load_map, save_map
    from mapkeeper.maps.io import MAX_ORIGIN_DIGITS

    if args.origin_digits is not None and not 1 <= args.origin_digits <= MAX_ORIGIN_DIGITS:
        raise UsageError(f"--origin-digits {args.origin_digits} must be 1..{MAX_ORIGIN_DIGITS} (map_saver writes 3)")
    m = load_map(args.map)
    saved = save_map(
        m,
        args.output,
        image_format=args.format,
        mode=args.mode,
        free_thresh=args.free_thresh,
        occupied_thresh=args.occupied_thresh,
        origin_digits=args.origin_digits,
        make_parents=True,
    )
    printer.line(f"wrote {saved.yaml_path} and {saved.image_path}")
    for text in saved.warnings:
        printer.warn(text)
    return 0
