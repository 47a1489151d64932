"""Commands whose subject is the spec: validate, render, diff, import, schema."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mapkeeper.commands._common import add_json, emit_json

if TYPE_CHECKING:
    from mapkeeper.schema import LoadedSpec

__all__ = ["register"]


def _load(path: Path, *, quiet: bool = False) -> LoadedSpec:
    from mapkeeper import printer
    from mapkeeper.schema import load_spec

    loaded = load_spec(path)
    if not quiet:
        for w in loaded.warnings:
            printer.warn(w.format(loaded.path))
    return loaded


def _validate(args: argparse.Namespace) -> int:
    """Validate every spec given, in one process: one line per spec on stdout, its problems (and, without
    --json, its warnings) on stderr; with --json one document for all. Exit 2 when any spec is invalid."""
    from mapkeeper import printer
    from mapkeeper.errors import SpecError
    from mapkeeper.schema import load_spec

    results: list[dict[str, Any]] = []
    for path in args.specs:
        try:
            loaded = load_spec(path)
        except SpecError as exc:
            items = exc.items()
            for item in items:
                printer.error(item.format())
            results.append({"spec": str(path), "ok": False, "errors": [i.to_json() for i in items], "warnings": []})
            if not args.json:
                printer.line(f"{path}: invalid ({len(items)} problem{'s' if len(items) != 1 else ''})")
            continue
        warnings = [w.format(loaded.path) for w in loaded.warnings]
        robot = loaded.spec.robot.name
        results.append(
            {
                "spec": str(loaded.path),
                "ok": True,
                "robot": robot,
                "sha256": loaded.sha256,
                "errors": [],
                "warnings": warnings,
            }
        )
        if not args.json:
            for w in warnings:
                printer.warn(w)
            printer.line(f"{loaded.path}: robot {robot} is valid (spec {loaded.short_hash})")
    ok = all(r["ok"] for r in results)
    if args.json:
        emit_json({"ok": ok, "errors": [e for r in results for e in r["errors"]], "specs": results})
    return 0 if ok else 2


def _render(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.render import render, write_tree

    loaded = _load(args.spec, quiet=args.json)
    files = render(loaded)  # everything is rendered before anything is written
    write_tree(files, args.out)
    if args.json:
        import hashlib

        emit_json(
            {
                "spec": str(loaded.path),
                "sha256": loaded.sha256,
                "out": str(args.out),
                "files": {p: hashlib.sha256(t.encode()).hexdigest() for p, t in files.items()},
                "warnings": [w.format(loaded.path) for w in loaded.warnings],
            }
        )
    else:
        for rel in files:
            printer.line(str(Path(args.out) / rel))
        printer.line(f"rendered {len(files)} files for robot {loaded.spec.robot.name} (spec {loaded.short_hash})")
    return 0


def _diff(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.errors import UsageError
    from mapkeeper.render import diff_tree, render

    if not Path(args.dir).is_dir():
        raise UsageError("not a directory (give the folder `mapkeeper render --out` wrote)", path=args.dir)
    loaded = _load(args.spec, quiet=args.json)
    drift = diff_tree(render(loaded), Path(args.dir))
    if args.json:
        emit_json(drift.to_json())
    else:
        for entry in drift.changed:
            printer.line(entry.diff.rstrip("\n"))
        for rel in drift.missing:
            printer.line(f"missing: {rel} (render would add it)")
        for rel in drift.added:
            printer.line(f"added: {rel} (in {args.dir}/MANIFEST.json but no longer rendered)")
        for entry in drift.changed:
            note = " (hand-edited: differs from its MANIFEST.json entry)" if entry.hand_edited else ""
            printer.line(f"changed: {entry.path}{note}")
        if drift.clean:
            printer.line(f"{args.dir}: up to date with {loaded.path} (spec {loaded.short_hash})")
    return 0 if drift.clean else 1


def _import(args: argparse.Namespace) -> int:
    from mapkeeper.errors import UsageError

    launch_vars: dict[str, str] = {}
    for item in args.var:
        name, eq, value = item.partition("=")
        if not eq or not name:
            raise UsageError(f"--var {item!r}: give NAME=VALUE (e.g. --var namespace=robot1)")
        launch_vars[name] = value
    if args.slam_yaml is None and args.nav2 is None:
        raise UsageError("give the robot's slam_toolbox parameter file, its Nav2 parameter file (--nav2 FILE), or both")
    if args.nav2 is None:
        return _import_slam(args, launch_vars)
    if args.slam_yaml is None:
        return _import_nav2(args, launch_vars)
    return _import_both(args, launch_vars)


def _import_both(args: argparse.Namespace, launch_vars: dict[str, str]) -> int:
    """Both files: one fragment; the frames both imply must agree (slam_toolbox and Nav2 look up the same TF)."""
    import yaml

    from mapkeeper import printer
    from mapkeeper.errors import SpecError
    from mapkeeper.schema.nav2_import import import_nav2_yaml
    from mapkeeper.schema.slam_import import import_slam_yaml

    slam = import_slam_yaml(args.slam_yaml, version=args.version, node=args.node, launch_vars=launch_vars)
    nav2 = import_nav2_yaml(args.nav2, launch_vars=launch_vars)
    if args.json:
        emit_json({"ok": slam.ok and nav2.ok, "slam": slam.to_json(), "nav2": nav2.to_json()})
        slam.raise_errors()
        nav2.raise_errors()
        return 0
    _report_slam(args.slam_yaml, slam)
    _report_nav2(args.nav2, nav2)
    slam.raise_errors()
    nav2.raise_errors()
    fragment = slam.fragment()
    for key, value in nav2.frames.items():
        seen = fragment["frames"].get(key)
        if seen is not None and seen != value:
            raise SpecError(
                f"frames.{key}: {args.slam_yaml} gives slam_toolbox {seen!r}, {args.nav2} gives Nav2 {value!r}: "
                "the two would look up different frames; fix one file first"
            )
    fragment["frames"].update(nav2.frames)
    fragment.update({k: v for k, v in nav2.fragment().items() if k != "frames"})
    printer.line("\n".join([*_slam_header(args.slam_yaml, slam), *_nav2_header(args.nav2, nav2)]))
    printer.line(
        yaml.safe_dump(fragment, sort_keys=False, default_flow_style=False, allow_unicode=True, width=10_000).rstrip(
            "\n"
        )
    )
    return 0


def _import_nav2(args: argparse.Namespace, launch_vars: dict[str, str]) -> int:
    import yaml

    from mapkeeper import printer
    from mapkeeper.schema.nav2_import import import_nav2_yaml

    result = import_nav2_yaml(args.nav2, launch_vars=launch_vars)
    if args.json:
        emit_json(result.to_json())
        result.raise_errors()
        return 0
    _report_nav2(args.nav2, result)
    result.raise_errors()
    text = yaml.safe_dump(
        result.fragment(), sort_keys=False, default_flow_style=False, allow_unicode=True, width=10_000
    )
    printer.line("\n".join(_nav2_header(args.nav2, result)))
    printer.line(text.rstrip("\n"))
    return 0


def _report_nav2(src: Path, result: Any) -> None:
    """What was routed, dropped and noted, on stderr (use_sim_time once, not once per node)."""
    from mapkeeper import printer

    def at(line: int | None) -> str:
        return f"{src}:{line}" if line else str(src)

    for note in result.notes:
        printer.warn(f"{at(note['line'])}: {note['message']}")
    sim_time = [d for d in result.dropped if d["name"] == "use_sim_time"]
    if sim_time:
        printer.warn(
            f"{src}: use_sim_time not imported ({len(sim_time)} nodes): {sim_time[0]['message'].split(': ', 1)[1]}"
        )
    for item in result.dropped:
        if item["name"] != "use_sim_time":
            printer.warn(f"{at(item['line'])}: {item['field']}: {item['message']}")
    for item in result.routed:
        if not item["to"].startswith("frames."):
            printer.warn(f"{at(item['line'])}: {item['field']} {item['message']}")
    if result.not_set:
        printer.warn(
            f"{src}: not configured there, so rendered with nav2_bringup's stock block: {', '.join(result.not_set)}"
        )


def _nav2_header(src: Path, result: Any) -> list[str]:
    nodes = ", ".join(f"{k} (line {line})" for k, line in result.lines.items())
    lines = [f"# imported from {src}: the Nav2 nodes {nodes}", "# replace the spec's navigation.nav2_params with it"]
    if result.frames:
        lines.append("# frames: the costmaps', bt_navigator's and the behaviors' frames (render writes them back)")
    if result.keepout:
        lines.append("# keepout: the topics of its keepout filter (render merges the filter into the global costmap)")
    return lines


def _import_slam(args: argparse.Namespace, launch_vars: dict[str, str]) -> int:
    import yaml

    from mapkeeper import printer
    from mapkeeper.schema.slam_import import import_slam_yaml

    src = args.slam_yaml
    result = import_slam_yaml(src, version=args.version, node=args.node, launch_vars=launch_vars)
    if args.json:
        emit_json(result.to_json())  # with errors, the boundary below adds nothing to stdout
        result.raise_errors()
        return 0
    _report_slam(src, result)
    result.raise_errors()
    text = yaml.safe_dump(
        result.fragment(), sort_keys=False, default_flow_style=False, allow_unicode=True, width=10_000
    )
    printer.line("\n".join(_slam_header(src, result)))
    printer.line(text.rstrip("\n"))
    return 0


def _report_slam(src: Path, result: Any) -> None:
    from mapkeeper import printer
    from mapkeeper.schema.slam import DERIVED

    def at(line: int | None) -> str:
        return f"{src}:{line}" if line else str(src)

    for note in result.notes:
        printer.warn(f"{at(note['line'])}: {note['message']}")
    for item in result.routed:
        if item["to"] not in DERIVED.values():
            printer.warn(f"{at(item['line'])}: {item['name']} -> {item['to']}: {item['message']}")
    for item in result.dropped:
        printer.warn(f"{at(item['line'])}: {item['name']}: not imported: {item['message']}")
    summary = result.not_set_summary()
    if summary is not None:
        printer.warn(f"{src}: {summary}")
        for m in result.not_set:
            if m["imported"]:
                printer.warn(f"  {m['name']}: {m['message']}")


def _slam_header(src: Path, result: Any) -> list[str]:
    from mapkeeper.schema.slam import DERIVED

    blocks = ", ".join(f"{b['name']} (line {b['lines'][0]})" for b in result.blocks)
    lines = [
        f"# imported from {src} for node {result.node} (blocks: {blocks}) against the stock slam_toolbox "
        f"{result.version} set",
        "# merge frames and lidar into the spec; replace its slam.overrides and slam.kept_map_parameters",
    ]
    derived = [f"{i['name']} -> {i['to']}" for i in result.routed if i["to"] in DERIVED.values()]
    if derived:
        lines.append(f"# derived from frames/lidar: {', '.join(derived)}")
    if "range_max" in result.lidar:
        lines.append(
            "# lidar.range_max is what the file's max_laser_range needs; if the lidar reaches less, lower it and keep "
            "max_laser_range as an override (at most 1 m / 25% above it)"
        )
    return lines


def _schema(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.errors import CheckFailed, UsageError
    from mapkeeper.fsutil import atomic_write_text, make_parent_folders
    from mapkeeper.schema.jsonschema import SCHEMA_PATH, schema_text

    target = Path(args.out) if args.out else SCHEMA_PATH
    if target.is_dir():
        raise UsageError(f"{target}: is a directory: --out names the schema file to write (e.g. robot.schema.json)")
    text = schema_text()
    if args.check:
        current = target.read_text(encoding="utf-8") if target.exists() else ""
        if current != text:
            raise CheckFailed(f"{target} is stale: run `mapkeeper schema`")
        printer.line(f"{target}: up to date")
        return 0
    make_parent_folders(target)  # the CLI's output-path rule (fsutil)
    atomic_write_text(target, text)
    printer.line(f"wrote {target}")
    return 0


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register validate, render, diff, import and schema."""
    p = sub.add_parser(
        "validate",
        help="check robot specs; exit 0 all valid, 2 any invalid (nothing is written)",
        description="Load and check one or more robot specs in one process (a fleet's CI: "
        "`mapkeeper validate specs/*.yaml`): one line per spec on stdout; every error names the file, "
        "line and field and goes to stderr, as do warnings. --json: one document with every spec. "
        "Exit 0 when all are valid, 2 when any is not.",
    )
    p.add_argument("specs", type=Path, nargs="+", metavar="spec", help="robot spec YAML (e.g. specs/rosorin.yaml)")
    add_json(p)
    p.set_defaults(handler=_validate)

    p = sub.add_parser(
        "render",
        help="render the robot's files (slam.yaml, launch, keepout, units, scripts) into a folder",
        description="Validate SPEC and write every generated file under --out, each atomically, with a "
        "MANIFEST.json of their sha256. Nothing is written when the spec is invalid. Output is "
        "byte-identical for the same spec.",
    )
    p.add_argument("spec", type=Path, help="robot spec YAML")
    p.add_argument("--out", type=Path, required=True, help="output folder (created when missing)")
    add_json(p, "print one JSON document on stdout (path -> sha256)")
    p.set_defaults(handler=_render)

    p = sub.add_parser(
        "diff",
        help="compare a folder of deployed files with what SPEC renders; exit 1 on drift",
        description="Render SPEC in memory and compare it with DIR (e.g. files fetched from a robot): "
        "changed files with a unified diff (hand edits are flagged against DIR's MANIFEST.json), files "
        "render would add (missing), files no longer rendered (added). Exit 0 up to date, 1 drift, 2 bad input.",
    )
    p.add_argument("spec", type=Path, help="robot spec YAML")
    p.add_argument("dir", type=Path, help="folder with rendered files (layout of `mapkeeper render --out`)")
    add_json(p)
    p.set_defaults(handler=_diff)

    p = sub.add_parser(
        "import",
        help="turn a robot's slam_toolbox and/or Nav2 parameter files into a spec fragment that validates",
        description="Read a robot's slam_toolbox parameter file as the node reads it (rcl's parser, rclcpp's "
        "node-name matching: slam_toolbox:, /**:, /**: -> slam_toolbox:, namespaces, $(var ...)) and print the "
        "spec fragment that renders the same parameters: frames and lidar for the derived parameters, "
        "slam.overrides for values that differ from the stock mapper_params_online_async.yaml (reason from "
        "the line's comment), kept_map_parameters and start_order for the start settings. What is not "
        "imported, and what the file leaves at code defaults, is reported on stderr (or in --json). With --nav2 "
        "FILE the robot's Nav2 parameter file becomes navigation.nav2_params (every node mapkeeper's navigation "
        "starts, as it read the file; frames and the keepout filter's topics routed to frames and keepout, "
        "use_sim_time and nodes mapkeeper does not start reported); with both files, one fragment (their frames "
        "must agree; --json: {ok, slam, nav2}). Exit 2 when a node would refuse a value or a parameter is unknown.",
    )
    p.add_argument("slam_yaml", type=Path, nargs="?", help="the robot's slam_toolbox parameter file")
    p.add_argument("--nav2", type=Path, metavar="FILE", help="the robot's Nav2 parameter file (e.g. config/nav2.yaml)")
    p.add_argument("--version", default="2.6.10", choices=["2.6.10"], help="slam_toolbox release (default 2.6.10)")
    p.add_argument(
        "--node",
        default="/slam_toolbox",
        help="fully qualified name of the node the file configured (default /slam_toolbox, as mapkeeper launches it)",
    )
    p.add_argument(
        "--var",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="value of a launch argument used as $(var NAME) in the file (default: empty)",
    )
    add_json(p)
    p.set_defaults(handler=_import)

    p = sub.add_parser(
        "schema",
        help="write the spec's JSON Schema (mapkeeper/schema/robot.schema.json)",
        description="Write the JSON Schema of the robot spec, generated from the models, for editors "
        "(yaml-language-server) and CI elsewhere. --check exits 1 when the file is stale.",
    )
    p.add_argument("--out", type=Path, default=None, help="write here instead of the package's robot.schema.json")
    p.add_argument("--check", action="store_true", help="do not write; exit 1 when the file differs")
    p.set_defaults(handler=_schema)
