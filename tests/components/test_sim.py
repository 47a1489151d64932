"""The slam_toolbox 2.6.10 simulator behaves like FIELD_NOTES.md says the real node does, traps included."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mapkeeper.components.backend import MatchType, Pose
from mapkeeper.components.fit import MapIndex, scan_fit
from mapkeeper.components.sim import ARCHIVE_SIGNATURE, SimGraphError, SimParams, SimRobot, SimSlamToolbox, read_graph
from mapkeeper.components.simgraph import pair_tags
from mapkeeper.components.slamview import (
    ADD,
    DELETEALL,
    EDGES_NS,
    LINE_LIST,
    NODES_NS,
    SPHERE,
    GraphCount,
    IncarnationWatch,
    count_graph,
)
from mapkeeper.errors import SlamError

SEED_POSEGRAPH = 4016097
SEED_DATA = 609055


def drive(node: SimSlamToolbox, v: float, w: float, seconds: float, *, stand: bool = False) -> None:
    for _ in range(round(seconds / 0.1)):
        node.robot.move(v, w, 0.1, on_stand=stand)
        node.process_scan()


def room_loop(node: SimSlamToolbox, laps: int = 1) -> None:
    """Round the room like the owner's gamepad drive (0.2 m/s, 0.8 rad/s)."""
    for _ in range(laps):
        for _ in range(4):
            drive(node, 0.2, 0.0, 10.0)
            drive(node, 0.0, 0.8, (math.pi / 2) / 0.8)


def make_map(tmp_path: Path, nodes: int = 160) -> tuple[SimSlamToolbox, str]:
    robot = SimRobot()
    node = SimSlamToolbox(robot, SimParams(), node="async")
    while len(node.nodes) < nodes:
        drive(node, 0.2, 0.1, 1.0)
    base = str(tmp_path / "room")
    assert node.serialize_map(base) == 0
    return node, base


def test_starts_in_mapping_and_ignores_initialpose_until_localization(tmp_path: Path) -> None:
    node = SimSlamToolbox(SimRobot(), SimParams())
    assert node.mode == "mapping", "2.6.10 starts in mapping whatever `mode` says"
    node.publish_initial_pose(Pose(1.0, 1.0, 0.0))
    assert node.ignored_initial_poses == 1
    assert node.estimate() == Pose(0.0, 0.0, 0.0)
    node.set_localization_mode(True)
    node.publish_initial_pose(Pose(1.0, 1.0, 0.0))
    assert node.ignored_initial_poses == 1
    assert node.estimate().distance_to(Pose(1.0, 1.0, 0.0)) < 1e-9


def test_save_map_is_gone_in_localization_and_back_in_mapping(tmp_path: Path) -> None:
    node = SimSlamToolbox(SimRobot(), SimParams())
    node.set_localization_mode(True)
    with pytest.raises(SlamError, match="not available"):
        node.save_map(str(tmp_path / "live"))
    node.set_localization_mode(False)
    assert node.save_map(str(tmp_path / "live")) == 0
    assert (tmp_path / "live.pgm").is_file()
    assert "free_thresh: 0.25" in (tmp_path / "live.yaml").read_text(), "map_saver's 0.25 trap is kept"


def test_serialize_in_localization_writes_nothing_yet_answers_zero(tmp_path: Path) -> None:
    node = SimSlamToolbox(SimRobot(), SimParams())
    node.set_localization_mode(True)
    assert node.serialize_map(str(tmp_path / "room")) == 0
    assert list(tmp_path.iterdir()) == []


def test_graph_sizes_match_the_seeds_first_room_map(tmp_path: Path) -> None:
    """The seed's first room map, 4.0 MB + 0.61 MB, is ~32 nodes of its lidar's 470 readings at real 2.6.10's
    per-node sizes (tests/ros measured about 40 bytes a reading in each file)."""
    _, base = make_map(tmp_path, nodes=32)
    pg = Path(base + ".posegraph").stat().st_size
    data = Path(base + ".data").stat().st_size
    assert abs(pg - SEED_POSEGRAPH) / SEED_POSEGRAPH < 0.01, pg
    assert abs(data - SEED_DATA) / SEED_DATA < 0.01, data
    head = Path(base + ".posegraph").read_bytes()[:40]
    assert head[8:30] == ARCHIVE_SIGNATURE and head[:1] == b"\x16", "22 serialization::archive 17"
    assert head[30:32] == (17).to_bytes(2, "little")


