"""The first-map session of the seed (chapter 17): preflight, map, and on stop keep the result.

1. Preflight: the navigation unit is stopped (it runs its own slam_toolbox under the same name), no
   second slam_toolbox process runs (``pgrep``; the seed's background mapper ignored ``pkill -INT``),
   no other node publishes /cmd_vel (the base driver latches an e-stop when a second publisher appears,
   so the teleop the owner starts next would stop the robot; the ROS backend asks the graph with
   rclpy's get_publishers_info_by_topic, the simulator its world), and the robot is not plugged in (a
   charger or stand records motion that did not happen).
2. The mapping node runs with the generated slam.yaml (``ros2 launch
   <workspace>/src/<package>/launch/slam.launch.py`` on the robot, where the deploy puts it; the
   simulator's async node with ``--sim``).
3. Wait for /map and the map -> base_link transform: the chain is complete.
4. On stop (SIGINT / SIGTERM): serialize_map + save_map into the store's save transaction, which runs
   the same guards as every save (mapkeeper.store.guards), then copy the result out as the original
   ``<maps.original>.*`` (never over an existing original: then into a ``remap_<stamp>`` folder kept for
   ``mapkeeper maps commit-remap``), commit it as the kept graph when there is none yet
   (install_live_map.sh's rule: never overwrite), and print the map's statistics in the seed's format.

The probes are injectable (``systemctl`` / ``pgrep`` executables) so tests can play a running unit.
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from mapkeeper.components.backend import Pose, SlamBackend
from mapkeeper.components.runner import EventSource
from mapkeeper.components.supervisor import DriverState, MapMessage, PoseEstimate
from mapkeeper.components.units import unit_active
from mapkeeper.errors import CheckFailed, SlamError
from mapkeeper.fsutil import atomic_write_text
from mapkeeper.store import MapStore

__all__ = ["FirstMap", "preflight", "run_session", "save_first_map"]

log = logging.getLogger("mapkeeper.mapper")

SLAM_PROCESS_PATTERN = "slam_toolbox_node"
"""pgrep -f pattern: every slam_toolbox executable ends in _slam_toolbox_node."""


def preflight(
    *,
    navigation_unit: str,
    plugged: bool | None,
    cmd_vel_publishers: list[str] | None = None,
    systemctl: str = "systemctl",
    pgrep: str = "pgrep",
) -> list[str]:
    """Why a first-map session must not start now (empty when it may)."""
    problems: list[str] = []
    active = unit_active(f"{navigation_unit}.service", systemctl=systemctl)
    if active is None:
        log.warning("%s not found: cannot tell whether %s runs", systemctl, navigation_unit)
    elif active:
        problems.append(
            f"{navigation_unit} is running: it runs its own slam_toolbox under the same name; "
            f"stop it first: sudo systemctl stop {navigation_unit}"
        )
    try:
        r = subprocess.run([pgrep, "-af", SLAM_PROCESS_PATTERN], check=False, capture_output=True, text=True)
        others = [ln for ln in r.stdout.splitlines() if ln.strip() and ln.split()[0] != str(os.getpid())]
        if r.returncode == 0 and others:
            problems.append(
                "another slam_toolbox runs (" + "; ".join(others[:3]) + "): stop it by PID with kill -TERM "
                "(a mapper started in the background ignores pkill -INT)"
            )
    except FileNotFoundError:
        log.warning("%s not found: cannot tell whether another slam_toolbox runs", pgrep)
    if cmd_vel_publishers:
        problems.append(
            f"{len(cmd_vel_publishers)} other node(s) publish /cmd_vel ({', '.join(cmd_vel_publishers)}): the base "
            "driver latches an e-stop when a second publisher drives it (the gamepad teleop you start for the "
            "drive would be that second one); stop them first"
        )
    if plugged:
        problems.append(
            "the robot is plugged in (charger or stand): mapping there records motion that did not happen; "
            "unplug it and put it on the floor"
        )
    return problems


@dataclass(frozen=True)
class FirstMap:
    """Where the first map went and what it is."""

    folder: Path
    original: bool
    """True when it became ``<maps.original>``; False when it waits in ``folder`` for a remap commit."""
    installed: bool
    """True when it was also installed as the kept graph (there was none)."""
    posegraph_bytes: int
    data_bytes: int
    summary: str
    stats: dict[str, object]


_FREE_THRESH_LINE = re.compile(r"^(free_thresh:\s*)0\.25\s*$", re.MULTILINE)


def _fix_free_thresh(yaml_path: Path) -> None:
    """map_saver writes unknown as 205 and free_thresh 0.25: map_server would reload every unknown cell
    as free (1 - 205/255 = 0.196 < 0.25). The original gets 0.196, so unknown stays unknown."""
    if not yaml_path.is_file():
        raise SlamError(f"save_map answered 0 but wrote no {yaml_path.name}", path=yaml_path)
    text = yaml_path.read_text(encoding="utf-8")
    fixed = _FREE_THRESH_LINE.sub(lambda m: m.group(1) + "0.196", text)
    if fixed != text:
        atomic_write_text(yaml_path, fixed)
        log.info("%s: free_thresh 0.25 -> 0.196 (map_saver's 205 'unknown' would reload as free)", yaml_path.name)


def save_first_map(store: MapStore, backend: SlamBackend) -> FirstMap:
    """Serialize + save through the store's save transaction (every guard), then keep it (see module doc)."""
    from mapkeeper.maps import format_summary, load_map, map_stats

    name = store.original
    stamp = time.strftime("%Y%m%d_%H%M%S", time.gmtime())
    with store.lock("mapkeeper mapper", wait_s=10.0), store.begin_save("first map", origin=name) as txn:
        rc = backend.serialize_map(str(txn.graph_base))
        if rc != 0:
            raise SlamError(f"serialize_map answered {rc}: the graph was not written")
        rc = backend.save_map(str(txn.image_base))
        if rc != 0:
            raise SlamError(f"save_map answered {rc}" + (" (no map received yet)" if rc == 1 else ""))
        _fix_free_thresh(txn.image_base.with_suffix(".yaml"))
        files = txn.verify()  # the guards every save passes: a 0 answer proves nothing
        sizes = tuple(files[n].stat().st_size for n in store.graph_names)
        original = any((store.root / f).exists() for f in store.folder.original_graph_names)
        # never over an existing original: then the map waits for `mapkeeper maps commit-remap`
        folder = store.root / f"remap_{stamp}" if original else store.root
        yaml_path = txn.export_as(folder, name)[0]
        installed = not original and not store.kept_exists()
        if installed:
            txn.commit(driven_m=0.0, turned_rad=0.0)
    stats = map_stats(load_map(yaml_path))
    return FirstMap(folder, not original, installed, sizes[0], sizes[1], format_summary(stats), stats.to_json())


