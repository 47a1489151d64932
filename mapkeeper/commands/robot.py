"""Robot-side processes: `mapkeeper supervise`, `mapkeeper mapper`."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from mapkeeper.commands._common import add_json, add_spec_option, emit_json, spec_path

__all__ = ["register"]


def _env_path(value: Path | None, name: str) -> Path | None:
    if value is not None:
        return value
    env = os.environ.get(name, "")
    return Path(env) if env else None


def _sim_options(args: argparse.Namespace) -> Any:
    """--control/--scenario/--sim-speed/--sim-world, else $MAPKEEPER_SIM_* (a unit drop-in on a test robot
    can set them without changing the rendered ExecStart)."""
    from mapkeeper.components.app import SimOptions
    from mapkeeper.errors import UsageError

    speed_text = os.environ.get("MAPKEEPER_SIM_SPEED", "1.0") if args.sim_speed is None else str(args.sim_speed)
    try:
        speed = float(speed_text)
    except ValueError:
        raise UsageError(f"sim speed {speed_text!r} is not a number") from None
    if speed < 0:
        raise UsageError(f"sim speed {speed:g}: must be >= 0 (0 = flat out while a drive or wait runs)")
    return SimOptions(
        speed=speed,
        control=_env_path(args.control, "MAPKEEPER_SIM_CONTROL"),
        scenario=_env_path(args.scenario, "MAPKEEPER_SIM_SCENARIO"),
        world=_env_path(args.sim_world, "MAPKEEPER_SIM_WORLD"),
    )


def _load(args: argparse.Namespace) -> Any:
    from mapkeeper.schema import load_spec

    path = spec_path(args)
    assert path is not None
    return load_spec(path).with_maps_dir(args.maps_dir)


def _supervise(args: argparse.Namespace) -> int:
    from mapkeeper.components.app import supervise
    from mapkeeper.components.notify import setup_logging

    setup_logging(name="mapkeeper-supervise")
    return supervise(_load(args), sim=args.sim, sim_options=_sim_options(args))


def _mapper(args: argparse.Namespace) -> int:
    from mapkeeper import printer
    from mapkeeper.components.app import first_map
    from mapkeeper.components.notify import setup_logging

    setup_logging(name="mapkeeper-mapper")
    say = printer.info if args.json else printer.line  # prompts and progress: stderr with --json
    result = first_map(
        _load(args),
        sim=args.sim,
        sim_options=_sim_options(args),
        say=say,
        systemctl=os.environ.get("MAPKEEPER_SYSTEMCTL", "systemctl"),
        pgrep=os.environ.get("MAPKEEPER_PGREP", "pgrep"),
        wait_s=args.wait,
    )
    if args.json:
        emit_json(
            {
                "folder": str(result.folder),
                "original": result.original,
                "installed": result.installed,
                "posegraph_bytes": result.posegraph_bytes,
                "data_bytes": result.data_bytes,
                "summary": result.summary,
                "stats": result.stats,
            }
        )
        return 0
    printer.line(result.summary)
    printer.line(f"graph: {result.posegraph_bytes} bytes .posegraph, {result.data_bytes} bytes .data")
    if result.original:
        printer.line(f"kept as the original in {result.folder}")
        if result.installed:
            printer.line("kept graph installed from the original (there was none)")
    else:
        printer.warn(
            f"an original exists already (never overwritten): the new map waits in {result.folder}; "
            f"make it the kept map with: mapkeeper maps commit-remap {result.folder}"
        )
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    add_spec_option(p)
    p.add_argument("--sim", action="store_true", help="use the slam_toolbox 2.6.10 simulator instead of ROS 2")
    p.add_argument(
        "--maps-dir", type=Path, default=None, help="maps directory instead of the spec's maps.directory (tests)"
    )
    p.add_argument(
        "--control", type=Path, default=None, help="sim: control socket, one command a line ($MAPKEEPER_SIM_CONTROL)"
    )
    p.add_argument(
        "--scenario",
        type=Path,
        default=None,
        help="sim: file of control commands run in order ($MAPKEEPER_SIM_SCENARIO)",
    )
    p.add_argument(
        "--sim-speed",
        type=float,
        default=None,
        help="sim: sim seconds per wall second, 0 = flat out ($MAPKEEPER_SIM_SPEED)",
    )
    p.add_argument(
        "--sim-world", type=Path, default=None, help="sim: file keeping the robot's true pose ($MAPKEEPER_SIM_WORLD)"
    )


def register(sub: argparse._SubParsersAction[Any]) -> None:
    """Register supervise and mapper."""
    p = sub.add_parser(
        "supervise",
        help="keep the map: slam_toolbox mode, saves, pose memory, status (long-running; Type=notify)",
    )
    _common(p)
    p.set_defaults(handler=_supervise)
    p = sub.add_parser("mapper", help="first-map session: preflight, map, keep the result as the original")
    _common(p)
    p.add_argument("--wait", type=float, default=60.0, help="seconds to wait for /map and map -> base_link")
    add_json(p)
    p.set_defaults(handler=_mapper)
