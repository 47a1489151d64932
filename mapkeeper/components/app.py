"""Wiring of the robot-side processes: spec -> store, backend, event source, runner.

``mapkeeper supervise`` and ``mapkeeper mapper`` call :func:`supervise` and :func:`first_map`. The
backend is the simulator when ``--sim`` is given or the spec says ``services.supervisor_backend: sim``
(test robots without ROS 2), else rclpy (:mod:`.ros2`, imported only then: without a sourced ROS 2 the
command stops with exit 2 and says what to do).
"""

from __future__ import annotations

import logging
import os
import signal
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from mapkeeper.components.backend import Pose
from mapkeeper.components.mapper import FirstMap, preflight, run_session
from mapkeeper.components.notify import Notifier
from mapkeeper.components.posememory import start_pose
from mapkeeper.components.runner import Runner
from mapkeeper.components.supervisor import Boot, Policy, Supervisor
from mapkeeper.components.units import navigation_probe
from mapkeeper.errors import CheckFailed, UsageError
from mapkeeper.mapfolder import graph_files
from mapkeeper.onrobot import package_dir
from mapkeeper.schema.loader import LoadedSpec
from mapkeeper.store import MapStore

if TYPE_CHECKING:
    from mapkeeper.components.ros2 import Ros2Slam
    from mapkeeper.components.sim import SimRobot, SimSlamToolbox
    from mapkeeper.components.simdrive import SimDrive

__all__ = ["SimOptions", "first_map", "supervise"]

log = logging.getLogger("mapkeeper.supervisor")


@dataclass(frozen=True)
class SimOptions:
    """How to drive the simulator (ignored with the ROS 2 backend)."""

    speed: float = 1.0
    control: Path | None = None
    scenario: Path | None = None
    world: Path | None = None

    def scenario_lines(self) -> list[str] | None:
        """The scenario file's commands; UsageError (exit 2) naming the file for a bad one. Called before
        anything starts, so a bad file leaves nothing half-started."""
        from mapkeeper.components.simdrive import parse_scenario

        return parse_scenario(self.scenario) if self.scenario else None

    def drive(self, robot: SimRobot, node: SimSlamToolbox, scenario: list[str] | None) -> SimDrive:
        """The simulated robot's life for ``node``, started now, with these options."""
        from mapkeeper.components.simdrive import SimDrive

        return SimDrive(
            robot,
            node,
            start_t=time.time(),
            speed=self.speed,
            control=self.control,
            scenario=scenario,
            world_file=self.world,
        )


def _ros2_backend() -> type[Ros2Slam]:
    """The rclpy backend class; UsageError (exit 2) saying what to do when ROS 2 is not importable."""
    try:
        from mapkeeper.components.ros2 import Ros2Slam
    except ImportError as exc:
        missing = exc.name or str(exc)
        raise UsageError(
            f"the ROS 2 backend needs {missing}, which this Python cannot import: run "
            "`source /opt/ros/humble/setup.bash` (and the robot workspace's install/setup.bash, for "
            "slam_toolbox's services) in this shell first, or use --sim to run against the simulator"
        ) from None
    return Ros2Slam


def _first_map_hint(store: MapStore) -> str | None:
    """How to get a first map, when the store has no kept graph yet."""
    if store.kept_exists():
        return None
    return (
        f"no kept map in {store.root} yet: make the first map with `mapkeeper mapper` (navigation stopped, "
        "drive the room, Ctrl-C keeps it), or install an existing pair with `mapkeeper maps install-first "
        "NAME`; the supervisor keeps slam_toolbox in localization and loads the map as soon as it is there"
    )


def _store(loaded: LoadedSpec) -> MapStore:
    store = MapStore.from_spec(loaded, navigation_active=navigation_probe(loaded.spec.services.navigation))
    store.folder.require()
    return store


def supervise(loaded: LoadedSpec, *, sim: bool, sim_options: SimOptions) -> int:
    """Run the supervisor until SIGTERM / SIGINT (or the sim's ``stop``); 0 on a clean stop."""
    spec = loaded.spec
    use_sim = sim or spec.services.supervisor_backend == "sim"
    backend_class = None if use_sim else _ros2_backend()
    scenario = sim_options.scenario_lines() if use_sim else None
    store = _store(loaded)
    # held for the process's life: a second supervisor on this folder exits 2 naming this one (issue 14.2)
    claim = store.claim_supervisor()
    folder = store.folder
    maps_dir = folder.root
    pose, source_name = start_pose(
        maps_dir,
        folder.last_pose,
        folder.home_pose,
        kept_identity=store.identity(),
        identity_of=store.identity_of,
    )
    for stale in store.stale_identity_files():
        log.warning(
            "%s: carries map identity %s, not the kept map's %s: check it fits this map's frame "
            "(`mapkeeper maps stamp` once it does, or make it again)",
            stale,
            store.identity_of(stale) or "none",
            store.identity(),
        )
    kept = str(folder.kept_base)
    notifier = Notifier()
    hint = _first_map_hint(store)
    if hint is not None:
        log.error("%s", hint)
    log.info(
        "mapkeeper supervise: robot %s, maps %s, backend %s, notify via %s",
        spec.robot.name,
        maps_dir,
        "sim" if use_sim else "ros2",
        notifier.backend,
    )
    core = Supervisor(Policy.from_spec(spec))
    if use_sim:
        from mapkeeper.components.sim import SimParams, SimSlamToolbox
        from mapkeeper.components.simdrive import load_world

        robot = load_world(sim_options.world, pose)
        seed = spec.slam.start_order == "seed" and Path(graph_files(kept)[0]).exists()
        node = SimSlamToolbox(
            robot,
            SimParams.from_spec(spec),
            node="map_and_localization",
            map_file_name=kept if seed else None,
            map_start_pose=pose if seed else None,
        )
        drive = sim_options.drive(robot, node, scenario)
        runner = Runner(
            core=core,
            backend=node,
            source=drive,
            store=store,
            pose_path=folder.last_pose_path,
            notifier=notifier,
        )
        drive.status_provider = lambda: runner.last_status or core.status()
        source_close: Callable[[], None] = drive.close
    else:
        assert backend_class is not None
        ros = backend_class(spec)
        runner = Runner(
            core=core, backend=ros, source=ros, store=store, pose_path=folder.last_pose_path, notifier=notifier
        )
        source_close = ros.close
    runner.install_signals()
    try:
        return runner.run(Boot(runner.source.clock(), pose, source_name, kept))
    finally:
        source_close()
        claim.release()
        log.info("mapkeeper supervise: stopped")


