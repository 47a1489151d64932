"""A real drive for the rclpy backend: a recorded drive replayed to real slam_toolbox 2.6.10.

The drives: the comprobo22 TurtleBot4 bag (:data:`COMPROBO22`, the supervisor's tests) and the fuse
TurtleBot3 bag (:data:`TURTLEBOT3`, a first map too).

The robot is specs/rosorin.yaml (base_link, /scan: the TurtleBot4's frames and topic too), rendered and
put in place as the deploy puts it (tests/ros/deployed.py), with the rclpy backend and one change for
the replay: ``use_sim_time: true`` in the deployed slam.yaml, because the drive's messages
carry the drive's own time (tests/ros/bagreplay.py publishes /clock). The supervisor and the mapper
run as ``mapkeeper`` processes with the rclpy backend (``services.supervisor_backend: ros2``); the
kept-map node runs as nav.launch.py starts it (name slam_toolbox, slam.yaml plus ``mode:
localization``, pose remapped to topics.pose).
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from tests.helpers import REPO, shared_path
from tests.ros.deployed import deploy_robot, launch_path
from tests.ros.robot import RenderedRobot
from tests.ros.rosutil import Inbox, Probe, RosEnv, RosProcess, wait_until


@dataclass(frozen=True)
class RecordedDrive:
    """A bag under ../shared and how tests/ros/bagreplay.py replays it."""

    bag: str
    seconds: float
    replay_args: tuple[str, ...] = ()


COMPROBO22 = RecordedDrive("data/bags/comprobo22_macfirst_floor_take_2", 46.2)
"""A real TurtleBot4 in a building's first floor: /scan (rplidar_link), /odom, /tf, /tf_static."""
# No /tf in it: odom -> base_footprint from /odom as the base driver would, and the fixed frames of
# nav2_bringup's urdf/turtlebot3_waffle.urdf (base_joint 53-56, scan_joint 202-205) as
# robot_state_publisher would.
TURTLEBOT3 = RecordedDrive(
    "data/bags/fuse_turtlebot3-converted_mcap_zstd",
    91.4,
    (
        *("--odom-tf", "--static-tf", "base_footprint", "base_link", "0", "0", "0.010"),
        *("--static-tf", "base_link", "base_scan", "-0.064", "0", "0.122"),
    ),
)
"""The fuse tutorial's simulated TurtleBot3: /scan (base_scan, 5 Hz), /odom, /imu, /joint_states."""
BAG, BAG_SECONDS = COMPROBO22.bag, COMPROBO22.seconds


@dataclass(frozen=True)
class RealRobot:
    """The robot deployed for the replay (:func:`.deployed.deploy_robot`) and the tools its processes get."""

    deployed: RenderedRobot
    tools: Path
    drive: RecordedDrive = COMPROBO22

    @property
    def spec(self) -> dict[str, Any]:
        return self.deployed.spec

    @property
    def spec_path(self) -> Path:
        return self.deployed.spec_path

    @property
    def maps(self) -> Path:
        return self.deployed.maps

    @property
    def slam_yaml(self) -> Path:
        """Where the deploy put slam.yaml (the launch files open it there)."""
        return launch_path(self.deployed, "config/slam.yaml")

    def map_update_interval(self) -> float:
        """The rendered slam.yaml's map_update_interval: graph_visualization comes this often."""
        doc = yaml.safe_load(self.slam_yaml.read_text())
        return float(doc["slam_toolbox"]["ros__parameters"]["map_update_interval"])

    def env(self, extra: dict[str, str] | None = None) -> dict[str, str]:
        """What a mapkeeper or ros2 process of this robot gets on top of the session's ROS environment."""
        env = {
            "PYTHONPATH": f"{REPO}:{os.environ.get('PYTHONPATH', '')}",
            # no systemd units here, and other sessions' slam_toolbox processes are not this robot's
            "MAPKEEPER_SYSTEMCTL": str(self.tools / "idle"),
            "MAPKEEPER_PGREP": str(self.tools / "idle"),
        }
        env.update(extra or {})
        return env


def real_robot(tmp: Path, drive: RecordedDrive = COMPROBO22, **keeping: Any) -> RealRobot:
    """A robot before its first map that drives ``drive``, deployed with the rclpy backend and ``keeping``
    overrides, and use_sim_time in its slam.yaml."""
    shared_path(drive.bag)  # skips before anything starts when the drive is absent
    patch = {"services": {"supervisor_backend": "ros2"}, "keeping": keeping}
    robot = RealRobot(deploy_robot(tmp, patch, mask=None, kept=False), tmp / "tools", drive)
    slam = robot.slam_yaml
    text = slam.read_text()
    assert "  ros__parameters:\n" in text
    slam.write_text(text.replace("  ros__parameters:\n", "  ros__parameters:\n    use_sim_time: true\n", 1))
    robot.tools.mkdir()
    (robot.tools / "idle").write_text("#!/bin/sh\nexit 1\n")
    (robot.tools / "idle").chmod(0o755)
    return robot


def mapkeeper(ros: RosEnv, robot: RealRobot, verb: str, *extra: str, env: dict[str, str] | None = None) -> RosProcess:
    """``mapkeeper VERB --spec ... --maps-dir ...`` with the rclpy backend, in its own process group."""
    argv = [sys.executable, "-m", "mapkeeper", verb, "--spec", str(robot.spec_path), "--maps-dir", str(robot.maps)]
    return ros.start([*argv, *extra], f"mapkeeper-{verb}", env=robot.env(env))


