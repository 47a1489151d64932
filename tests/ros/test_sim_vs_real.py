"""Issue 11.4: what the simulator (mapkeeper/components/sim.py) claims, measured on real slam_toolbox 2.6.10.

This module: a live kept-map node (map_and_localization_slam_toolbox_node, the CURRENT rendered
slam.yaml) that mapped a loop of the synthetic room (tests/ros/mapping.py); test_sim_vs_real_start.py
has the claims about a node's start and about graphs it cannot read. Each test asserts what the real
node does and, where the simulator models the same behaviour, that the simulator agrees. A difference
found here was fixed in the simulator (components, from these measurements); the tests keep the two
in step. The measured values are printed (``MEASURED name value``, pytest -s) and
tabulated in tests/ros/README.md.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

from mapkeeper.components.sim import SimParams, SimRobot, SimSlamToolbox
from mapkeeper.components.slamview import GraphMarker, count_graph
from tests.ros.mapping import BEAMS, LOOP, Drive, measured, run_drive
from tests.ros.robot import RenderedRobot
from tests.ros.rosutil import Probe, RosEnv, wait_until
from tests.ros.slam import DELETEALL, LINE_LIST, SPHERE, node_markers

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def drive(module_ros: RosEnv, probe: Probe, robot: RenderedRobot) -> Iterator[Drive]:
    with run_drive(module_ros, probe, robot, LOOP, (0.15, 0.4, 0.7, 1.0)) as d:
        yield d


# ------------------------------------------------------------------------------------ graph marker


def test_graph_visualization_shape(drive: Drive) -> None:
    """DELETEALL, one SPHERE per node (ns slam_toolbox, id = vertex id), then two LINE_LISTs
    (ns slam_toolbox_edges, ids 0 and 1): loop_closure_assistant.cpp publishGraph."""
    msg = drive.slam.next_graph()
    markers = list(msg.markers)
    nodes = node_markers(msg)
    measured("graph_markers", f"{len(markers)} markers for {len(nodes)} nodes")
    assert markers[0].action == DELETEALL
    assert all(m.type == SPHERE for m in nodes) and len(nodes) == len(markers) - 3
    assert [m.id for m in nodes] == sorted(m.id for m in nodes)
    edges = markers[-2:]
    assert [(m.ns, m.type, m.id) for m in edges] == [
        ("slam_toolbox_edges", LINE_LIST, 0),
        ("slam_toolbox_edges", LINE_LIST, 1),
    ]
    assert len(edges[0].points) >= 2 * (len(nodes) - 1)  # at least the chain of sequential edges


def _as_graph_markers(msg: Any) -> list[GraphMarker]:
    return [
        GraphMarker(m.ns, int(m.id), int(m.type), int(m.action), float(m.color.g), len(m.points)) for m in msg.markers
    ]


def test_backend_graph_count_and_simulator_markers_on_a_real_message(drive: Drive) -> None:
    """The rclpy backend counts a real message as the node means it (slamview.count_graph: red SPHEREs
    kept, green localization), and the simulator's graph_markers for as many nodes has its shape."""
    msg = drive.slam.next_graph()
    real = _as_graph_markers(msg)
    count = count_graph(real)
    nodes = node_markers(msg)
    assert (count.nodes, count.localization, count.markers) == (
        sum(1 for m in nodes if m.color.g == 0.0),
        sum(1 for m in nodes if m.color.g == 1.0),
        len(msg.markers),
    )
    assert count.nodes == len(nodes) > 1
    sim = SimSlamToolbox(SimRobot())
    while len(sim.nodes) < count.nodes:
        sim.robot.move(0.25, 0.0, 1.0)
        sim.process_scan()
    sim_markers = sim.graph_markers()
    assert sim_markers is not None

    def shape(markers: list[GraphMarker]) -> list[tuple[str, int, int, float]]:
        return [(m.ns, m.type, m.action, m.color_g) for m in markers]

    assert shape(sim_markers) == shape(real)


# ------------------------------------------------------------------------------------------ /map


