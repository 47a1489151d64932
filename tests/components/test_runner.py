"""The runner in-process against the simulator and a real map store: saves, guards, crashes, the hot path."""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path

import pytest

from mapkeeper.components import runner as runner_module
from mapkeeper.components.backend import Pose
from mapkeeper.components.notify import Notifier
from mapkeeper.components.posememory import read_pose_file
from mapkeeper.components.runner import Runner
from mapkeeper.components.sim import SimParams, SimRobot, SimSlamToolbox, read_graph
from mapkeeper.components.simdrive import SimDrive
from mapkeeper.components.supervisor import Boot, Policy, Supervisor
from mapkeeper.store import MapStore
from tests.components.conftest import store_of

GRAPH_SETTLE_S = 6


class Rig:
    """A supervisor, its simulated slam_toolbox and robot, the store: run a scenario to its `stop`."""

    def __init__(self, maps_dir: Path, policy: Policy | None = None, *, node: SimSlamToolbox | None = None) -> None:
        self.store: MapStore = store_of(maps_dir)
        self.robot = node.robot if node else SimRobot()
        self.node = node or SimSlamToolbox(self.robot, SimParams())
        self.core = Supervisor(policy or Policy(stood_s=5.0, periodic_save_s=600.0))
        self.maps_dir = maps_dir
        self.statuses: list[dict[str, object]] = []

    def settled(self) -> dict[str, object]:
        """The last status record before the shutdown began."""
        return [r for r in self.statuses if r["state"] != "stopping"][-1]

    def run(self, *lines: str) -> Runner:
        # the load is confirmed by the next graph marker message (one map_update_interval): then the lines
        scenario = ["speed 0", f"wait {GRAPH_SETTLE_S}", *lines, "stop"]
        drive = SimDrive(self.robot, self.node, start_t=1.8e9, speed=0.0, scenario=scenario)
        runner = Runner(
            core=self.core,
            backend=self.node,
            source=drive,
            store=self.store,
            pose_path=self.maps_dir / "last_pose.json",
            notifier=Notifier(use_systemd=False),
            on_status=self.statuses.append,
        )
        try:
            runner.run(Boot(drive.clock(), Pose(0.0, 0.0, 0.0), "test", str(self.maps_dir / "room")))
        finally:
            drive.close()
        return runner


def test_a_drive_is_saved_through_the_store_transaction(maps_dir: Path) -> None:
    rig = Rig(maps_dir)
    before = rig.store.kept_version()
    assert before is not None
    runner = rig.run("enable", "drive 0.2 0 10", "drive 0 0.8 2", "disable", "wait 8")
    kept = rig.store.kept_version()
    assert kept is not None and kept.stamp != before.stamp
    assert kept.why == "after a drive"
    assert 1.9 < kept.driven_m < 2.1
    assert kept.graph_bytes("room") > before.graph_bytes("room"), "the graph grew with the drive's nodes"
    assert rig.store.verify() == []
    last = runner.last_status["last_save"]
    assert isinstance(last, dict) and last["ok"] is True
    pose = read_pose_file(maps_dir / "last_pose.json")
    assert pose is not None and pose.distance_to(rig.robot.truth) < 0.01
    assert not list((maps_dir / ".mapkeeper" / "staging").iterdir())


def test_phantom_nodes_from_a_stand_are_refused_by_the_growth_guard(maps_dir: Path) -> None:
    # on a stand that the driver does not report as plugged: the supervisor maps, the wheels spin
    rig = Rig(maps_dir)
    before = rig.store.kept_version()
    assert before is not None
    runner = rig.run("stand on", "enable", "drive 0 0.8 60", "disable", "wait 8")
    assert sum(n.phantom for n in rig.node.nodes) > 100
    assert rig.store.kept_version() == before, "the kept map is untouched"
    last = runner.last_status["last_save"]
    assert isinstance(last, dict) and last["ok"] is False
    assert "graph grew too much" in str(last["result"])
    assert list((maps_dir / "history" / "quarantine").iterdir()), "the refused save is kept aside"


def test_plugged_in_the_spinning_wheels_add_nothing_and_nothing_is_saved(maps_dir: Path) -> None:
    rig = Rig(maps_dir)
    before = rig.store.kept_version()
    kept_nodes = len(read_graph(maps_dir / "room", SimParams()).nodes)
    rig.run("plug", "wait 1", "stand on", "enable", "drive 0 0.8 20", "disable", "wait 10")
    # + 1: switching to mapping after the boot cleared the localization buffer and with it karto's last scan,
    # so the next scan became a node (map_and_localization.cpp toggleMode, Mapper.cpp ClearLocalizationBuffer)
    assert len(rig.node.nodes) == kept_nodes + 1, "localization adds no nodes, phantom or not"
    assert not any(n.phantom for n in rig.node.nodes)
    assert rig.store.kept_version() == before
    assert rig.settled()["mapping"] is False and rig.settled()["plugged"] is True