def run_session(
    *,
    backend: SlamBackend,
    source: EventSource,
    store: MapStore,
    should_stop: Callable[[], bool],
    say: Callable[[str], None],
    wait_s: float = 60.0,
) -> FirstMap:
    """Wait for /map and map -> base_link, map until stopped, then keep the first map."""
    got_map = False
    pose: Pose | None = None
    plugged = False
    deadline = time.monotonic() + wait_s
    announced = False
    while True:
        stop = should_stop() or source.stop_requested
        for ev in source.poll(0.2):
            if isinstance(ev, MapMessage):
                got_map = True
            elif isinstance(ev, PoseEstimate):
                pose = ev.pose
            elif isinstance(ev, DriverState):
                if ev.plugged and not plugged:
                    say("warning: plugged in while mapping: stop and unplug; charger motion makes phantom nodes")
                plugged = ev.plugged
        if not announced and got_map and pose is not None:
            announced = True
            say(
                f"mapping: /map received; map -> base_link x {pose.x:.3f} y {pose.y:.3f} "
                f"yaw {pose.yaw * 57.29577951308232:.1f} deg. Drive the room; stop with Ctrl-C to keep the map."
            )
        if not announced and time.monotonic() > deadline:
            missing = [
                w for w, ok in (("/map", got_map), ("the map -> base_link transform", pose is not None)) if not ok
            ]
            raise CheckFailed(
                f"no {' and no '.join(missing)} within {wait_s:.0f} s: is the base running (scan and odometry)?"
            )
        if stop:
            break
    if not announced:
        raise CheckFailed("stopped before /map and map -> base_link arrived: nothing to keep")
    return save_first_map(store, backend)
