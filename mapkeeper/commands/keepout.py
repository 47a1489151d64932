"""`mapkeeper keepout ...`: keepout masks (make, check, fit)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapkeeper.commands._common import add_json, add_spec_option, allow_negative_numbers, emit_json, spec_path
from mapkeeper.errors import CheckFailed, UsageError

if TYPE_CHECKING:
    from mapkeeper.maps.keepout import MaskOptions

__all__ = ["register"]


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register `keepout make`, `keepout check` and `keepout fit`."""
    p = sub.add_parser("keepout", help="keepout masks for Nav2's KeepoutFilter")
    verbs = p.add_subparsers(dest="verb", metavar="VERB")

    make = verbs.add_parser("make", help="flood-fill the room's free space from home into a keepout mask")
    make.add_argument("map", type=Path, metavar="MAP.yaml")
    _fill_options(make)
    make.add_argument(
        "-o", "--output", type=Path, metavar="MASK.yaml", help="mask YAML (default: <map>_keepout.yaml beside the map)"
    )
    add_json(make)
    make.set_defaults(handler=_make)

    check = verbs.add_parser(
        "check",
        help="check a mask on a map as Nav2's KeepoutFilter applies it (coverage, free cells left unconstrained)",
    )
    check.add_argument("mask", type=Path, metavar="MASK.yaml")
    check.add_argument("map", type=Path, metavar="MAP.yaml")
    check.add_argument(
        "--same-lattice",
        action="store_true",
        help="also fail when the mask is not on the map's cell lattice (what keepout fit needs; the keepout "
        "playbook installs only such masks)",
    )
    add_json(check)
    check.set_defaults(handler=_check)

    fit = verbs.add_parser("fit", help="carry a mask made for an older, smaller map onto the grown map")
    fit.add_argument("mask", type=Path, metavar="MASK.yaml")
    fit.add_argument("map", type=Path, metavar="MAP.yaml")
    fit.add_argument(
        "--refill",
        action="store_true",
        help="also allow the new map's free space reached from home without crossing the old keepout",
    )
    _fill_options(fit)
    fit.add_argument(
        "-o", "--output", type=Path, metavar="MASK.yaml", help="new mask YAML (default: <map>_keepout.yaml)"
    )
    add_json(fit)
    fit.set_defaults(handler=_fit)


def _fill_options(p: argparse.ArgumentParser) -> None:
    allow_negative_numbers(p)  # --from -1e3 0, --from -inf 0 (refused as not finite, not as a usage error)
    p.add_argument("--from", dest="seed", nargs=2, type=float, metavar=("X", "Y"), help="seed point (map frame, m)")
    add_spec_option(p, required=False)
    p.add_argument("--free-rule", choices=("pixel", "nav2"), help="pixel >= --free-min (seed) or Nav2-free")
    p.add_argument("--free-min", type=int, help="pixel value from which a cell is free (seed: 250)")
    p.add_argument("--connectivity", type=int, choices=(4, 8), help="flood-fill neighbourhood (seed: 4)")


