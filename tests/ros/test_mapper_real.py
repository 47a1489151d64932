"""Issue 11.2 with the rclpy backend: `mapkeeper mapper` against real slam_toolbox 2.6.10 and a real drive.

The comprobo22 TurtleBot4 drive and the fuse TurtleBot3 drive (tests/ros/realdrive.py) are replayed at 1x
with /clock to the async node that the deployed slam.launch.py starts (the mapper runs `ros2 launch
<workspace>/src/rosorin_base/launch/slam.launch.py` itself); on SIGINT the mapper keeps the graph through
the store's save transaction (serialize_map, slam_toolbox_common.cpp 690-711; save_map, map_saver.cpp
46-70): the original, and the kept graph (none was kept). The pair is a real 2.6.10 Boost archive that a
fresh node loads with every node the mapping node had.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mapkeeper.maps import load_map
from mapkeeper.store import MapStore
from tests.ros.realdrive import COMPROBO22, TURTLEBOT3, RecordedDrive, map_the_drive, mapkeeper, real_robot, replay
from tests.ros.rosutil import Probe, RosEnv
from tests.ros.slam import NODE, RealSlam, node_markers

pytestmark = pytest.mark.ros

# boost::archive::binary_oarchive's header: a length-prefixed "serialization::archive", then its version
START_AT_FIRST_NODE = 1  # slam_toolbox/srv/DeserializePoseGraph.srv
ARCHIVE = b"\x16\x00\x00\x00\x00\x00\x00\x00serialization::archive"


def store_of(maps: Path) -> MapStore:
    return MapStore(maps, original="room_20260928", live_formats=("pgm", "png"))


@pytest.mark.parametrize("drive", [COMPROBO22, TURTLEBOT3], ids=["comprobo22", "turtlebot3"])
def test_mapper_keeps_a_real_first_map(ros: RosEnv, probe: Probe, tmp_path: Path, drive: RecordedDrive) -> None:
    from visualization_msgs.msg import MarkerArray

    robot = real_robot(tmp_path, drive)
    graph = probe.subscribe(MarkerArray, f"{NODE}/graph_visualization", 10)
    try:
        log = map_the_drive(ros, probe, robot, graph)
        mapped = len(node_markers(graph.items[-1][1]))
    finally:
        graph.unsubscribe()
    assert "Traceback" not in log
    store = store_of(robot.maps)
    kept = store.kept_version()
    assert kept is not None and kept.why == "first map"
    assert store.verify() == []
    for name in ("room_20260928.posegraph", "room_20260928.data", "room.posegraph", "room.data"):
        head = (robot.maps / name).read_bytes()[: len(ARCHIVE)]
        assert head == ARCHIVE, f"{name} is not a Boost binary archive: {head!r}"
    pg = (robot.maps / "room.posegraph").stat().st_size
    data = (robot.maps / "room.data").stat().st_size
    print(f"MEASURED real_first_map {drive.bag} posegraph {pg} bytes, data {data} bytes")
    assert pg > 3_000_000, "the correlation grids of max_laser_range 8 m alone are about 3 MB"
    # the kept pair loads into a fresh real node (deserializePoseGraphCallback, slam_toolbox_common.cpp
    # 782-840; START_AT_FIRST_NODE) with every node the mapping node had at the end
    fresh = RealSlam.start(ros, probe, robot.slam_yaml, cwd=robot.maps)
    try:
        fresh.deserialize(robot.maps / "room", START_AT_FIRST_NODE, (0.0, 0.0, 0.0))
        loaded = fresh.node_count()
    finally:
        fresh.stop()
    print(f"MEASURED real_first_map {drive.bag} nodes {mapped} mapped, {loaded} loaded into a fresh node")
    assert mapped >= 20, "a drive of 46 s or more makes a graph of many nodes"
    assert loaded == mapped
    live = load_map(robot.maps / "room_20260928.yaml")
    assert live.data.size > 10_000
    assert "free_thresh: 0.196" in (robot.maps / "room_20260928.yaml").read_text()


def test_mapper_refuses_while_another_node_publishes_cmd_vel(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    """Issue 10.11 on the real ROS graph: the replay publishes the drive's recorded /cmd_vel too."""
    robot = real_robot(tmp_path)
    drive = replay(ros, robot, skip=())
    probe.wait_publisher("/cmd_vel")
    mapper = mapkeeper(ros, robot, "mapper")
    code = mapper.popen.wait(timeout=120)
    log = mapper.log()
    mapper.stop()
    assert code == 1, log[-3000:]
    assert "preflight refused" in log and "publish /cmd_vel (/bag_replay)" in log, log[-3000:]
    assert "async_slam_toolbox_node" not in log, "nothing was launched"
    assert not list(robot.maps.iterdir()), "nothing written"
    drive.stop()