def test_a_node_dying_mid_serialize_aborts_the_save_and_keeps_the_old_pair(maps_dir: Path) -> None:
    rig = Rig(maps_dir)
    before = rig.store.kept_version()
    runner = rig.run("enable", "drive 0.2 0 5", "disable", "crash-serialize", "wait 8")
    assert rig.node.dead
    assert rig.store.kept_version() == before
    assert rig.store.verify() == []
    last = runner.last_status["last_save"]
    assert isinstance(last, dict) and last["ok"] is False and "died" in str(last["result"])
    assert not list((maps_dir / ".mapkeeper" / "staging").iterdir()), "the transaction cleaned its staging"


def test_sigterm_during_a_save_lets_it_complete_then_stops(maps_dir: Path) -> None:
    rig = Rig(maps_dir)
    holder: dict[str, Runner] = {}
    real = rig.node.serialize_map

    def serialize_then_signal(filename: str) -> int:
        holder["runner"]._on_signal(15, None)  # SIGTERM arrives while the graph is being written
        return real(filename)

    rig.node.serialize_map = serialize_then_signal  # type: ignore[method-assign]
    drive = SimDrive(
        rig.robot,
        rig.node,
        start_t=1.8e9,
        speed=0.0,
        scenario=[f"wait {GRAPH_SETTLE_S}", "enable", "drive 0.2 0 5", "disable", "wait 8", "wait 600", "stop"],
    )
    runner = Runner(
        core=rig.core,
        backend=rig.node,
        source=drive,
        store=rig.store,
        pose_path=maps_dir / "last_pose.json",
        notifier=Notifier(use_systemd=False),
    )
    holder["runner"] = runner
    before = rig.store.kept_version()
    assert runner.run(Boot(drive.clock(), Pose(0.0, 0.0, 0.0), "test", str(maps_dir / "room"))) == 0
    drive.close()
    kept = rig.store.kept_version()
    assert kept is not None and kept != before and kept.why == "after a drive", "the save in flight completed"
    assert rig.node.mode == "localization", "and slam_toolbox was left in localization"
    assert rig.store.verify() == []


def test_a_standing_robot_causes_no_backend_store_or_pose_work(maps_dir: Path) -> None:
    rig = Rig(maps_dir)
    drive_lines = ("wait 5",)
    runner = rig.run(*drive_lines)
    calls, stores, writes = runner.backend_calls, runner.store_calls, runner.pose_writes
    maps = rig.core.map_messages
    rig2 = Rig(maps_dir)
    runner2 = rig2.run("wait 300")
    assert rig2.core.map_messages >= maps + 55, "/map every 5 s"
    assert (runner2.backend_calls, runner2.store_calls, runner2.pose_writes) == (calls, stores, writes)


def test_seed_order_node_loaded_the_graph_itself_and_the_supervisor_only_switches_mode(maps_dir: Path) -> None:
    store = store_of(maps_dir)
    kept = store.kept_version()
    robot = SimRobot(truth=Pose(0.05, 0.02, 0.01))
    node = SimSlamToolbox(robot, SimParams(), map_file_name=str(maps_dir / "room"), map_start_pose=Pose(0.0, 0.0, 0.0))
    loaded = len(node.nodes)
    assert not node.nodes[-1].spoiled, "the launch's first scan became a node near the right pose"
    rig = Rig(maps_dir, Policy(start_order="seed", stood_s=5.0), node=node)
    # the launch's first scan published its pose before the supervisor ran; a standing robot publishes
    # no other (only processed scans do): the first scan processed on the way confirms it
    rig.run("enable", "drive 0.1 0 3", "disable")
    assert "deserialize_map" not in node.calls
    assert node.calls[0] == "set_localization_mode"
    assert rig.settled()["mapping"] is True
    assert len(node.nodes) > loaded and not any(n.spoiled for n in node.nodes)
    assert rig.store.kept_version() == kept