def _options(args: argparse.Namespace, *, need_seed: bool) -> tuple[tuple[float, float] | None, MaskOptions, str]:
    """Seed point and mask options from the command line, else from the spec's keepout section."""
    from mapkeeper.maps.keepout import MaskOptions

    opts = MaskOptions()
    seed: tuple[float, float] | None = None
    source = "--from"
    path = spec_path(args)
    if path is not None:
        from mapkeeper.schema import load_spec

        k = load_spec(path).spec.keepout
        opts = MaskOptions(
            free_rule=k.free_rule,
            free_min=k.free_min,
            connectivity=k.connectivity,
            mode=k.mask.mode,
            negate=k.mask.negate,
            occupied_thresh=k.mask.occupied_thresh,
            free_thresh=k.mask.free_thresh,
        )
        seed = (float(k.home[0]), float(k.home[1]))
        source = f"keepout.home of {path}"
    if args.seed is not None:
        seed = (float(args.seed[0]), float(args.seed[1]))
        source = "--from"
    if need_seed and seed is None:
        raise UsageError("no seed point: pass --from X Y or --spec SPEC (its keepout.home)")
    if seed is not None and not all(math.isfinite(v) for v in seed):
        raise UsageError(f"seed point ({seed[0]:g}, {seed[1]:g}) from {source}: X and Y must be finite numbers")
    if args.free_rule is not None or args.free_min is not None or args.connectivity is not None:
        opts = MaskOptions(
            free_rule=args.free_rule or opts.free_rule,
            free_min=args.free_min if args.free_min is not None else opts.free_min,
            connectivity=args.connectivity or opts.connectivity,
            mode=opts.mode,
            negate=opts.negate,
            occupied_thresh=opts.occupied_thresh,
            free_thresh=opts.free_thresh,
        )
    if not 1 <= opts.free_min <= 255:
        raise UsageError(f"--free-min {opts.free_min} must be 1..255")
    return seed, opts, source


def _refuse_overwriting(out: Path, m: Any) -> None:
    """A mask must never replace the map it was made from (its YAML or its image)."""
    target = Path(out).resolve()
    pgm = target.with_name(target.name.removesuffix(".yaml") + ".pgm")
    for p in (m.yaml_path, m.image_path):
        if p is not None and Path(p).resolve() in (target, pgm):
            raise UsageError(f"{out} would overwrite the map's own file {p}: choose another -o")


def _describe(opts: MaskOptions) -> str:
    rule = f"pixel >= {opts.free_min}" if opts.free_rule == "pixel" else "Nav2-free under the map's YAML"
    return f"free = {rule}, {opts.connectivity}-connected"


