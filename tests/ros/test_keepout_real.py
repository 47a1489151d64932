"""The rendered keepout configuration on the real Nav2 humble KeepoutFilter marks exactly the masked cells (11.5).

The render is put in place as a deploy puts it (tests/ros/deployed.py) with the example room's mask
stamped for the kept map, and nav.launch.py's own Node actions are taken as the launch file creates them
(tests/ros/robot.py launch_nodes: the file runs, its keepout check included): the planner_server with its
rendered parameter files (config/nav2.yaml, then config/keepout.yaml, which adds the filter to the global
costmap in its process), filter_mask_server, costmap_filter_info_server and lifecycle_manager_keepout,
each started with exactly those arguments. A map_server serves maps/example_room.yaml on /map (in
navigation slam_toolbox does; here the map must be the mask's) and static TF places the robot.

Expected on /global_costmap/costmap_raw (nav2_msgs/Costmap), cell by cell: LETHAL (254) exactly where the
map is occupied or the mask is 100. The static layer marks occupied cells LETHAL, inflation writes at most
INSCRIBED (253) around them, and KeepoutFilter::process (nav2_costmap_2d plugins/costmap_filters/
keepout_filter.cpp 183-320) runs after the layers and writes the mask's cost (Costmap2D of the
OccupancyGrid scales 0..100 to 0..254). No /scan is published, so the obstacle layer adds nothing.

With the mask stamped for another map the launch file hands the planner only nav2.yaml: the same costmap
then has LETHAL exactly where the map is occupied, even with the mask servers running beside it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

rosutil = pytest.importorskip(
    "tests.ros.rosutil", reason="the real-ROS helpers of tests/ros (branch ros: rosutil.py, robot.py, nav.py)"
)

from mapkeeper.maps import load_map  # noqa: E402
from tests.ros.deployed import EXAMPLE_ROOM, deploy_robot, launch_path  # noqa: E402
from tests.ros.nav import lifecycle_manager, map_server, static_tf, wait_active  # noqa: E402
from tests.ros.robot import LaunchNode, RenderedRobot, launch_nodes, node_argv  # noqa: E402
from tests.ros.rosutil import Probe, RosEnv, RosProcess  # noqa: E402

pytestmark = pytest.mark.ros

LETHAL = 254
KEEPOUT_NODES = ("filter_mask_server", "costmap_filter_info_server", "lifecycle_manager_keepout")


def _latched() -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _nodes(robot: RenderedRobot) -> dict[str, LaunchNode]:
    return {n.name: n for n in launch_nodes(robot, launch_path(robot, "launch/nav.launch.py"))}


def _start_global_costmap(ros: RosEnv, probe: Probe, planner: LaunchNode) -> RosProcess:
    """The example room on /map, the robot placed by static TF, the planner as the launch file starts it."""
    static_tf(ros, "map", "odom")
    static_tf(ros, "odom", "base_link")
    map_server(ros, EXAMPLE_ROOM)
    lifecycle_manager(ros, "lifecycle_manager_map", ["map_server"])
    proc = ros.start(node_argv(planner), "planner_server")
    lifecycle_manager(ros, "lifecycle_manager_planner", ["planner_server"])
    return proc


def _lethal(msg: Any) -> Any:
    m = msg.metadata
    return np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(m.size_y, m.size_x) == LETHAL


def _wait_for_lethal(probe: Probe, expected: Any, planner: RosProcess) -> Any:
    """The first costmap_raw whose LETHAL cells are exactly ``expected`` (AssertionError with the difference)."""
    from nav2_msgs.msg import Costmap

    inbox = probe.subscribe(Costmap, "/global_costmap/costmap_raw", _latched())
    try:
        return inbox.wait_for(
            lambda m: _lethal(m).shape == expected.shape and bool((_lethal(m) == expected).all()),
            timeout=60,
            what="a costmap_raw with exactly the expected lethal cells",
        )
    except AssertionError:
        last = inbox.items[-1][1] if inbox.items else None
        if last is None:
            detail = "no costmap_raw"
        elif _lethal(last).shape != expected.shape:
            detail = f"costmap shape {_lethal(last).shape}, map shape {expected.shape}"
        else:
            got = _lethal(last)
            detail = f"{int((got & ~expected).sum())} unexpected lethal cells, {int((expected & ~got).sum())} missing"
        raise AssertionError(f"{detail}; planner log: {planner.log()[-2000:]}") from None
    finally:
        inbox.unsubscribe()


def _room_and_mask(robot: RenderedRobot) -> tuple[Any, Any]:
    grid = load_map(EXAMPLE_ROOM)
    mask = load_map(robot.maps / f"{robot.spec['maps']['live']}_keepout.yaml")
    assert mask.data.shape == grid.data.shape and mask.origin == grid.origin
    occupied = np.asarray(grid.data) >= 100
    masked = np.round(np.asarray(mask.data, dtype=float) * 254 / 100) == LETHAL
    assert (masked & ~occupied).sum() > 0, "the mask adds nothing beyond the map's walls"
    return occupied, masked


def test_the_rendered_keepout_marks_exactly_the_masked_cells_lethal(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    robot = deploy_robot(tmp_path)
    nodes = _nodes(robot)
    assert set(KEEPOUT_NODES) <= set(nodes), "nav.launch.py serves the stamped mask"
    planner = nodes["planner_server"]
    config = robot.spec["robot"]["workspace"] + "/src/rosorin_base/config"
    assert planner.parameters == (f"{config}/nav2.yaml", f"{config}/keepout.yaml")
    for name in KEEPOUT_NODES:
        ros.start(node_argv(nodes[name]), name)
    proc = _start_global_costmap(ros, probe, planner)
    wait_active(probe, ["/map_server", "/filter_mask_server", "/costmap_filter_info_server", "/planner_server"])
    occupied, masked = _room_and_mask(robot)
    raw = _wait_for_lethal(probe, occupied | masked, proc)
    assert (raw.metadata.size_x, raw.metadata.size_y) == (occupied.shape[1], occupied.shape[0])
    assert "KeepoutFilter: Received filter mask" in proc.log()
    print(f"MEASURED keepout_lethal_cells {int(masked.sum())} masked, {int((masked & ~occupied).sum())} beyond walls")


def test_a_mask_made_for_another_map_reaches_no_costmap(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    robot = deploy_robot(tmp_path, mask="other map")
    nodes = _nodes(robot)
    assert not set(KEEPOUT_NODES) & set(nodes), "nav.launch.py starts no keepout server for it"
    planner = nodes["planner_server"]
    assert len(planner.parameters) == 1 and str(planner.parameters[0]).endswith("/config/nav2.yaml")
    # the servers started anyway (as a leftover would be): the global costmap has no filter to read them
    served = deploy_robot(tmp_path / "served")
    for name in KEEPOUT_NODES:
        ros.start(node_argv(_nodes(served)[name]), name)
    proc = _start_global_costmap(ros, probe, planner)
    wait_active(probe, ["/map_server", "/filter_mask_server", "/planner_server"])
    occupied, _ = _room_and_mask(robot)
    _wait_for_lethal(probe, occupied, proc)
    assert "KeepoutFilter" not in proc.log()