def test_map_republished_every_interval_unchanged(drive: Drive, probe: Probe, robot: RenderedRobot) -> None:
    """sim/ros2.py: /map comes again every map_update_interval (5 s rendered), changed or not.

    slam_toolbox_common.cpp publishVisualizations: updateMap() every map_update_interval; updateMap
    publishes only while /map has a subscriber.
    """
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    interval = robot.config("slam.yaml")["slam_toolbox"]["ros__parameters"]["map_update_interval"]
    qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    inbox = probe.subscribe(OccupancyGrid, "/map", qos)
    try:
        inbox.wait(4, timeout=4 * interval + 20, what="/map")
        times = [t for t, _ in inbox.items[:4]]
        msgs = [m for _, m in inbox.items[:4]]
    finally:
        inbox.unsubscribe()
    gaps = [round(b - a, 2) for a, b in itertools.pairwise(times[1:])]
    measured("map_republish_gaps_s", gaps)
    assert all(abs(g - interval) < 1.0 for g in gaps), gaps
    same = [bytes(m.data) == bytes(msgs[1].data) for m in msgs[1:]]
    measured("map_unchanged_standing", same)
    measured("map_size", f"{msgs[-1].info.width}x{msgs[-1].info.height} at {msgs[-1].info.resolution:.3f}")
    assert all(same)


# ------------------------------------------------------------------------------------ graph files


def _rows(drive: Drive) -> list[tuple[int, int, int]]:
    """(nodes, .posegraph bytes, .data bytes) of each snapshot."""
    return [(n, Path(f"{b}.posegraph").stat().st_size, Path(f"{b}.data").stat().st_size) for n, b in drive.snapshots]


def _real_sizes(drive: Drive) -> dict[str, float]:
    """Fixed part and per-node bytes of the real files, and what the .posegraph gained beyond its nodes.

    The .posegraph per node is the smallest growth per node between two snapshots: on top of it, the
    file holds each scan matcher's state of its last search (karto Mapper.h ScanMatcher::serialize
    writes a dummy m_pPoseResponse of |x poses| * |y poses| * angles entries, and m_pGridLookup), which
    jumps once the loop-closure matcher has searched.
    """
    rows = _rows(drive)
    (n0, pg0, d0), (n1, _, d1) = rows[0], rows[-1]
    growth = [((pb - pa) / (nb - na), pb - pa, nb - na) for (na, pa, _), (nb, pb, _) in itertools.pairwise(rows)]
    pg_node = min(g for g, _, _ in growth)
    data_node = (d1 - d0) / (n1 - n0)
    return {
        "posegraph_fixed": pg0 - n0 * pg_node,
        "posegraph_node": pg_node,
        "posegraph_beyond_nodes": max(total - pg_node * dn for _, total, dn in growth),
        "data_fixed": d0 - n0 * data_node,
        "data_node": data_node,
    }


def _sim_params(robot: RenderedRobot) -> SimParams:
    """The simulator's size model for the rendered parameters and the synthetic lidar (BEAMS readings)."""
    params = robot.config("slam.yaml")["slam_toolbox"]["ros__parameters"]
    return SimParams(
        max_laser_range=params["max_laser_range"],
        resolution=params["resolution"],
        correlation_search_space_dimension=params["correlation_search_space_dimension"],
        correlation_search_space_resolution=params["correlation_search_space_resolution"],
        loop_search_space_dimension=params["loop_search_space_dimension"],
        loop_search_space_resolution=params["loop_search_space_resolution"],
        beams=BEAMS,
    )


def test_graph_file_sizes_against_node_count(drive: Drive, robot: RenderedRobot) -> None:
    """Real 2.6.10: .data = a record per node (each LocalizedRangeScan keeps its readings as doubles
    plus filtered and unfiltered points: about 40 bytes a reading), exactly linear; .posegraph = a
    fixed part (the scan matchers' correlation grids, sized by max_laser_range) + a record per node +
    the matchers' last-search state (see _real_sizes), so it never shrinks but can jump."""
    rows = _rows(drive)
    measured("graph_sizes(nodes,posegraph,data)", rows)
    assert len({n for n, _, _ in rows}) >= 3, rows
    real = _real_sizes(drive)
    measured("real_sizes", {k: round(v) for k, v in real.items()})
    for (na, pa, da), (nb, pb, db) in itertools.pairwise(rows):
        assert (db - da) / (nb - na) == pytest.approx(real["data_node"], rel=0.01)
        assert pb - pa >= (nb - na) * 0.9 * real["data_node"]
    assert 36 * BEAMS <= real["data_node"] <= 44 * BEAMS
    assert real["posegraph_fixed"] > 1_000_000
    sim = _sim_params(robot)
    measured(
        "sim_sizes",
        {
            "posegraph_fixed": sim.grid_bytes(),
            "posegraph_node": sim.posegraph_node_bytes(),
            "data_node": sim.data_node_bytes(),
        },
    )


