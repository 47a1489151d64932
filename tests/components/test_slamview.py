"""The rules both backends share (mapkeeper/components/slamview.py): SetBool answers, pose-to-scan pairing."""

from __future__ import annotations

import math

import pytest

from mapkeeper.components.backend import Pose
from mapkeeper.components.fit import MapIndex, scan_fit
from mapkeeper.components.slamview import StampRing, check_set_bool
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