def kept_node(ros: RosEnv, probe: Probe, robot: RealRobot) -> RosProcess:
    """map_and_localization_slam_toolbox_node as the rendered nav.launch.py starts it (safe order), once an
    earlier /slam_toolbox left the ROS graph (a client still matched to the departing node's services
    loses its first request to the new one)."""
    probe.wait_gone({"/slam_toolbox"})
    pose = str(robot.spec["topics"]["pose"])
    argv = ["ros2", "run", "slam_toolbox", "map_and_localization_slam_toolbox_node", "--ros-args"]
    argv += ["-r", "__node:=slam_toolbox", "--params-file", str(robot.slam_yaml), "-p", "mode:=localization"]
    argv += ["-r", f"pose:={pose}"]
    return ros.start(argv, "kept-node", env=robot.env())


def crash(proc: RosProcess) -> None:
    """SIGKILL the node's whole process group: what a segfault or the OOM killer does."""
    os.killpg(proc.pid, signal.SIGKILL)
    proc.popen.wait(timeout=30)
    proc.stop()  # the group is gone: this only closes its log


def replay(
    ros: RosEnv,
    robot: RealRobot,
    *,
    start: float = 0.0,
    duration: float | None = None,
    rate: float = 1.0,
    skip: Sequence[str] = ("/cmd_vel",),
) -> RosProcess:
    """tests/ros/bagreplay.py on the robot's drive; returns once its publishers exist."""
    bag = shared_path(robot.drive.bag)
    argv = [sys.executable, "-m", "tests.ros.bagreplay", str(bag), "--rate", str(rate), "--start", str(start)]
    argv += robot.drive.replay_args
    if duration is not None:
        argv += ["--duration", str(duration)]
    for topic in skip:
        argv += ["--skip", topic]
    proc = ros.start(argv, "replay", env=robot.env())
    wait_until(lambda: "REPLAY start" in proc.log() or not proc.alive(), 60, "the replay to start")
    assert proc.alive(), proc.log()
    return proc


def replay_done(proc: RosProcess, timeout: float) -> None:
    wait_until(lambda: "REPLAY done" in proc.log(), timeout, "the end of the replayed drive")


def map_the_drive(ros: RosEnv, probe: Probe, robot: RealRobot, graph: Inbox | None = None) -> str:
    """``mapkeeper mapper`` through the whole replayed drive, stopped with SIGINT (it then keeps the first
    map); its output, once its slam_toolbox left the ROS graph (a client matched to the departing node's
    services would lose its first request to the next one). AssertionError with the output's end when it
    does not exit 0.

    ``graph`` (a graph_visualization inbox): SIGINT only once a message arrived more than
    map_update_interval after the drive ended, so that its last message shows the graph that is kept.
    """
    mapper = mapkeeper(ros, robot, "mapper", "--wait", "120")
    wait_until(lambda: "process started with pid" in mapper.log() or not mapper.alive(), 60, "slam.launch.py")
    drive = replay(ros, robot)
    replay_done(drive, robot.drive.seconds * 3 + 60)
    assert mapper.alive(), mapper.log()[-3000:]
    wait_until(lambda: "mapping: /map received" in mapper.log(), 30, "the mapper's go-ahead")
    if graph is not None:
        settled = time.monotonic() + robot.map_update_interval() + 0.5
        wait_until(lambda: graph.items and graph.items[-1][0] > settled, 30, "the graph after the drive")
    mapper.popen.send_signal(signal.SIGINT)
    code = mapper.popen.wait(timeout=120)
    log = mapper.log()
    mapper.stop()  # closes its log (the process is gone already)
    drive.stop()
    assert code == 0, log[-3000:]
    probe.wait_gone({"/slam_toolbox"})
    return log


class FakeDriver:
    """The base driver's state topic (std_msgs/String JSON), published at 2 Hz from the probe's node."""

    def __init__(self, probe: Probe, topic: str) -> None:
        from std_msgs.msg import String

        self.enabled = False
        self.plugged = False
        self._string = String
        self._pub = probe.node.create_publisher(String, topic, 10)
        self._timer = probe.node.create_timer(0.5, self._tick)
        self._node = probe.node

    def _tick(self) -> None:
        self._pub.publish(self._string(data=json.dumps({"enabled": self.enabled, "plugged": self.plugged})))

    def close(self) -> None:
        self._node.destroy_timer(self._timer)
        self._node.destroy_publisher(self._pub)


def statuses(probe: Probe, topic: str) -> Any:
    """An inbox of the supervisor's status records (JSON strings, latched)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    return probe.subscribe(String, topic, qos)


def last_status(inbox: Any) -> dict[str, Any]:
    items = list(inbox.items)
    if not items:
        return {}
    record: dict[str, Any] = json.loads(items[-1][1].data)
    return record


def wait_status(inbox: Any, pred: Any, timeout: float, what: str) -> dict[str, Any]:
    """The first status record (from now on, or the latest) for which pred holds."""

    def check() -> dict[str, Any] | None:
        rec = last_status(inbox)
        return rec if rec and pred(rec) else None

    try:
        found: dict[str, Any] = wait_until(check, timeout, what)
    except AssertionError as exc:
        raise AssertionError(f"{exc}; last status {last_status(inbox)}") from None
    return found
