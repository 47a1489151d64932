"""The rules both backends share (mapkeeper/components/slamview.py): SetBool answers, pose-to-scan pairing."""

from __future__ import annotations

import math

import pytest

from mapkeeper.components.backend import Pose
from mapkeeper.components.fit import MapIndex, scan_fit
from mapkeeper.components.slamview import Mount, StampRing, StaticTree, check_set_bool
from mapkeeper.errors import SlamError
from tests.components.conftest import mapped_node


def test_set_bool_success_false_is_a_failed_call() -> None:
    """Issue 10.14: std_srvs/SetBool carries success and message; only success=true is done."""
    check_set_bool(True, "", service="/slam_toolbox/set_localization_mode", data=True)
    with pytest.raises(SlamError, match=r"set_localization_mode\(true\) answered success=false: not now"):
        check_set_bool(False, "not now", service="/slam_toolbox/set_localization_mode", data=True)
    with pytest.raises(SlamError, match=r"\(false\) answered success=false$"):
        check_set_bool(False, "", service="/slam_toolbox/set_localization_mode", data=False)


def room_scan(here: Pose, beams: int = 360) -> list[float]:
    """A perfect lidar at ``here`` in the simulator's rectangular room."""
    room = mapped_node().params.room
    out = []
    for k in range(beams):
        a = here.yaw + k * 2 * math.pi / beams
        c, s = math.cos(a), math.sin(a)
        hits = [(room.x1 - here.x) / c if c > 1e-9 else math.inf, (room.x0 - here.x) / c if c < -1e-9 else math.inf]
        hits += [(room.y1 - here.y) / s if s > 1e-9 else math.inf, (room.y0 - here.y) / s if s < -1e-9 else math.inf]
        out.append(min(hits))
    return out


def test_a_pose_is_scored_against_the_scan_that_produced_it_not_the_newest() -> None:
    """Issue 10.14: slam_toolbox stamps the pose with its scan's stamp (slam_toolbox_common.cpp 614, 631); the
    pose of an older scan arrives after newer scans when the node is busy (async queue)."""
    node = mapped_node()
    grid, res, origin = node.occupancy()
    index = MapIndex.build(grid, res, origin)
    kw = {"angle_min": 0.0, "angle_increment": 2 * math.pi / 360, "range_min": 0.12, "range_max": 8.0}
    ring: StampRing[tuple[int, int], list[float]] = StampRing(8)
    path = [Pose(0.2 + 0.25 * i, 0.3, 0.1 * i) for i in range(6)]
    for i, p in enumerate(path):
        ring.put((100, i * 100_000_000), room_scan(p))
    # the pose for scan 2 arrives when scan 5 is the newest
    own = ring.take((100, 200_000_000))
    assert own is not None
    right = scan_fit(index, path[2], own, **kw)
    newest = scan_fit(index, path[2], room_scan(path[5]), **kw)
    assert right is not None and right > 0.9
    assert newest is not None and newest < 0.6, "the newest scan would have called a good pose lost"
    assert ring.take((100, 100_000_000)) is None, "older scans are dropped once a later one was used"
    assert ring.take((100, 200_000_000)) is None
    assert len(ring) == 3
    for i in range(20):
        ring.put((200, i), [])
    assert len(ring) == 8 and ring.take((200, 0)) is None and ring.take((200, 19)) == []


def test_endpoints_on_unknown_cells_neither_confirm_nor_refute_a_pose() -> None:
    """While mapping, the scan sees walls /map shows only after its next update: those endpoints fall on
    unknown cells and must not make a good pose look lost (they did on the real TurtleBot4 drive)."""
    node = mapped_node()
    grid, res, origin = node.occupancy()
    half = grid.copy()
    half[:, half.shape[1] // 2 :] = -1  # the right half of the room not mapped yet
    index = MapIndex.build(half, res, origin)
    kw = {"angle_min": 0.0, "angle_increment": 2 * math.pi / 360, "range_min": 0.12, "range_max": 8.0}
    here = Pose(0.3, 0.4, 0.2)
    right = scan_fit(index, here, room_scan(here), **kw)
    assert right is not None and right > 0.9, right
    wrong = scan_fit(index, Pose(-0.3, -0.9, 0.9), room_scan(here), **kw)
    assert wrong is not None and wrong < 0.5, "endpoints on known free floor refute a wrong pose"
    unknown = MapIndex.build(grid * 0 - 1, res, origin)
    assert scan_fit(unknown, here, room_scan(here), **kw) is None, "nothing known: no score"


@pytest.mark.parametrize("flipped", [False, True])
def test_a_scan_is_scored_from_where_the_lidar_sits_on_the_base(flipped: bool) -> None:
    """The pose is base_frame's; the readings are in the lidar's frame. The comprobo22 TurtleBot4's RPLIDAR sits
    turned 90 deg about z (its /tf_static: base_link -> rplidar_link, q = (0, 0, 0.707, 0.707)); scored as if
    it sat on the base, the real drive's scans fitted 0.03."""
    node = mapped_node()
    grid, res, origin = node.occupancy()
    index = MapIndex.build(grid, res, origin)
    tree = StaticTree()
    half = math.sqrt(0.5)
    if flipped:  # upside down (180 deg about x), then turned 90 deg: q = qz(90) * qx(180)
        tree.add("base_link", "rplidar_link", (0.1, 0.0, 0.14), (half, half, 0.0, 0.0))
    else:
        tree.add("base_link", "rplidar_link", (0.1, 0.0, 0.14), (0.0, 0.0, half, half))
    mount = tree.mount("base_link", "rplidar_link")
    assert mount is not None
    assert (round(mount.x, 6), round(mount.y, 6), round(math.degrees(mount.yaw), 6), mount.flipped) == (
        0.1,
        0.0,
        90.0,
        flipped,
    )
    robot = Pose(0.3, 0.4, 0.2)
    sensor = mount.sensor_pose(robot)
    ranges = room_scan(sensor)  # readings counter-clockwise from the sensor's heading in the floor plane
    if flipped:  # an upside-down lidar reports them clockwise in its own frame
        ranges = [ranges[0], *reversed(ranges[1:])]
    inc = 2 * math.pi / 360
    angle_min, angle_increment = mount.angles(0.0, inc)
    kw = {"range_min": 0.12, "range_max": 8.0}
    right = scan_fit(index, sensor, ranges, angle_min=angle_min, angle_increment=angle_increment, **kw)
    as_if_on_base = scan_fit(index, robot, ranges, angle_min=0.0, angle_increment=inc, **kw)
    assert right is not None and right > 0.9
    assert as_if_on_base is not None and as_if_on_base < 0.5
    assert tree.mount("base_link", "camera") is None, "no static link: not scored"
    assert StaticTree().mount("base_link", "base_link") == Mount()
