"""Issue 11.4, continued: the simulator's claims about a slam_toolbox node's start and failed loads.

Each test starts its own map_and_localization_slam_toolbox_node (CURRENT rendered slam.yaml) next to
the standing synthetic robot; the graph pairs it is asked to load come from a short real drive
(tests/ros/mapping.py), cut or mixed. See test_sim_vs_real.py for the conventions.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.components.backend import MatchType, Pose
from mapkeeper.components.sim import SimRobot, SimSlamToolbox
from mapkeeper.components.slamview import GraphCount, count_graph
from tests.ros.drive import SyntheticRobot, waypoints_path
from tests.ros.mapping import BEAMS, SPEED, TURN, measured, run_drive, standing
from tests.ros.robot import RenderedRobot
from tests.ros.rosutil import Probe, RosEnv, wait_until
from tests.ros.slam import RealSlam, node_markers

pytestmark = pytest.mark.ros

SHORT = [(0.3, 0.0), (0.3, 2.5)]


@pytest.fixture(scope="module")
def pairs(
    module_ros: RosEnv, probe: Probe, robot: RenderedRobot, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """Real pairs the node cannot load as they should be (see _cut_and_mix), from a short drive whose
    node is gone by then."""
    with run_drive(module_ros, probe, robot, SHORT, (0.3, 1.0)) as d:
        (n_a, a), (n_b, b) = d.snapshots
    assert n_b > n_a, d.snapshots
    return {
        **_cut_and_mix(a, b, tmp_path_factory.mktemp("pairs")),
        "mismatched_nodes": n_b,
        "good": b,
        "good_nodes": n_b,
    }


@pytest.fixture
def fresh(ros: RosEnv, probe: Probe, robot: RenderedRobot) -> Iterator[RealSlam]:
    """A kept-map node next to the standing robot, once its first scan is a node."""
    bot = SyntheticRobot(probe.node, standing(), beams=BEAMS)
    slam = RealSlam.start(ros, probe, robot.out / "config" / "slam.yaml")
    try:
        wait_until(lambda: slam.node_count() or None, 30, "the scratch node")
        yield slam
    finally:
        slam.stop()
        bot.stop()


# ----------------------------------------------------------------------------------- the boot race


def test_first_scan_becomes_a_node_before_any_call(ros: RosEnv, probe: Probe, robot: RenderedRobot) -> None:
    """sim: the node's first scan (in mapping, whatever `mode` says) is a permanent node at once."""
    bot = SyntheticRobot(probe.node, standing(), beams=BEAMS)
    slam = RealSlam.start(ros, probe, robot.out / "config" / "slam.yaml", params={"mode": "localization"})
    try:
        first = wait_until(lambda: node_markers(slam.next_graph()) or None, 30, "a graph node")
        time.sleep(6.0)
        later = node_markers(slam.next_graph())
        measured("boot_race_nodes", f"{len(first)} then {len(later)} standing")
        assert len(first) == 1 and len(later) == 1
        assert slam.has_service("save_map"), "started in mapping: save_map exists"
    finally:
        slam.stop()
        bot.stop()
    sim = SimSlamToolbox(SimRobot())
    assert len(sim.nodes) == 1 and sim.mode == "mapping"


def test_save_map_before_any_map(ros: RosEnv, probe: Probe, robot: RenderedRobot, tmp_path: Path) -> None:
    """sim: save_map answers 1 (no map yet) while the graph is empty (map_saver.cpp: RESULT_NO_MAP_RECEIEVD)."""
    slam = RealSlam.start(ros, probe, robot.out / "config" / "slam.yaml")
    try:
        code = slam.save_map(tmp_path / "nomap")
        measured("save_map_without_scans", code)
        assert code == 1
        assert not list(tmp_path.glob("nomap*"))
    finally:
        slam.stop()
    sim = SimSlamToolbox(SimRobot())
    sim.nodes.clear()  # as before its first scan
    assert sim.save_map(str(tmp_path / "simnomap")) == 1


# -------------------------------------------------------------------------------- deserialize fails


