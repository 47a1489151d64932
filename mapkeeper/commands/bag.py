"""`mapkeeper bag ...`: recorded-drive checks and map export (rosbags, imported only when run)."""

from __future__ import annotations

import argparse
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapkeeper.commands._common import add_json, add_spec_option, emit_json, spec_path

if TYPE_CHECKING:
    from mapkeeper.bags.checks import BagReport

__all__ = ["register"]


@contextmanager
def _one_line_errors() -> Iterator[None]:
    """Bag errors quote names from the bag: escape their control characters so each stays one line."""
    from mapkeeper.bags.reader import one_line
    from mapkeeper.errors import BagError

    try:
        yield
    except BagError as exc:
        raise BagError(one_line(exc.message), path=exc.path) from None


def _check(args: argparse.Namespace) -> int:
    with _one_line_errors():
        return _run_check(args)


def _run_check(args: argparse.Namespace) -> int:
    from functools import partial

    from mapkeeper import printer
    from mapkeeper.bags.checks import CheckSettings, check_bag
    from mapkeeper.bags.reader import require_rosbags

    require_rosbags()
    path = spec_path(args)
    if path is not None:
        from mapkeeper.schema import load_spec

        loaded = load_spec(path)
        settings = CheckSettings.from_spec(loaded.spec, str(loaded.path))
    else:
        settings = CheckSettings.from_spec(None)
    report = check_bag(args.bag, settings, partial(printer.progress, f"reading {args.bag.name}", enabled=not args.json))
    if args.json:
        emit_json(report.to_json())
    else:
        _print_report(report)
    return 0 if report.ok else 1


def _print_report(r: BagReport) -> None:
    from mapkeeper import printer
    from mapkeeper.bags.reader import one_line

    comp = f", {r.compression}" if r.compression else ""
    printer.line(
        f"{r.bag}: ROS {r.ros} bag ({r.storage}{comp}), {r.messages} messages, {r.duration_s:.1f} s, "
        f"{r.size_bytes / 1e6:.1f} MB; checked against {r.settings.against}"
    )
    printer.table(
        "topics",
        ["topic", "type", "count", "rate Hz"],
        [(one_line(t.topic), _type_cell(t.msgtype, t.known_type), t.count, _hz(t.rate_hz)) for t in r.topics],
    )
    dynamic = [x for x in r.tf_links if not x.static]
    if dynamic:
        rows = [(one_line(f"{x.parent} -> {x.child}"), x.count, _hz(x.rate_hz), x.max_gap_s) for x in dynamic]
        printer.table("TF links (/tf)", ["link", "count", "rate Hz", "max gap s"], rows)
    if r.tf_links:
        chain = one_line(" -> ".join(r.tf_chain))
        printer.line(f"TF chain: {chain}; {len(r.tf_links) - len(dynamic)} static link(s)")
    for c in r.checks:
        for finding in c.items or [c.detail]:  # one line per finding
            printer.line(f"{c.status.upper():4}  {c.name}: {one_line(finding)}")
    printer.line("bag check: " + ("ok" if r.ok else "FAILED"))


def _type_cell(msgtype: str, known: bool) -> str:
    from mapkeeper.bags.reader import one_line

    return one_line(msgtype) + ("" if known else " (unknown type)")


def _hz(rate: float | None) -> str:
    return "" if rate is None else f"{rate:.2f}"


def _map(args: argparse.Namespace) -> int:
    with _one_line_errors():
        return _run_map(args)


def _run_map(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.bags.export import export_map, parse_at
    from mapkeeper.bags.reader import require_rosbags

    require_rosbags()
    result = export_map(
        args.bag,
        args.output,
        topic=args.topic,
        at=parse_at(args.at),
        image_format=args.format,
        mode=args.mode,
        free_thresh=args.free_thresh,
        occupied_thresh=args.occupied_thresh,
    )
    if args.json:
        emit_json(result.to_json())
    else:
        printer.line(
            f"{result.yaml_path}: {result.width}x{result.height} @ {result.resolution:g} m from {args.topic} "
            f"at {result.offset_s:.3f} s ({result.index + 1} of {result.count} maps), image {result.image_path.name}"
        )
        for text in result.warnings:
            printer.warn(text)
    return 0


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register `bag check` and `bag map`."""
    group = sub.add_parser("bag", help="recorded drives (ROS 2 / ROS 1 bags): checks and map export")
    verbs = group.add_subparsers(dest="verb", metavar="VERB", parser_class=type(group))

    p = verbs.add_parser(
        "check",
        help="TF chain and rates, scan limits and frames, phantom motion and motion while plugged in; "
        "exit 1 when a check fails",
    )
    p.add_argument("bag", type=Path, help="rosbag2 directory, .db3 / .mcap file, or ROS 1 .bag")
    add_spec_option(p, required=False)
    add_json(p)
    p.set_defaults(handler=_check)

    p = verbs.add_parser("map", help="write an OccupancyGrid from the bag as a map_server map (YAML + image)")
    p.add_argument("bag", type=Path, help="rosbag2 directory, .db3 / .mcap file, or ROS 1 .bag")
    p.add_argument("--topic", default="/map", help="OccupancyGrid topic (default /map)")
    p.add_argument(
        "--at",
        default="last",
        help="which map: 'last' (default), or the last one at or before TIME: seconds from the bag start, "
        "or absolute bag time in epoch seconds (values from 1e9)",
    )
    p.add_argument("-o", "--output", type=Path, required=True, help="DIR/NAME: writes NAME.yaml and NAME.pgm")
    p.add_argument("--format", choices=["pgm", "png"], default="pgm", help="image format (default pgm)")
    p.add_argument("--mode", choices=["trinary", "scale", "raw"], default="trinary", help="map_saver mode")
    p.add_argument(
        "--free-thresh",
        type=float,
        default=0.196,
        help="free threshold (default 0.196: map_server reloads 205 as unknown)",
    )
    p.add_argument("--occupied-thresh", type=float, default=0.65, help="occupied threshold (default 0.65)")
    add_json(p)
    p.set_defaults(handler=_map)
