"""Issue 11.5: the CURRENT rendered keepout configuration on the real Nav2 humble keepout filter.

The rendered kept-map launch file's keepout servers (filter_mask_server and
costmap_filter_info_server with config/keepout.yaml, and their lifecycle manager: started here with
exactly the launch file's Node arguments) serve maps/example_room_keepout.yaml as the live map's mask;
a planner_server carries the global costmap (nav2_bringup's default global_costmap parameters plus the
rendered ``global_costmap`` section: filters [keepout_filter] with nav2_costmap_2d::KeepoutFilter) on a
map_server serving maps/example_room.yaml. Expected, cell by cell, on /global_costmap/costmap_raw
(nav2_msgs/Costmap): LETHAL (254) exactly where the map is occupied or the mask is 100.

Why exactly that set: the static layer marks occupied (>= 100) LETHAL; inflation writes at most
INSCRIBED (253) around it; KeepoutFilter::process (plugins/costmap_filters/keepout_filter.cpp) runs
after the layers and writes the mask's cost (Costmap2D(OccupancyGrid) scales 0..100 to 0..254) where
it is higher than the cell's, or where the cell is unknown, and skips unknown mask cells. No /scan is
published, so the obstacle layer adds nothing.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mapkeeper.maps import load_map
from tests.helpers import REPO
from tests.ros.nav import bringup_params, lifecycle_manager, map_server, static_tf, wait_active
from tests.ros.robot import launch_nodes, node_argv, render_robot
from tests.ros.rosutil import Probe, RosEnv

pytestmark = pytest.mark.ros

LETHAL = 254


def _latched() -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def test_keepout_marks_exactly_the_masked_cells_lethal(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    from nav2_msgs.msg import Costmap
    from nav_msgs.msg import OccupancyGrid

    robot = render_robot(tmp_path / "robot")
    rendered = robot.config("keepout.yaml")
    keepout_nodes = [
        n
        for f in robot.launch_files()
        for n in launch_nodes(robot, f)
        if n.package in {"nav2_map_server", "nav2_lifecycle_manager"}
    ]
    names = {n.name for n in keepout_nodes}
    assert {"filter_mask_server", "costmap_filter_info_server"} <= names, names

    room = REPO / "maps" / "example_room.yaml"
    mask_yaml = robot.maps / f"{robot.spec['maps']['live']}_keepout.yaml"
    params = bringup_params(tmp_path, extra={"global_costmap": _merged_global_costmap(tmp_path, rendered)})
    static_tf(ros, "map", "odom")
    static_tf(ros, "odom", "base_link")
    map_server(ros, room)
    lifecycle_manager(ros, "lifecycle_manager_map", ["map_server"])
    for node in keepout_nodes:
        ros.start(node_argv(node), node.name)
    planner = ros.start(
        ["ros2", "run", "nav2_planner", "planner_server", "--ros-args", "--params-file", params], "planner_server"
    )
    lifecycle_manager(ros, "lifecycle_manager_planner", ["planner_server"])
    wait_active(probe, ["/map_server", "/filter_mask_server", "/costmap_filter_info_server", "/planner_server"])

    grid = load_map(room)
    mask = load_map(mask_yaml)
    assert mask.data.shape == grid.data.shape and mask.origin == grid.origin
    occupied = np.asarray(grid.data) >= 100
    masked = np.round(np.asarray(mask.data, dtype=float) * 254 / 100) == LETHAL
    expected = occupied | masked
    keepout_only = masked & ~occupied
    assert keepout_only.sum() > 0, "the mask adds nothing beyond the map's walls"

    raw_inbox = probe.subscribe(Costmap, "/global_costmap/costmap_raw", _latched())
    grid_inbox = probe.subscribe(OccupancyGrid, "/global_costmap/costmap", _latched())
    try:

        def lethal(msg: Any) -> Any:
            m = msg.metadata
            return np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(m.size_y, m.size_x) == LETHAL

        try:
            raw = raw_inbox.wait_for(
                lambda m: lethal(m).shape == expected.shape and bool((lethal(m) == expected).all()),
                timeout=60,
                what="a costmap_raw with exactly the expected lethal cells",
            )
        except AssertionError:
            last = raw_inbox.items[-1][1] if raw_inbox.items else None
            detail = "no costmap_raw" if last is None else _difference(lethal(last), expected)
            log = planner.log()
            raise AssertionError(f"{detail}; filter mask received: {'Received filter mask' in log}") from None
        md = raw.metadata
        assert (md.size_x, md.size_y) == (grid.data.shape[1], grid.data.shape[0])
        assert md.resolution == pytest.approx(grid.resolution)
        assert (md.origin.position.x, md.origin.position.y) == pytest.approx(grid.origin[:2])
        assert "KeepoutFilter: Received filter mask" in planner.log()
        print(f"MEASURED keepout_lethal_cells {int(masked.sum())} masked, {int(keepout_only.sum())} beyond walls")
        # the OccupancyGrid view rescales costs: LETHAL reads 100 there, never 254
        time.sleep(1.5)
        og = grid_inbox.wait(1, timeout=20, what="/global_costmap/costmap")[-1]
        view = np.asarray(og.data, dtype=np.int16).reshape(og.info.height, og.info.width)
        assert (view[keepout_only] == 100).all()
        assert (view != 254).all()
    finally:
        raw_inbox.unsubscribe()
        grid_inbox.unsubscribe()


def _merged_global_costmap(tmp: Path, rendered: dict[str, Any]) -> dict[str, Any]:
    """nav2_bringup's global_costmap section with the rendered one laid over it (as a second params file)."""
    import yaml

    from tests.ros.nav import NAV2_PARAMS

    base = yaml.safe_load(NAV2_PARAMS.read_text())["global_costmap"]["global_costmap"]["ros__parameters"]
    base["use_sim_time"] = False
    base.update(rendered["global_costmap"]["global_costmap"]["ros__parameters"])
    return {"global_costmap": {"ros__parameters": base}}


def _difference(got: Any, want: Any) -> str:
    if got.shape != want.shape:
        return f"costmap shape {got.shape}, map shape {want.shape}"
    return f"{int((got & ~want).sum())} unexpected lethal cells, {int((want & ~got).sum())} expected cells not lethal"