def test_a_corrupt_kept_graph_never_maps_saves_or_rewrites_the_pose(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    (maps / "room.posegraph").write_bytes(b"\x16\0\0\0\0\0\0\0serialization::archive" + b"\0" * 100)
    (maps / "room.data").write_bytes(b"garbage")
    rig = Rig(maps)
    rig.run("enable", "drive 0.2 0 5", "disable", "wait 10")
    assert any("failed to load" in line for line in rig.node.logs)
    assert rig.settled()["state"] == "no map"
    assert rig.settled()["mapping"] is False
    assert rig.node.mode == "localization"
    assert not (maps / "last_pose.json").exists()
    assert not (maps / "history").exists() or not any((maps / "history").glob("2*")), "nothing saved"


def test_a_killed_slam_toolbox_is_noticed_and_its_successor_gets_the_kept_graph(maps_dir: Path) -> None:
    """Issue 10.6: the node dies in the middle of a drive; launch's respawn starts a new one (mapping, an empty
    graph); the supervisor notices (new publisher GID), runs the safe start again, keeps mapping, saves."""
    rig = Rig(maps_dir)
    kept = len(read_graph(maps_dir / "room", SimParams()).nodes)
    before = rig.store.kept_version()
    runner = rig.run(
        "enable",
        "drive 0.2 0 5",  # mapped with the first node, never saved: lost with it
        "kill-slam",
        "wait 2",
        "start-slam",
        "wait 8",
        "drive 0.2 0 5",
        "disable",
        "wait 8",
    )
    states = [r["state"] for r in rig.statuses]
    assert "slam_toolbox gone" in states
    assert rig.core.restarts == 1
    assert rig.node.incarnation == 2
    assert rig.node.calls.count("deserialize_map") == 2, "the kept graph loaded into each process"
    assert rig.node.calls[rig.node.calls.index("deserialize_map", 1) - 1] == "set_localization_mode"
    last = runner.last_status["last_save"]
    assert isinstance(last, dict) and last["ok"] is True, last
    v = rig.store.kept_version()
    assert v is not None and v != before and v.why == "after a drive"
    saved = read_graph(maps_dir / "room", SimParams()).nodes
    # the kept graph, the scan that became a node with the switch to mapping (the localization buffer and
    # karto's last scan cleared) and the 1 m drive's five: no scratch graph
    assert len(saved) == kept + 1 + 5, "the kept graph and the drive after the restart: no scratch graph"
    assert not any(n.spoiled for n in saved)
    assert 0.9 < v.driven_m < 1.1, "only the motion mapped by the new node counts"


def test_a_load_waits_for_the_store_lock_a_bounded_time(maps_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(runner_module, "LOAD_LOCK_WAIT_S", 1.0)
    other = store_of(maps_dir)  # another writer's lock (a StoreLock is re-entrant within one object)
    rig = Rig(maps_dir, Policy(reload_retry_s=30.0))
    with other.lock("test: a restore"):
        rig.run("wait 1")
    assert "deserialize_map" not in rig.node.calls
    assert rig.settled()["state"] == "no map"
    # released while the load waits for it: the load goes ahead
    rig2 = Rig(maps_dir)
    held = contextlib.ExitStack()
    held.enter_context(other.lock("test: a restore"))
    threading.Timer(0.3, held.close).start()
    rig2.run("wait 1")
    assert rig2.node.calls.count("deserialize_map") == 1 and rig2.settled()["mapping"] is True


def test_a_kept_graph_written_through_is_made_whole_from_history_before_loading(maps_dir: Path) -> None:
    """A truncated .posegraph at the kept name (an operator's `sudo cp` cut short, as root) is never handed to
    slam_toolbox: the real 2.6.10 node segfaults on it (runner._kept_damage; tests/ros/test_sim_vs_real_start.py).
    The supervisor makes the kept pair again from the intact history version first, then loads that."""
    kept = store_of(maps_dir).kept_version()
    assert kept is not None
    graph = maps_dir / "room.posegraph"
    whole = graph.read_bytes()
    target = graph.resolve()
    target.chmod(0o644)  # what root's write does regardless of the 0444 mode
    target.write_bytes(whole[: len(whole) // 2])
    assert store_of(maps_dir).kept_problems(), "the write-through is seen"
    rig = Rig(maps_dir)
    rig.run("wait 2")
    assert rig.node.calls.count("deserialize_map") == 1
    assert not any("failed to load" in line for line in rig.node.logs), rig.node.logs
    assert graph.read_bytes() == whole
    assert rig.store.kept_problems() == []
    assert rig.store.kept_version() == kept
    assert len(rig.node.nodes) >= len(read_graph(maps_dir / "room", SimParams()).nodes), "the whole kept graph loaded"