def test_simulator_graph_sizes_match_the_real_ones(drive: Drive, robot: RenderedRobot) -> None:
    """The simulator's size model (simgraph.SimParams) for the same parameters and readings."""
    real, sim = _real_sizes(drive), _sim_params(robot)
    assert sim.grid_bytes() == pytest.approx(real["posegraph_fixed"], rel=0.02)
    assert sim.posegraph_node_bytes() == pytest.approx(real["posegraph_node"], rel=0.05)
    assert sim.data_node_bytes() == pytest.approx(real["data_node"], rel=0.01)


# ------------------------------------------------------------------------------------- save_map


def test_save_map_files(drive: Drive, robot: RenderedRobot) -> None:
    """sim: save_map writes NAME.pgm (P5, trinary) + NAME.yaml with free_thresh 0.25 and answers 0."""
    name = robot.maps / "saved" / "room_live"
    name.parent.mkdir()
    code = drive.slam.save_map(name)
    files = sorted(p.name for p in name.parent.iterdir())
    measured("save_map_result", code)
    measured("save_map_files", files)
    assert code == 0
    assert files == ["room_live.pgm", "room_live.yaml"]
    text = (name.parent / "room_live.yaml").read_text()
    measured("save_map_yaml", text.replace("\n", " | "))
    data = yaml.safe_load(text)
    assert data["image"] == "room_live.pgm"
    assert data["mode"] == "trinary"
    assert data["free_thresh"] == 0.25 and data["occupied_thresh"] == 0.65
    head = (name.parent / "room_live.pgm").read_bytes()[:20]
    measured("save_map_pgm_header", head.split(b"\n")[:3])
    assert head.startswith(b"P5\n")
    # the simulator's save of its own graph: the same files and the same keys and thresholds
    sim = SimSlamToolbox(SimRobot())
    sim_name = robot.maps / "sim-saved" / "room_live"
    sim_name.parent.mkdir()
    assert sim.save_map(str(sim_name)) == 0
    assert sorted(p.name for p in sim_name.parent.iterdir()) == files
    sim_data = yaml.safe_load((sim_name.parent / "room_live.yaml").read_text())
    assert sorted(sim_data) == sorted(data)
    assert {k: sim_data[k] for k in ("image", "mode", "negate", "free_thresh", "occupied_thresh")} == {
        k: data[k] for k in ("image", "mode", "negate", "free_thresh", "occupied_thresh")
    }


# ---------------------------------------------------------------------------------- localization


def test_localization_mode_serialize_and_services(drive: Drive, probe: Probe, tmp_path: Path) -> None:
    """sim: in localization serialize_map writes nothing and answers 0; save_map is gone; /initialpose heard.

    map_and_localization.cpp toggleMode(true): /initialpose subscription, map_saver_.reset();
    slam_toolbox_localization.cpp serializePoseGraphCallback logs an error and returns false (rclcpp
    still sends the default response).
    """
    slam = drive.slam
    assert slam.has_service("save_map")
    assert not probe.node.get_publishers_info_by_topic("/initialpose")
    assert not [i for i in probe.node.get_subscriptions_info_by_topic("/initialpose") if i.node_name == "slam_toolbox"]
    slam.set_localization_mode(True)
    wait_until(lambda: not slam.has_service("save_map"), 20, "save_map to go away")
    wait_until(
        lambda: [
            i for i in probe.node.get_subscriptions_info_by_topic("/initialpose") if i.node_name == "slam_toolbox"
        ],
        20,
        "the /initialpose subscription",
    )
    base = tmp_path / "in-localization"
    code = slam.serialize(base)
    written = sorted(p.name for p in tmp_path.iterdir())
    measured("serialize_in_localization", f"result={code} files={written}")
    assert code == 0 and written == []
    slam.set_localization_mode(False)
    wait_until(lambda: slam.has_service("save_map"), 20, "save_map to come back")
    sim = SimSlamToolbox(SimRobot())
    sim.set_localization_mode(True)
    assert sim.serialize_map(str(tmp_path / "sim")) == 0 and not list(tmp_path.iterdir())
