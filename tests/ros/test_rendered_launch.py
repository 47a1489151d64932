"""Every rendered launch file under the real `ros2 launch` with the real slam_toolbox 2.6.10 and Nav2 humble (11.1).

The render is put in place as the deploy puts it (tests/ros/deployed.py: absolute paths in the package
folder, a kept map from the store, the keepout mask stamped with its identity) and each launch file is
started by its deployed path, as the units start it, with the synthetic robot (tests/ros/drive.py)
publishing TF, /odom and /scan. Then:

- every Node the file creates joins the graph, no process dies, every lifecycle node becomes active
  (Nav2 under lifecycle_manager_navigation, the keepout servers under lifecycle_manager_keepout);
- every node has exactly the rendered parameters, with their types (rclcpp refuses a value of another
  type than declared and the node dies): slam_toolbox those of slam.yaml and the launch file, each Nav2
  node its block of nav2.yaml, the global costmap also the keepout filter while the mask is served (and
  the local costmap never);
- the topics have the QoS the code assumes: /map TRANSIENT_LOCAL + RELIABLE, the pose VOLATILE (so the
  supervisor's volatile subscriber matches), graph_visualization present, /cmd_vel from the velocity
  smoother;
- a killed node comes back (launch_ros respawn; Nav2's lifecycle manager brings the stack up again).
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import signal
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

rosutil = pytest.importorskip(
    "tests.ros.rosutil", reason="the real-ROS helpers of tests/ros (branch ros: rosutil.py, robot.py, drive.py)"
)

from mapkeeper.schema import load_spec  # noqa: E402
from mapkeeper.schema.nav2 import KEEPOUT_PLUGIN, resolve_nav2  # noqa: E402
from mapkeeper.schema.nav2_nodes import LIFECYCLE_NODES, NODES  # noqa: E402
from tests.ros.deployed import deploy_robot, launch_path  # noqa: E402
from tests.ros.drive import SyntheticRobot  # noqa: E402
from tests.ros.nav import is_active, wait_active  # noqa: E402
from tests.ros.robot import LaunchNode, RenderedRobot, expected_parameters, launch_nodes  # noqa: E402
from tests.ros.rosutil import Probe, RosEnv, RosProcess, parameter_python_value, wait_until  # noqa: E402
from tests.ros.test_rendered_robot import parameter_mismatches  # noqa: E402

pytestmark = pytest.mark.ros

LAUNCH_FILES = ("launch/slam.launch.py", "launch/nav.launch.py", "launch/nav_slam.launch.py")
KEEPOUT_SERVERS = {"/filter_mask_server", "/costmap_filter_info_server"}
UP_S = 90.0
# nav2_bringup's own params/nav2_params.yaml sets these, and Nav2 humble never declares them (rclcpp keeps an
# undeclared override unused): DWB has no `stateful` (nav2_dwb_controller/dwb_core/src/dwb_local_planner.cpp
# 81-110 declare its parameters), and the local costmap's plugins are [voxel_layer, inflation_layer]
# (nav2_params.yaml:196), so its static_layer block is loaded by nothing.
UNDECLARED_IN_STOCK = {
    ("/controller_server", "FollowPath.stateful"),
    ("/local_costmap/local_costmap", "static_layer.plugin"),
    ("/local_costmap/local_costmap", "static_layer.map_subscribe_transient_local"),
}


@pytest.fixture(scope="module")
def deployed(tmp_path_factory: pytest.TempPathFactory) -> RenderedRobot:
    return deploy_robot(tmp_path_factory.mktemp("deployed"))


@dataclass
class Running:
    """A rendered launch file running: its process, the nodes it created, their lifecycle nodes."""

    proc: RosProcess
    nodes: list[LaunchNode]
    lifecycle: list[str]

    def node(self, name: str) -> LaunchNode:
        [node] = [n for n in self.nodes if n.name == name]
        return node


@contextlib.contextmanager
def running(ros: RosEnv, probe: Probe, robot: RenderedRobot, rel: str) -> Iterator[Running]:
    """``ros2 launch <deployed path>`` with the synthetic robot standing, until every node is up."""
    path = launch_path(robot, rel)
    nodes = launch_nodes(robot, path)
    assert nodes, f"{rel} creates no Node"
    bot = SyntheticRobot(probe.node, lambda _t: (0.3, 0.0, math.pi / 2))
    proc = ros.start(["ros2", "launch", path], path.stem)
    want = {n.fqn for n in nodes}
    try:
        wait_until(lambda: want <= probe.graph_nodes(), UP_S, f"the nodes of {rel}: {sorted(want)}")
        services = probe.services()
        lifecycle = [n.fqn for n in nodes if f"{n.fqn}/get_state" in services]
        wait_active(probe, lifecycle, timeout=UP_S)
        yield Running(proc, nodes, lifecycle)
    finally:
        proc.stop()
        bot.stop()
        probe.wait_gone(want)


def _nav2_expected(robot: RenderedRobot, *, keepout: bool) -> dict[str, dict[str, Any]]:
    """Node FQN -> the parameters nav2.yaml (and keepout.yaml for the global costmap) give it."""
    resolved = resolve_nav2(load_spec(robot.spec_path).spec)
    # bt_navigator's two helper nodes are spun only while a navigation runs (nav2_behavior_tree
    # bt_action_server_impl.hpp:83-95: a plain rclcpp::Node, spun by its BT nodes), so nothing answers their
    # parameter services at rest; they read nothing but use_sim_time
    out = {info.fqn: dict(resolved.blocks[info.key]) for info in NODES if not info.key.endswith("_rclcpp_node")}
    if keepout:
        out["/global_costmap/global_costmap"].update(resolved.keepout)
    return out


def _problems(run: Running, probe: Probe, robot: RenderedRobot, *, keepout: bool) -> list[str]:
    """Everything that differs from the render in a running launch file."""
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    log = run.proc.log()
    problems = [line for line in log.splitlines() if "process has died" in line or "InvalidParameterType" in line]
    if not run.proc.alive():
        problems.append(f"ros2 launch exited {run.proc.popen.returncode}")
    names = {n.name for n in run.nodes}
    if "slam_toolbox" in names:
        slam = run.node("slam_toolbox")
        problems += [
            f"/slam_toolbox {p}"
            for p in parameter_mismatches(probe.parameters("/slam_toolbox"), expected_parameters(slam), log)
        ]
        (map_pub,) = [i for i in probe.wait_publisher("/map") if i.node_name == "slam_toolbox"]
        if (map_pub.qos_profile.durability, map_pub.qos_profile.reliability) != (
            DurabilityPolicy.TRANSIENT_LOCAL,
            ReliabilityPolicy.RELIABLE,
        ):
            problems.append(f"/map offered {map_pub.qos_profile}")
        pose = dict(slam.remappings).get("pose", "/pose")
        pose_pubs = [i for i in probe.wait_publisher(pose) if i.node_name == "slam_toolbox"]
        if [i.qos_profile.durability for i in pose_pubs] != [DurabilityPolicy.VOLATILE]:
            problems.append(f"{pose} offered {[i.qos_profile.durability for i in pose_pubs]}")
        probe.wait_publisher("/slam_toolbox/graph_visualization")
    if "controller_server" in names:
        for fqn, want in _nav2_expected(robot, keepout=keepout).items():
            checked = {k: v for k, v in want.items() if (fqn, k) not in UNDECLARED_IN_STOCK}
            problems += [f"{fqn} {p}" for p in parameter_mismatches(probe.parameters(fqn), checked, log)]
        local = probe.parameters("/local_costmap/local_costmap")
        if any(k.startswith("keepout_filter") for k in local):
            problems.append("the local costmap has a keepout filter")
        smoothers = {i.node_name for i in probe.wait_publisher("/cmd_vel")}
        if smoothers != {"velocity_smoother"}:
            problems.append(f"/cmd_vel published by {sorted(smoothers)}, not the velocity smoother alone")
        probe.wait_publisher("/global_costmap/costmap_raw")
    return problems


@pytest.mark.parametrize("rel", LAUNCH_FILES)
def test_every_rendered_launch_file_comes_up_with_the_rendered_parameters(
    ros: RosEnv, probe: Probe, deployed: RenderedRobot, rel: str
) -> None:
    keepout = rel == "launch/nav.launch.py"
    with running(ros, probe, deployed, rel) as run:
        names = {n.name for n in run.nodes}
        if rel != "launch/slam.launch.py":
            assert set(LIFECYCLE_NODES) <= names and "lifecycle_manager_navigation" in names
            assert set(LIFECYCLE_NODES) <= {f.lstrip("/") for f in run.lifecycle}
        assert ({"filter_mask_server", "costmap_filter_info_server"} <= names) == keepout, names
        time.sleep(3.0)  # a node that dies right after activation shows in the log by now
        problems = _problems(run, probe, deployed, keepout=keepout)
        assert problems == [], "\n".join(problems)
        if keepout:
            glob = probe.parameters("/global_costmap/global_costmap")
            assert parameter_python_value(glob["keepout_filter.plugin"]) == ("string", KEEPOUT_PLUGIN)
            wait_until(lambda: "KeepoutFilter: Received filter mask" in run.proc.log(), 30, "the mask in the filter")


def test_navigation_starts_without_a_mask_made_for_another_map(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    robot = deploy_robot(tmp_path, mask="other map")
    with running(ros, probe, robot, "launch/nav.launch.py") as run:
        assert not {n.name for n in run.nodes} & {"filter_mask_server", "costmap_filter_info_server"}
        assert not KEEPOUT_SERVERS & probe.graph_nodes()
        assert _problems(run, probe, robot, keepout=False) == []
        assert not any(k.startswith("keepout_filter") for k in probe.parameters("/global_costmap/global_costmap"))
        assert "navigation starts WITHOUT the keepout mask: the mask" in run.proc.log()
        assert "was made for map room_20200101@0123456789ab" in run.proc.log()


def _pid_of(proc: RosProcess, executable: str) -> int | None:
    """The pid of the launch's child running ``executable`` (from /proc, the launch's own children), if any."""
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
            stat = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if cmd and cmd[0].endswith(executable.encode()) and int(stat[1]) == proc.pid:
            return int(entry.name)
    return None


def _respawned(proc: RosProcess, executable: str, old: int) -> int | None:
    """The pid of a new ``executable`` under the launch, once there is one."""
    pid = _pid_of(proc, executable)
    return pid if pid is not None and pid != old else None


def _answers_active(probe: Probe, fqn: str) -> bool:
    """Whether the node says it is active (a respawned node may not answer while it configures)."""
    try:
        return bool(is_active(probe, fqn))
    except AssertionError:
        return False


def test_a_killed_node_comes_back_and_nav2_comes_up_again(ros: RosEnv, probe: Probe, deployed: RenderedRobot) -> None:
    """Issue 10.6: `ros2 launch` does not exit when a node dies, so the unit never notices; the rendered
    Node actions respawn (launch/actions/execute_local.py 577-590) and the lifecycle manager re-activates
    the respawned server through its broken bond (nav2_lifecycle_manager lifecycle_manager.cpp 424-490)."""
    with running(ros, probe, deployed, "launch/nav.launch.py") as run:
        for executable, fqn in (
            ("controller_server", "/controller_server"),
            ("map_and_localization_slam_toolbox_node", "/slam_toolbox"),
        ):
            old = _pid_of(run.proc, executable)
            assert old is not None, f"no {executable} under ros2 launch"
            os.kill(old, signal.SIGKILL)
            new = wait_until(functools.partial(_respawned, run.proc, executable, old), 30, f"{executable} respawned")
            assert new != old
            probe.wait_node(fqn, timeout=30)
            if fqn == "/controller_server":
                active = functools.partial(_answers_active, probe, fqn)
                wait_until(active, UP_S, "controller_server active again", period=1.0)
        assert run.proc.alive(), "ros2 launch went on"
        assert "process has died" in run.proc.log()