# measured on real 2.6.10 with the rendered slam.yaml (tests/ros/realdrive.py's robot, a synthetic straight
# drive): (max_laser_range, readings) -> (.posegraph at 3, 5, 8 nodes), and the .data at the same counts
REAL_SIZES = {
    (8.0, 360): ((3436178, 3466072, 3510913), (45440, 74798, 118835)),
    (8.0, 720): ((3509618, 3568312, 3656353), (88640, 146798, 234035)),
    (20.0, 360): ((18027218, 18057112, 18101953), (45440, 74798, 118835)),
    (4.0, 360): ((1233538, 1261720, 1303441), (44080, 71726, 112643)),
}


@pytest.mark.parametrize(("reach", "beams"), [(8.0, 360), (8.0, 720), (20.0, 360)])
def test_graph_file_sizes_are_the_real_nodes(reach: float, beams: int) -> None:
    """The fixed block (grids by max_laser_range) and the per-node records of real 2.6.10, within 0.1 %.
    (At 4 m some of the synthetic room's readings were out of range, which the real node stores smaller.)"""
    params = SimParams(max_laser_range=reach, beams=beams)
    posegraph, data = REAL_SIZES[(reach, beams)]
    for n, real_pg, real_data in zip((3, 5, 8), posegraph, data, strict=True):
        assert params.grid_bytes() + n * params.posegraph_node_bytes() == pytest.approx(real_pg, rel=1e-3)
        assert params.data_fixed_bytes() + n * params.data_node_bytes() == real_data
    at4 = SimParams(max_laser_range=4.0, beams=360).grid_bytes() + 3 * SimParams(beams=360).posegraph_node_bytes()
    assert at4 == pytest.approx(REAL_SIZES[(4.0, 360)][0][0], rel=1e-2)


def test_graph_files_grow_with_the_nodes(tmp_path: Path) -> None:
    node, base = make_map(tmp_path, nodes=40)
    small = Path(base + ".posegraph").stat().st_size + Path(base + ".data").stat().st_size
    before = len(node.nodes)
    drive(node, 0.2, 0.0, 10.0)
    added = len(node.nodes) - before
    assert added > 0
    assert node.serialize_map(base) == 0
    big = Path(base + ".posegraph").stat().st_size + Path(base + ".data").stat().st_size
    assert big - small == added * (SimParams().posegraph_node_bytes() + SimParams().data_node_bytes())
    p = SimParams()
    assert Path(base + ".posegraph").stat().st_size == p.grid_bytes() + len(node.nodes) * p.posegraph_node_bytes()
    assert Path(base + ".data").stat().st_size == p.data_fixed_bytes() + len(node.nodes) * p.data_node_bytes()


def test_the_kept_map_node_makes_nodes_by_karto_travel_and_heading() -> None:
    """map_and_localization hands every scan to karto (laserCallback 137-160): a node per 0.2 m or 0.3 rad."""
    node = SimSlamToolbox(SimRobot(), SimParams(minimum_travel_distance=0.2, minimum_travel_heading=0.3))
    start = len(node.nodes)
    drive(node, 0.2, 0.0, 10.0)  # 2 m
    assert len(node.nodes) - start == 10
    drive(node, 0.0, 0.31, 10.0)  # 3.1 rad: a node every 0.31 rad
    assert len(node.nodes) - start == 20
    drive(node, 0.0, 0.0, 30.0)  # standing adds nothing
    assert len(node.nodes) - start == 20


def test_the_async_node_filters_scans_first_no_node_for_turning_on_the_spot() -> None:
    """Measured on real 2.6.10 (async, rendered slam.yaml): 2 m straight at 0.2 m/s makes 6 nodes (the first
    and one per 0.36 m: shouldProcessScan lets a scan through at 0.179 m, karto keeps every second one at
    0.2 m), and 12 s turning on the spot at 0.8 rad/s (on a stand or not) makes none beyond the first."""
    straight = SimSlamToolbox(SimRobot(), SimParams(), node="async")
    drive(straight, 0.2, 0.0, 10.0)
    assert len(straight.nodes) == 6
    for stand in (False, True):
        spin = SimSlamToolbox(SimRobot(), SimParams(), node="async")
        drive(spin, 0.0, 0.8, 12.0, stand=stand)
        assert len(spin.nodes) == 1


def test_a_pose_is_published_only_for_a_processed_scan() -> None:
    """publishPose is called for processed scans only (slam_toolbox_common.cpp 614): a standing robot gets none."""
    node = SimSlamToolbox(SimRobot(), SimParams())
    assert [node.process_scan() for _ in range(20)] == [None] * 20
    node.robot.move(0.25, 0.0, 1.0)
    assert node.process_scan() is not None


