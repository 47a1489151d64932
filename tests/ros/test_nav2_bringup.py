"""nav2_bringup's humble navigation_launch.py with its default nav2_params.yaml comes up for real.

The base the rendered navigation (issue 10) is checked against: fed by a map_server (the example
room), a static map -> odom transform and the synthetic robot's odom -> base_link, /odom and /scan
(tests/ros/drive.py), every node of the launch file's lifecycle_nodes list
(navigation_launch.py: controller_server, smoother_server, planner_server, behavior_server,
bt_navigator, waypoint_follower, velocity_smoother) becomes active under lifecycle_manager_navigation,
which then reports is_active (nav2_lifecycle_manager lifecycle_manager.cpp isActiveCallback).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tests.helpers import REPO
from tests.ros.drive import SyntheticRobot
from tests.ros.nav import NAVIGATION_LAUNCH, lifecycle_manager, map_server, static_tf, wait_active
from tests.ros.rosutil import Probe, RosEnv

pytestmark = pytest.mark.ros

LIFECYCLE_NODES = [
    "/controller_server",
    "/smoother_server",
    "/planner_server",
    "/behavior_server",
    "/bt_navigator",
    "/waypoint_follower",
    "/velocity_smoother",
]


def test_navigation_launch_brings_every_node_to_active(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    from std_srvs.srv import Trigger

    static_tf(ros, "map", "odom")
    map_server(ros, REPO / "maps" / "example_room.yaml")
    lifecycle_manager(ros, "lifecycle_manager_map", ["map_server"])
    bot = SyntheticRobot(probe.node, lambda _t: (0.0, 0.0, math.pi / 2))
    launch = ros.start(["ros2", "launch", NAVIGATION_LAUNCH], "navigation_launch")
    try:
        wait_active(probe, ["/map_server", *LIFECYCLE_NODES], timeout=90)
        res = probe.call(Trigger, "/lifecycle_manager_navigation/is_active", Trigger.Request(), timeout=20)
        assert res.success, res.message
        assert launch.alive()
        assert "process has died" not in launch.log(), launch.log()[-3000:]
        for action in ("/navigate_to_pose", "/follow_waypoints", "/compute_path_to_pose", "/follow_path"):
            probe.wait_topic(f"{action}/_action/status", timeout=20)
    finally:
        bot.stop()
        code = launch.stop(grace_s=20)
        assert code is not None, "ros2 launch had to be killed"
