"""The CURRENT rendered robot (specs/rosorin.yaml) on the real slam_toolbox 2.6.10 and Nav2 nodes.

- slam.yaml loads into map_and_localization_slam_toolbox_node and async_slam_toolbox_node without a
  parameter type exception (rclcpp declare_parameter throws InvalidParameterTypeException on a type
  mismatch and the node dies), and every rendered parameter reads back with its value and type;
- the services the supervisor calls exist (slam_toolbox_common.cpp setROSInterfaces: serialize_map,
  deserialize_map; experimental/slam_toolbox_map_and_localization.cpp: set_localization_mode);
- /map is offered TRANSIENT_LOCAL + RELIABLE (slam_toolbox_common.cpp: sst_ with
  QoS(KeepLast(1)).transient_local().reliable()), the pose VOLATILE (pose_pub_ with depth 10) and
  graph_visualization exists (loop_closure_assistant.cpp marker_publisher_, QoS(1));

Every rendered launch file under ``ros2 launch``, deployed as the deploy puts it (Nav2, the keepout
servers, the parameters of every node, QoS), is test_rendered_launch.py's; the real KeepoutFilter is
test_keepout_real.py's.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest

from tests.ros.drive import SyntheticRobot
from tests.ros.robot import RenderedRobot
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
