"""The CURRENT rendered robot (specs/rosorin.yaml) on the real slam_toolbox 2.6.10 and Nav2 nodes.

- slam.yaml loads into map_and_localization_slam_toolbox_node and async_slam_toolbox_node without a
  parameter type exception (rclcpp declare_parameter throws InvalidParameterTypeException on a type
  mismatch and the node dies), and every rendered parameter reads back with its value and type;
- the services the supervisor calls exist (slam_toolbox_common.cpp setROSInterfaces: serialize_map,
  deserialize_map; experimental/slam_toolbox_map_and_localization.cpp: set_localization_mode);
- /map is offered TRANSIENT_LOCAL + RELIABLE (slam_toolbox_common.cpp: sst_ with
  QoS(KeepLast(1)).transient_local().reliable()), the pose VOLATILE (pose_pub_ with depth 10) and
  graph_visualization exists (loop_closure_assistant.cpp marker_publisher_, QoS(1));
- every rendered *.launch.py (whatever the render produces) starts under ``ros2 launch``: no process
  dies, every Node it creates joins the graph, every lifecycle node it starts becomes active, and its
  slam_toolbox node has the launch file's parameters.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tests.ros.drive import SyntheticRobot
from tests.ros.nav import is_active
from tests.ros.robot import RenderedRobot, expected_parameters, launch_nodes
from tests.ros.rosutil import Probe, RosEnv, parameter_python_value, wait_until
from tests.ros.slam import NODE, RealSlam

pytestmark = pytest.mark.ros

SLAM_SERVICES = ("serialize_map", "deserialize_map")
SETTLE_S = 5.0


def _ptype(value: Any) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int):
        return "integer"
    if isinstance(value, float):
        return "double"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list) and value:
        return _ptype(value[0]) + "_array"
    raise AssertionError(f"no ROS parameter type for {value!r}")


# Parameters the executable's main() reads on a temporary node named slam_toolbox before the real
# one exists (experimental/slam_toolbox_map_and_localization_node.cpp, slam_toolbox_async_node.cpp:
# stack_size_to_use), so the running node never declares them; the main() logs the value instead.
READ_BY_MAIN = {"stack_size_to_use": "Node using stack size {}"}


def parameter_mismatches(declared: dict[str, Any], expected: dict[str, Any], log: str) -> list[str]:
    """Rendered parameters the node does not have with the same type and value."""
    problems = []
    for name, want in sorted(expected.items()):
        if name in READ_BY_MAIN:
            if READ_BY_MAIN[name].format(want) not in log:
                problems.append(f"{name}: rendered {want!r}, the node did not log {READ_BY_MAIN[name].format(want)!r}")
            continue
        if name not in declared:
            problems.append(f"{name}: rendered {want!r} but the node does not declare it")
            continue
        ptype, got = parameter_python_value(declared[name])
        if ptype != _ptype(want) or got != want:
            problems.append(f"{name}: rendered {want!r} ({_ptype(want)}), node has {got!r} ({ptype})")
    return problems


@pytest.fixture
def slam_node(ros: RosEnv, probe: Probe, robot: RenderedRobot, request: pytest.FixtureRequest) -> Iterator[RealSlam]:
    """A slam_toolbox executable (the parameter) with the rendered slam.yaml, after its first scan.

    min_laser_range and max_laser_range are declared only when the first scan of a frame arrives
    (src/laser_utils.cpp:105 and :145 in LaserAssistant::toLaserMetadata, called from
    SlamToolbox::getLaser, src/slam_toolbox_common.cpp:379), and so is their type checked: the node
    has to see a scan before its parameters say everything.
    """
    bot = SyntheticRobot(probe.node, lambda _t: (0.3, 0.0, math.pi / 2))
    slam = RealSlam.start(ros, probe, robot.out / "config" / "slam.yaml", executable=request.param)
    try:
        wait_until(lambda: slam.node_count() or None, 40, "the first scan processed")
        yield slam
        assert slam.proc.alive(), slam.proc.log()
    finally:
        slam.stop()
        bot.stop()


@pytest.mark.parametrize(
    "slam_node", ["map_and_localization_slam_toolbox_node", "async_slam_toolbox_node"], indirect=True
)
def test_slam_yaml_loads_with_every_value_and_type(slam_node: RealSlam, probe: Probe, robot: RenderedRobot) -> None:
    rendered = robot.config("slam.yaml")["slam_toolbox"]["ros__parameters"]
    declared = probe.parameters(NODE)
    assert parameter_mismatches(declared, rendered, slam_node.proc.log()) == []
    assert "InvalidParameterTypeException" not in slam_node.proc.log()


@pytest.mark.parametrize("slam_node", ["map_and_localization_slam_toolbox_node"], indirect=True)
def test_kept_map_node_services_and_qos(slam_node: RealSlam, probe: Probe) -> None:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    for name in (*SLAM_SERVICES, "set_localization_mode"):
        assert slam_node.has_service(name), name
    (map_pub,) = [i for i in probe.wait_publisher("/map") if i.node_name == "slam_toolbox"]
    assert map_pub.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert map_pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    (pose_pub,) = [i for i in probe.wait_publisher("/pose") if i.node_name == "slam_toolbox"]
    assert pose_pub.qos_profile.durability == DurabilityPolicy.VOLATILE
    assert pose_pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    (graph_pub,) = probe.wait_publisher("/slam_toolbox/graph_visualization")
    assert probe.topics()["/slam_toolbox/graph_visualization"] == ["visualization_msgs/msg/MarkerArray"]
    assert graph_pub.qos_profile.durability == DurabilityPolicy.VOLATILE


def _pose_qos_problems(probe: Probe, node_name: str, topic: str) -> list[str]:
    """The pose must be offered VOLATILE (a TRANSIENT_LOCAL subscriber would never match: ros2.py)."""
    from rclpy.qos import DurabilityPolicy

    pubs = [i for i in probe.node.get_publishers_info_by_topic(topic) if i.node_name == node_name]
    if not pubs:
        return [f"{node_name} publishes no {topic}"]
    return [
        f"{topic} offered {i.qos_profile.durability}"
        for i in pubs
        if i.qos_profile.durability != DurabilityPolicy.VOLATILE
    ]


def check_launch(ros: RosEnv, probe: Probe, robot: RenderedRobot, launch: Path) -> list[str]:
    """Start one rendered launch file with the synthetic robot standing; what went wrong (empty when
    it came up as rendered)."""
    from visualization_msgs.msg import MarkerArray

    nodes = launch_nodes(robot, launch)
    if not nodes:
        return ["creates no Node"]
    before = probe.graph_nodes()
    bot = SyntheticRobot(probe.node, lambda _t: (0.3, 0.0, math.pi / 2))
    graph = probe.subscribe(MarkerArray, f"{NODE}/graph_visualization", 10)
    proc = ros.start(["ros2", "launch", launch], launch.stem, env=robot.env(ros.env))
    problems: list[str] = []
    try:
        want = {n.fqn for n in nodes}
        try:
            wait_until(lambda: want <= probe.graph_nodes(), 40, f"nodes {sorted(want)}")
        except AssertionError as exc:
            problems.append(f"{exc} (present: {sorted(probe.graph_nodes() - before)})")
        if any(n.package == "slam_toolbox" for n in nodes):
            graph.wait(1, timeout=40, what="graph_visualization (the first scan processed)")
        time.sleep(SETTLE_S)
        log = proc.log()
        if "process has died" in log:
            problems.append("a process died: " + " | ".join(line for line in log.splitlines() if "died" in line))
        if not proc.alive():
            problems.append(f"ros2 launch exited {proc.popen.returncode}")
        for node in nodes:
            if probe.offers(node.fqn, "get_state"):
                wait_until(functools.partial(is_active, probe, node.fqn), 30, f"{node.fqn} active")
            if node.package == "slam_toolbox":
                problems += [
                    f"{node.fqn} {p}"
                    for p in parameter_mismatches(probe.parameters(node.fqn), expected_parameters(node), log)
                ]
                for name in SLAM_SERVICES:
                    if not probe.offers(node.fqn, name):
                        problems.append(f"{node.fqn} does not serve {node.fqn}/{name}")
                problems += _pose_qos_problems(probe, node.name, dict(node.remappings).get("pose", "/pose"))
    except AssertionError as exc:
        problems.append(str(exc))
    finally:
        proc.stop()
        graph.unsubscribe()
        bot.stop()
        probe.wait_gone({n.fqn for n in nodes})
    return problems


def test_every_rendered_launch_file_comes_up(ros: RosEnv, probe: Probe, robot: RenderedRobot) -> None:
    files = robot.launch_files()
    assert files, "the render has no launch files"
    results = {f.name: check_launch(ros, probe, robot, f) for f in files}
    assert {name: p for name, p in results.items() if p} == {}


def test_the_kept_map_launch_starts_the_keepout_servers_when_the_mask_exists(
    ros_env: RosEnv, robot: RenderedRobot
) -> None:
    """The render's kept-map launch file (nav.launch.py) includes the keepout servers here (mask present)."""
    names = {n.name for f in robot.launch_files() for n in launch_nodes(robot, f)}
    assert {"filter_mask_server", "costmap_filter_info_server"} <= names