def _cut_and_mix(a: Path, b: Path, where: Path) -> dict[str, Path]:
    """From saves a and b (b later, more nodes): missing, truncated (b's .posegraph cut in half, as a
    crash mid-write leaves it), mismatched (b's .posegraph with a's .data)."""
    where.mkdir(parents=True, exist_ok=True)
    truncated = where / "truncated"
    blob = Path(f"{b}.posegraph").read_bytes()
    Path(f"{truncated}.posegraph").write_bytes(blob[: len(blob) // 2])
    Path(f"{truncated}.data").write_bytes(Path(f"{b}.data").read_bytes())
    mismatched = where / "mismatched"
    Path(f"{mismatched}.posegraph").write_bytes(blob)
    Path(f"{mismatched}.data").write_bytes(Path(f"{a}.data").read_bytes())
    return {"missing": where / "absent", "truncated": truncated, "mismatched": mismatched}


def _sim_saves(tmp: Path) -> tuple[Path, Path, int]:
    """Two saves of the simulator: a (its first node), b (after driving 3 m); b's node count."""
    robot = SimRobot()
    writer = SimSlamToolbox(robot)
    writer.serialize_map(str(tmp / "a"))
    for _ in range(12):
        robot.move(0.25, 0.0, 1.0)
        writer.process_scan()
    writer.serialize_map(str(tmp / "b"))
    return tmp / "a", tmp / "b", len(writer.nodes)


def _sim_after_loading(kind: str, tmp: Path) -> tuple[int, int, str]:
    """The simulator's answer to the same pair made from its own saves: (nodes before, after, mode)."""
    a, b, _ = _sim_saves(tmp)
    pairs = _cut_and_mix(a, b, tmp / "sim-pairs")
    sim = SimSlamToolbox(SimRobot())
    before = len(sim.nodes)
    sim.deserialize_map(str(pairs[kind]), MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    return before, len(sim.nodes), sim.mode


def test_deserialize_of_a_missing_pair_keeps_the_scratch_graph(
    pairs: dict[str, Any], fresh: RealSlam, tmp_path: Path
) -> None:
    """sim: a pair the node cannot open is only logged; the node keeps mapping on its scratch graph.

    slam_toolbox_common.cpp deserializePoseGraphCallback: serialization::read fails (serialization.hpp:
    no .posegraph) -> logged, `return true` (809-812), the running mapper stays.
    """
    before = fresh.node_count()
    fresh.deserialize(pairs["missing"], MatchType.LOCALIZE_AT_POSE, (0.0, 0.0, 0.0))
    time.sleep(1.0)
    alive = fresh.proc.alive()
    after = fresh.node_count() if alive else None
    measured("deserialize_missing", f"alive={alive} nodes {before} -> {after}")
    assert alive, fresh.proc.log()[-2000:]
    assert after == before
    assert fresh.has_service("save_map"), "still in mapping"
    assert _sim_after_loading("missing", tmp_path) == (1, 1, "mapping")


def test_deserialize_of_a_truncated_pair_is_refused_and_may_kill_the_node(
    pairs: dict[str, Any], fresh: RealSlam
) -> None:
    """A .posegraph cut in half: boost throws "input stream error" (serialization.hpp:73), the callback
    logs it and returns at slam_toolbox_common.cpp:809-812, and the half-read Mapper and Dataset made at
    806-807 are destroyed there, which segfaults the node in most runs measured here (3 of 4) (the
    service then never answers). Either way nothing of the pair is loaded; this is why the supervisor
    never hands the node a kept pair that differs from its history (runner._kept_damage, tested in
    tests/components/test_runner.py), and the store's guards never keep a pair they could not verify.
    """
    before = fresh.node_count()
    try:
        fresh.deserialize(pairs["truncated"], MatchType.LOCALIZE_AT_POSE, (0.0, 0.0, 0.0))
        answered = True
    except AssertionError:
        answered = False
    time.sleep(1.0)
    log = fresh.proc.log()
    alive = fresh.proc.alive()
    measured("deserialize_truncated", f"answered={answered} alive={alive}")
    assert "Failed to read file: Exception: input stream error" in log, log[-2000:]
    if alive:
        assert answered and fresh.node_count() == before and fresh.has_service("save_map"), "kept its scratch graph"
    else:
        assert "Segmentation fault" in log or "died" in log, log[-2000:]


def test_a_mismatched_pair_is_loaded(pairs: dict[str, Any], fresh: RealSlam) -> None:
    """A .posegraph with the .data of another save: serialization::read checks nothing across the two
    files, so the real node loads the .posegraph's graph (and switches to localization processing)."""
    before = fresh.node_count()
    fresh.deserialize(pairs["mismatched"], MatchType.LOCALIZE_AT_POSE, (0.0, 0.0, 0.0))
    time.sleep(2.0)
    alive = fresh.proc.alive()
    after = fresh.node_count() if alive else None
    measured(
        "deserialize_mismatched",
        f"alive={alive} nodes {before} -> {after} (.posegraph had {pairs['mismatched_nodes']})",
    )
    assert alive, fresh.proc.log()[-2000:]
    assert after is not None and after >= int(str(pairs["mismatched_nodes"]))


def test_simulator_loads_a_mismatched_pair_like_the_real_node(tmp_path: Path) -> None:
    """The simulator with a pair mixed from its own saves: it loads the .posegraph's graph too."""
    before, after, _ = _sim_after_loading("mismatched", tmp_path)
    assert after > before


# ----------------------------------------------------------------------------- loading a good pair


def test_seed_order_first_scan_after_loading_is_a_permanent_node(
    ros: RosEnv, probe: Probe, robot: RenderedRobot, pairs: dict[str, Any], tmp_path: Path
) -> None:
    """sim: started with map_file_name + map_start_pose (the seed's order), the node loads the graph in
    mapping (START_AT_GIVEN_POSE: slam_toolbox_common.cpp loadPoseGraphByParams) and its first scan is
    processed against the nearby nodes and added: the kept graph grows by one node at once."""
    bot = SyntheticRobot(probe.node, standing(), beams=BEAMS)
    slam = RealSlam.start(
        ros,
        probe,
        robot.out / "config" / "slam.yaml",
        params={"map_file_name": str(pairs["good"]), "map_start_pose": "[0.0, 0.0, 0.0]"},
    )
    try:
        time.sleep(3.0)
        first = slam.node_count()
        time.sleep(6.0)
        later = slam.node_count()
        measured("seed_order_nodes", f"kept {pairs['good_nodes']}, after the first scan {first}, standing {later}")
        assert first == later == pairs["good_nodes"] + 1
        assert slam.has_service("save_map"), "in mapping"
    finally:
        slam.stop()
        bot.stop()
    _, b, kept = _sim_saves(tmp_path)
    sim = SimSlamToolbox(SimRobot(), map_file_name=str(b), map_start_pose=Pose(0.0, 0.0, 0.0))
    assert len(sim.nodes) == kept + 1 and sim.mode == "mapping"


def _colours(msg: Any) -> tuple[int, int]:
    """(kept, localization) node markers: loop_closure_assistant.cpp publishGraph colours a vertex green
    (color.g 1) from the first localization vertex's id on, red (0) before."""
    nodes = node_markers(msg)
    return sum(1 for m in nodes if m.color.g == 0.0), sum(1 for m in nodes if m.color.g == 1.0)


def test_safe_order_graph_markers_count_the_localization_buffer(
    ros: RosEnv, probe: Probe, robot: RenderedRobot, pairs: dict[str, Any], tmp_path: Path
) -> None:
    """The safe order: set_localization_mode(true), then deserialize_map(LOCALIZE_AT_POSE) at the start
    pose. The kept graph replaces the scratch one; each scan processed in localization then joins the
    graph as a temporary vertex (karto Mapper::ProcessLocalization, a rolling buffer of
    scan_buffer_size), and graph_visualization shows those too: node markers = kept + buffer."""
    buffer = robot.config("slam.yaml")["slam_toolbox"]["ros__parameters"]["scan_buffer_size"]
    stand_s = 20.0
    drive = waypoints_path(SHORT, SPEED, TURN)
    bot = SyntheticRobot(probe.node, lambda t: drive(max(0.0, t - stand_s)), beams=BEAMS)
    slam = RealSlam.start(ros, probe, robot.out / "config" / "slam.yaml")
    try:
        wait_until(lambda: slam.node_count() or None, 30, "the scratch node")
        slam.set_localization_mode(True)
        slam.deserialize(pairs["good"], MatchType.LOCALIZE_AT_POSE, (0.0, 0.0, 0.0))
        time.sleep(1.0)
        loaded = _colours(slam.next_graph())
        wait_until(lambda: bot.elapsed() > stand_s + float(drive.duration) + 1.0, 120, "the drive")  # type: ignore[attr-defined]
        driven = _colours(slam.next_graph())
        measured(
            "safe_order_markers(kept,localization)",
            f"kept graph {pairs['good_nodes']}: after loading {loaded}, after driving 2.5 m {driven}",
        )
        assert slam.proc.alive()
        assert loaded[0] == driven[0] == pairs["good_nodes"]
        assert 1 <= loaded[1] <= driven[1] <= buffer
        assert not slam.has_service("save_map")
    finally:
        slam.stop()
        bot.stop()
    kept, count = _sim_safe_order_graph_count(tmp_path)
    measured(
        "sim_safe_order_markers(kept,localization)", f"kept {kept}: after loading {(count.nodes, count.localization)}"
    )


def _sim_safe_order_graph_count(tmp: Path) -> tuple[int, GraphCount]:
    """(kept nodes, the simulator's graph_visualization count after the safe-order load and a scan)."""
    _, b, kept = _sim_saves(tmp)
    sim = SimSlamToolbox(SimRobot())
    sim.set_localization_mode(True)
    sim.deserialize_map(str(b), MatchType.LOCALIZE_AT_POSE, Pose(0.0, 0.0, 0.0))
    sim.process_scan()
    markers = sim.graph_markers()
    assert markers is not None
    return kept, count_graph(markers)


def test_simulator_graph_in_localization_counts_the_buffer_like_the_real_markers(tmp_path: Path) -> None:
    """The simulator's graph_visualization after the same safe-order load: the kept nodes red, one green."""
    kept, count = _sim_safe_order_graph_count(tmp_path)
    assert (count.nodes, count.localization) == (kept, 1)
