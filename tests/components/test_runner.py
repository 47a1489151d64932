"""The runner in-process against the simulator and a real map store: saves, guards, crashes, the hot path."""

from __future__ import annotations

from pathlib import Path

from mapkeeper.components.backend import Pose
from mapkeeper.components.notify import Notifier
from mapkeeper.components.posememory import read_pose_file
from mapkeeper.components.runner import Runner
from mapkeeper.components.sim import SimParams, SimRobot, SimSlamToolbox
from mapkeeper.components.simdrive import SimDrive
from mapkeeper.components.supervisor import Boot, Policy, Supervisor
from mapkeeper.store import MapStore
from tests.components.conftest import store_of


class Rig:
    """A supervisor, its simulated slam_toolbox and robot, the store: run a scenario to its `stop`."""

    def __init__(self, maps_dir: Path, policy: Policy | None = None, *, node: SimSlamToolbox | None = None) -> None:
        self.store: MapStore = store_of(maps_dir)
        self.robot = node.robot if node else SimRobot()
        self.node = node or SimSlamToolbox(self.robot, SimParams())
        self.core = Supervisor(policy or Policy(stood_s=5.0, periodic_save_s=600.0))
        self.maps_dir = maps_dir

    def run(self, *lines: str) -> Runner:
        drive = SimDrive(self.robot, self.node, start_t=1.8e9, speed=0.0, scenario=["speed 0", *lines, "stop"])
        runner = Runner(
            core=self.core,
            backend=self.node,
            source=drive,
            store=self.store,
            pose_path=self.maps_dir / "last_pose.json",
            notifier=Notifier(use_systemd=False),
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
    nodes = None
    runner = rig.run("plug", "wait 1", "stand on", "enable", "drive 0 0.8 20", "disable", "wait 10")
    nodes = len(rig.node.nodes)
    assert not any(n.phantom for n in rig.node.nodes), "localization adds no nodes"
    assert rig.store.kept_version() == before
    assert runner.last_status["mapping"] is False
    assert nodes == len(rig.node.nodes)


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
        scenario=["enable", "drive 0.2 0 5", "disable", "wait 8", "wait 600"],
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