def first_map(
    loaded: LoadedSpec,
    *,
    sim: bool,
    sim_options: SimOptions,
    say: Callable[[str], None],
    systemctl: str = "systemctl",
    pgrep: str = "pgrep",
    wait_s: float = 60.0,
) -> FirstMap:
    """The first-map session (see :mod:`.mapper`)."""
    spec = loaded.spec
    use_sim = sim or spec.services.supervisor_backend == "sim"
    backend_class = None if use_sim else _ros2_backend()
    scenario = sim_options.scenario_lines() if use_sim else None
    store = _store(loaded)
    stop = {"flag": False}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    if backend_class is None:
        from mapkeeper.components.sim import SimParams, SimSlamToolbox
        from mapkeeper.components.simdrive import load_world

        robot = load_world(sim_options.world, Pose(0.0, 0.0, 0.0))
        problems = preflight(
            navigation_unit=spec.services.navigation,
            plugged=robot.plugged,
            cmd_vel_publishers=list(robot.cmd_vel_publishers),
            systemctl=systemctl,
            pgrep=pgrep,
        )
        if problems:
            raise CheckFailed("preflight refused the first-map session:\n  " + "\n  ".join(problems))
        node = SimSlamToolbox(robot, SimParams.from_spec(spec), node="async")
        drive = sim_options.drive(robot, node, scenario)
        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        try:
            return run_session(
                backend=node, source=drive, store=store, should_stop=lambda: stop["flag"], say=say, wait_s=wait_s
            )
        finally:
            drive.close()
    return _first_map_ros2(loaded, store, backend_class, say=say, systemctl=systemctl, pgrep=pgrep, wait_s=wait_s)


def _first_map_ros2(
    loaded: LoadedSpec,
    store: MapStore,
    backend_class: type[Ros2Slam],
    *,
    say: Callable[[str], None],
    systemctl: str,
    pgrep: str,
    wait_s: float,
) -> FirstMap:
    """On the robot: ``ros2 launch <workspace>/src/<package>/launch/slam.launch.py``, our rclpy client beside it.

    The launch file by its path, where the deploy puts it (:func:`mapkeeper.onrobot.package_dir`), as the
    navigation unit runs nav.launch.py: it opens slam.yaml there by absolute path too, so the session does
    not depend on what the package's colcon install holds.
    """
    import subprocess

    from mapkeeper.components.supervisor import DriverState

    spec = loaded.spec
    # slam.launch.py does not remap the mapping node's pose topic (only nav.launch.py does)
    ros = backend_class(spec, node_name="mapkeeper_mapper", pose_topic="/pose")
    launch: subprocess.Popen[bytes] | None = None
    stop = {"flag": False}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop["flag"] = True

    try:
        plugged: bool | None = None
        deadline = time.monotonic() + 5.0
        while plugged is None and time.monotonic() < deadline:
            for ev in ros.poll(0.5):
                if isinstance(ev, DriverState):
                    plugged = ev.plugged
        if plugged is None:
            say(f"warning: no driver state on {spec.topics.driver_state} within 5 s: cannot tell if plugged in")
        problems = preflight(
            navigation_unit=spec.services.navigation,
            plugged=plugged,
            cmd_vel_publishers=ros.cmd_vel_publishers(),
            systemctl=systemctl,
            pgrep=pgrep,
        )
        if problems:
            raise CheckFailed("preflight refused the first-map session:\n  " + "\n  ".join(problems))
        # the foreground child gets our SIGINT too; we stop it by PID afterwards either way
        slam_launch = f"{package_dir(spec.robot.workspace, spec.robot.package)}/launch/slam.launch.py"
        launch = subprocess.Popen(["ros2", "launch", slam_launch], start_new_session=True)
        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        if not ros.transform_ready(wait_s):
            raise CheckFailed(f"no {spec.frames.map} -> {spec.frames.base} transform within {wait_s:.0f} s")
        return run_session(
            backend=ros, source=ros, store=store, should_stop=lambda: stop["flag"], say=say, wait_s=wait_s
        )
    finally:
        if launch is not None and launch.poll() is None:
            os.killpg(launch.pid, signal.SIGINT)
            try:
                launch.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(launch.pid, signal.SIGTERM)
                launch.wait(timeout=10)
        ros.close()