def test_spinning_wheels_on_a_stand_add_phantom_nodes() -> None:
    node = SimSlamToolbox(SimRobot(), SimParams())
    drive(node, 0.0, 0.8, 10.0, stand=True)
    phantom = [n for n in node.nodes if n.phantom]
    assert len(phantom) >= 25, "ten seconds of spinning wheels put phantom nodes into the graph"
    assert node.robot.truth == Pose(0.0, 0.0, 0.0)


def test_a_failed_deserialize_only_logs_and_leaves_a_tiny_scratch_graph(tmp_path: Path) -> None:
    node = SimSlamToolbox(SimRobot(), SimParams())
    node.set_localization_mode(True)
    node.deserialize_map(str(tmp_path / "missing"), MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    assert any("failed to load" in line for line in node.logs)
    assert count_graph(node.graph_markers() or []).nodes == 1, "the node's first scan: a scratch graph"


def test_an_empty_pair_only_logs_a_pair_that_is_no_archive_kills_the_node(tmp_path: Path) -> None:
    """As measured on real 2.6.10 (tests/ros/test_supervisor_real.py): empty files are a caught input stream
    error, the node keeps its scratch graph; a text file aborts it (std::length_error, not caught)."""
    node = SimSlamToolbox(SimRobot(), SimParams())
    node.set_localization_mode(True)
    (tmp_path / "empty.posegraph").write_bytes(b"")
    (tmp_path / "empty.data").write_bytes(b"")
    node.deserialize_map(str(tmp_path / "empty"), MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    assert not node.dead and count_graph(node.graph_markers() or []).nodes == 1
    (tmp_path / "text.posegraph").write_bytes(b"not a pose graph\n" * 64)
    (tmp_path / "text.data").write_bytes(b"")
    with pytest.raises(SlamError, match="no answer"):
        node.deserialize_map(str(tmp_path / "text"), MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    assert node.publisher_gids() == [], "dead: gone from the ROS graph"
    assert any("std::length_error" in line for line in node.logs)


def test_a_truncated_pair_does_not_load_a_mismatched_one_does(tmp_path: Path) -> None:
    """A truncated .posegraph fails to load; a .posegraph beside another save's .data loads its own graph,
    as on real 2.6.10 (tests/ros/test_sim_vs_real_start.py: serialization::read checks nothing across)."""
    node, base = make_map(tmp_path, nodes=20)
    pg = Path(base + ".posegraph")
    blob = pg.read_bytes()
    pg.write_bytes(blob[: len(blob) // 2])
    with pytest.raises(SimGraphError, match=r"truncated|input stream"):
        read_graph(base, node.params)
    pg.write_bytes(blob)
    read_graph(base, node.params)
    data = Path(base + ".data").read_bytes()
    drive(node, 0.2, 0.0, 2.0)
    node.serialize_map(base)
    Path(base + ".data").write_bytes(data)  # an older .data beside a newer .posegraph
    loaded = read_graph(base, node.params)
    assert len(loaded.nodes) == len(node.nodes) > 20
    tags = pair_tags(base)
    assert tags[0] != tags[1], "the simulator still knows they are not from one save"
    fresh = SimSlamToolbox(SimRobot(), SimParams())
    fresh.set_localization_mode(True)
    fresh.deserialize_map(base, MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    assert len(fresh.nodes) == len(node.nodes)


def test_a_crash_while_serializing_truncates_the_graph_in_place(tmp_path: Path) -> None:
    node, base = make_map(tmp_path, nodes=30)
    node.crash_next_serialize = True
    with pytest.raises(SlamError, match="died"):
        node.serialize_map(base)
    assert node.dead
    with pytest.raises(SimGraphError):
        read_graph(base, node.params)
    with pytest.raises(SlamError):
        node.set_localization_mode(True)


def test_safe_order_load_at_pose_localizes_without_a_new_node(tmp_path: Path) -> None:
    _, base = make_map(tmp_path, nodes=50)
    robot = SimRobot(truth=Pose(0.5, 0.2, 0.1))
    node = SimSlamToolbox(robot, SimParams())
    node.set_localization_mode(True)
    node.deserialize_map(base, MatchType.LOCALIZE_AT_POSE, Pose(0.55, 0.15, 0.12))
    assert len(node.nodes) == 50
    r = node.process_scan()
    assert r is not None
    pose, fit = r
    assert fit > 0.8
    assert pose.distance_to(robot.truth) < 1e-6, "the matcher pulls the estimate onto the truth"
    assert len(node.nodes) == 50, "localization adds no permanent node"


def test_safe_order_with_a_wrong_start_pose_gives_a_low_fit_and_no_damage(tmp_path: Path) -> None:
    _, base = make_map(tmp_path, nodes=50)
    robot = SimRobot(truth=Pose(0.5, 0.2, 0.1))
    node = SimSlamToolbox(robot, SimParams())
    node.set_localization_mode(True)
    node.deserialize_map(base, MatchType.LOCALIZE_AT_POSE, Pose(1.5, -1.0, 1.0))
    r = node.process_scan()
    assert r is not None
    assert r[1] < 0.5
    assert not any(n.spoiled for n in node.nodes)


def test_seed_order_first_scan_becomes_a_permanent_node_spoiled_by_a_wrong_pose(tmp_path: Path) -> None:
    _, base = make_map(tmp_path, nodes=50)
    good = SimSlamToolbox(SimRobot(truth=Pose(0.5, 0.2, 0.1)), map_file_name=base, map_start_pose=Pose(0.6, 0.1, 0.1))
    assert len(good.nodes) == 51, "the first scan after loading is a permanent node"
    assert not good.nodes[-1].spoiled
    bad = SimSlamToolbox(SimRobot(truth=Pose(0.5, 0.2, 0.1)), map_file_name=base, map_start_pose=Pose(2.0, -1.0, 1.2))
    assert len(bad.nodes) == 51
    assert bad.nodes[-1].spoiled, "a wrong start pose spoils the graph (doubled walls) before any call"
    ignored = SimSlamToolbox(SimRobot(), map_file_name=base)
    assert len(ignored.nodes) == 1, "map_file_name without map_start_pose is ignored"


def test_loop_closures_in_localization_move_nodes_kept_by_the_next_serialize(tmp_path: Path) -> None:
    _, base = make_map(tmp_path, nodes=50)
    node = SimSlamToolbox(SimRobot(), SimParams())
    node.set_localization_mode(True)
    node.deserialize_map(base, MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    before = [n.pose for n in node.nodes]
    drive(node, 0.1, 0.05, 30.0)
    assert node.loop_closure_moves > 0
    node.set_localization_mode(False)
    out = str(tmp_path / "next")
    node.serialize_map(out)
    after = [n.pose for n in read_graph(out, node.params).nodes[:50]]
    assert after != before


def test_the_scan_fit_confirms_the_right_pose_only(tmp_path: Path) -> None:
    node, _ = make_map(tmp_path, nodes=60)
    grid, res, origin = node.occupancy()
    index = MapIndex.build(grid, res, origin)
    room = node.params.room
    here = Pose(0.5, 0.5, 0.3)
    ranges, inc = [], 2 * math.pi / 360
    for k in range(360):  # a perfect lidar in the rectangular room
        a = here.yaw + k * inc
        c, s = math.cos(a), math.sin(a)
        hits = []
        if c > 1e-9:
            hits.append((room.x1 - here.x) / c)
        if c < -1e-9:
            hits.append((room.x0 - here.x) / c)
        if s > 1e-9:
            hits.append((room.y1 - here.y) / s)
        if s < -1e-9:
            hits.append((room.y0 - here.y) / s)
        ranges.append(min(hits))
    kw = {"angle_min": 0.0, "angle_increment": inc, "range_min": 0.12, "range_max": 8.0}
    right = scan_fit(index, here, ranges, **kw)
    wrong = scan_fit(index, Pose(1.0, 0.2, 0.6), ranges, **kw)
    assert right is not None and right > 0.9
    assert wrong is not None and wrong < 0.5
    assert scan_fit(index, here, [math.inf] * 10, **kw) is None


def test_params_come_from_the_spec_like_slam_yaml() -> None:
    from mapkeeper.schema import load_spec
    from tests.helpers import REPO
    from tests.schema.patching import load_patched

    loaded = load_spec(REPO / "specs" / "rosorin.yaml")
    p = SimParams.from_spec(loaded.spec)
    assert (p.max_laser_range, p.minimum_travel_distance, p.minimum_travel_heading) == (8.0, 0.2, 0.3)
    without = load_patched({"slam": {"overrides": {"max_laser_range": None}}})
    assert SimParams.from_spec(without.spec).max_laser_range == 7.94, "derived from lidar.range_max"
    # a copy with other slam settings no longer carries the loaded parameter set (it would be stale)
    stale = loaded.spec.model_copy(update={"slam": without.spec.slam})
    with pytest.raises(RuntimeError, match="not loaded through"):
        SimParams.from_spec(stale)


# ------------------------------------------------------------------ graph markers, restarts (issue 10.5, 10.6)


def test_graph_markers_have_upstreams_shape() -> None:
    """loop_closure_assistant.cpp publishGraph 149-265: DELETEALL, a SPHERE per vertex (ns slam_toolbox, id =
    vertex id), two LINE_LISTs (ns slam_toolbox_edges, ids 0 and 1); nothing at all for an empty graph."""
    node = SimSlamToolbox(SimRobot(), SimParams())
    drive(node, 0.2, 0.0, 5.0)
    markers = node.graph_markers()
    assert markers is not None
    assert markers[0].action == DELETEALL
    spheres = markers[1:-2]
    assert [(m.ns, m.type, m.action, m.color_g) for m in spheres] == [(NODES_NS, SPHERE, ADD, 0.0)] * len(node.nodes)
    assert [m.id for m in spheres] == [n.id for n in node.nodes]
    assert [(m.ns, m.type, m.id) for m in markers[-2:]] == [(EDGES_NS, LINE_LIST, 0), (EDGES_NS, LINE_LIST, 1)]
    assert markers[-2].points == 2 * (len(node.nodes) - 1)
    assert len(markers) == len(node.nodes) + 3
    assert count_graph(markers) == GraphCount(nodes=len(node.nodes), localization=0, markers=len(node.nodes) + 3)
    node.nodes.clear()
    assert node.graph_markers() is None, "an empty graph publishes nothing (publishGraph 155-157)"


def test_a_one_node_scratch_graph_is_four_markers_and_one_node() -> None:
    """Issue 10.5: len(markers) read a failed load's one-node graph as 4, above min_loaded_nodes."""
    node = SimSlamToolbox(SimRobot(), SimParams())
    markers = node.graph_markers()
    assert markers is not None and len(markers) == 4
    assert count_graph(markers).nodes == 1


def test_localization_vertices_are_marked_temporary_capped_and_cleared_by_mapping(tmp_path: Path) -> None:
    """Mapper.cpp AddScanToLocalizationBuffer 2943-2967 (at most scan_buffer_size), loop_closure_assistant.cpp
    188 (color.g 1 for them), ClearLocalizationBuffer on the switch to mapping (map_and_localization.cpp)."""
    _, base = make_map(tmp_path, nodes=50)
    node = SimSlamToolbox(SimRobot(), SimParams(scan_buffer_size=10))
    node.set_localization_mode(True)
    node.deserialize_map(base, MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    drive(node, 0.2, 0.0, 30.0)  # 6 m: 30 vertices' worth of motion
    markers = node.graph_markers()
    assert markers is not None
    count = count_graph(markers)
    assert (count.nodes, count.localization) == (50, 10), "the kept graph's nodes, and the capped buffer"
    loc = [m for m in markers if m.ns == NODES_NS and m.color_g == 1.0]
    assert min(m.id for m in loc) > max(n.id for n in node.nodes), "buffer vertices have the newest ids"
    node.set_localization_mode(False)
    assert count_graph(node.graph_markers() or []).localization == 0
    node.process_scan()
    assert len(node.nodes) == 51, "the last scan was cleared with the buffer: the next scan is a node"


def test_a_killed_node_is_gone_and_comes_back_as_a_new_process_with_a_scratch_graph(tmp_path: Path) -> None:
    _, base = make_map(tmp_path, nodes=50)
    robot = SimRobot()
    node = SimSlamToolbox(robot, SimParams())
    node.set_localization_mode(True)
    node.deserialize_map(base, MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    first = node.publisher_gids()
    assert len(first) == 1
    node.kill()
    assert node.publisher_gids() == [] and node.process_scan() is None and node.graph_markers() is None
    with pytest.raises(SlamError, match="not running"):
        node.set_localization_mode(True)
    node.start()
    assert node.publisher_gids() != first, "a new process has new DDS endpoints"
    assert node.mode == "mapping", "respawned in mapping, whatever the old one was in"
    assert len(node.nodes) == 1, "an empty graph and its first scan: the kept graph is gone with the old process"
    seeded = SimSlamToolbox(SimRobot(), SimParams(), map_file_name=base, map_start_pose=Pose(0.0, 0.0, 0.0))
    seeded.kill()
    seeded.start()
    assert len(seeded.nodes) == 51, "a seed-order launch loads map_file_name again at its start pose"


def test_incarnation_watch_tells_gone_back_and_restarted() -> None:
    w = IncarnationWatch()
    assert w.update([]) is None, "not seen yet"
    assert w.update([b"a"]) is None, "the first node is the baseline"
    assert w.update([b"a"]) is None
    assert w.update([]) == "gone"
    assert w.update([]) is None
    assert w.update([b"a"]) == "back"
    assert w.update([b"a", b"b"]) == "restarted", "the old endpoint may linger for its DDS lease"
    assert w.update([b"b"]) is None
    assert w.update([b"c"]) == "restarted"