def _make(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.maps import load_map
    from mapkeeper.maps.keepout import installed_mask_name, make_keepout, write_mask
    from mapkeeper.maps.stats import human

    seed, opts, source = _options(args, need_seed=True)
    assert seed is not None
    m = load_map(args.map)
    result = make_keepout(m, seed[0], seed[1], opts)
    out = args.output or installed_mask_name(args.map)
    _refuse_overwriting(out, m)
    comment = (
        f"Keepout mask made by mapkeeper keepout make from {args.map.name}: flood fill of free space\n"
        f"from ({seed[0]:g}, {seed[1]:g}) ({source}; {_describe(opts)}). 0 = keepout, 254 = allowed."
    )
    yaml_path, pgm_path = write_mask(result.allowed, m, out, options=opts, comment=comment, make_parents=True)
    leak = (
        f"the allowed area touches the map border ({result.border_cells} cells): free space leaks out of the "
        "room (an open door or a gap in the walls?); close it in the image or the mask allows it"
    )
    if args.json:
        emit_json(
            {
                "allowed_cells": result.allowed_cells,
                "area_m2": result.area_m2,
                "seed": {"x": seed[0], "y": seed[1], "row": result.seed[0], "col": result.seed[1]},
                "touches_border": result.touches_border,
                "border_cells": result.border_cells,
                "mask_yaml": str(yaml_path),
                "mask_image": str(pgm_path),
                "free_rule": opts.free_rule,
                "free_min": opts.free_min,
                "connectivity": opts.connectivity,
                "warnings": [leak] if result.touches_border else [],
            }
        )
        return 0
    printer.line(f"allowed cells {result.allowed_cells} m2 {human(result.area_m2)}")
    printer.line(f"wrote {yaml_path} and {pgm_path}")
    if result.touches_border:
        printer.warn(leak)
    return 0


def _mask_summary(mask: Any) -> dict[str, int]:
    import numpy as np

    d = mask.data
    return {
        "keepout": int(np.count_nonzero(d == 100)),
        "allowed": int(np.count_nonzero(d == 0)),
        "unknown": int(np.count_nonzero(d == -1)),
        "partial": int(np.count_nonzero((d > 0) & (d < 100))),
    }


def _check(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.maps import load_map
    from mapkeeper.maps.keepout import installed_mask_name
    from mapkeeper.maps.maskfilter import check_applied
    from mapkeeper.maps.stats import human

    mask = load_map(args.mask)
    m = load_map(args.map)
    report = check_applied(mask, m)
    summary = _mask_summary(mask)
    expected = installed_mask_name(args.map)
    strict = report.lattice if args.same_lattice else []
    notes = [w for w in report.warnings if not any(w.startswith(f"{text}: ") for text in strict)]
    if args.mask.resolve() != expected.resolve():
        notes.append(f"navigation looks for {expected.name} next to {args.map.name}, not {args.mask.name}")
    problems = report.problems + [
        f"{text}: --same-lattice requires the map's own lattice (keepout make / fit write one)" for text in strict
    ]
    if args.json:
        emit_json({"ok": not problems, "problems": problems, "notes": notes, "mask_cells": summary, "nav2": report.doc})
    else:
        printer.line(
            f"mask {mask.width}x{mask.height} res {mask.resolution:g} origin {human(mask.origin[0], 3)} "
            f"{human(mask.origin[1], 3)}; map {m.width}x{m.height} res {m.resolution:g} origin "
            f"{human(m.origin[0], 3)} {human(m.origin[1], 3)}"
        )
        printer.line(
            f"mask cells: keepout {summary['keepout']} allowed {summary['allowed']} "
            f"unknown {summary['unknown']} partial {summary['partial']}"
        )
        for fact in report.facts:
            printer.line(fact)
        for note in notes:
            printer.warn(note)
        for p in problems:
            printer.line(f"PROBLEM: {p}")
        if not problems:
            printer.line("mask does its job on the map: every free map cell is keepout, allowed or a cost")
    if problems:
        raise CheckFailed(f"{len(problems)} problem(s) with the mask on this map", path=args.mask)
    return 0


def _fit(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.maps import load_map
    from mapkeeper.maps.keepout import fit_mask, installed_mask_name, write_mask
    from mapkeeper.maps.stats import human

    seed, opts, source = _options(args, need_seed=args.refill)
    mask = load_map(args.mask)
    m = load_map(args.map)
    result = fit_mask(mask, m, refill_from=seed if args.refill else None, options=opts)
    out = args.output or installed_mask_name(args.map)
    _refuse_overwriting(out, m)
    if Path(out).resolve() == Path(args.mask).resolve():
        raise UsageError(f"{out} is the input mask: write the fitted mask under another name (-o)")
    how = (
        f"refilled from ({seed[0]:g}, {seed[1]:g}) ({source}; {_describe(opts)})"
        if args.refill and seed
        else ("cells beyond the old mask are keepout")
    )
    comment = f"Keepout mask fitted by mapkeeper keepout fit: {args.mask.name} carried onto {args.map.name}; {how}."
    yaml_path, pgm_path = write_mask(result.allowed, m, out, options=opts, comment=comment, make_parents=True)
    allowed = int(result.allowed.sum())
    if args.json:
        emit_json(
            {
                "kept_allowed": result.kept_allowed,
                "beyond_keepout": result.beyond_keepout,
                "refilled": result.refilled,
                "allowed_cells": allowed,
                "mask_yaml": str(yaml_path),
                "mask_image": str(pgm_path),
            }
        )
        return 0
    printer.line(
        f"mask {mask.width}x{mask.height} -> map {m.width}x{m.height}: kept allowed {result.kept_allowed}, "
        f"beyond the old mask {result.beyond_keepout} cells"
        + (f", refilled {result.refilled}" if args.refill else " (keepout)")
    )
    printer.line(f"allowed cells {allowed} m2 {human(allowed * m.resolution * m.resolution)}")
    printer.line(f"wrote {yaml_path} and {pgm_path}")
    return 0
