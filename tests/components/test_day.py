"""A robot's whole day compressed into seconds: the supervisor as a real child process against the simulator.

Boot, localize, drive, save, periodic save, plug in (wheels spinning on the charger), unplug, pose lost,
SIGKILL in the middle of a save and restart, clean stop; the store is checked after each step. Sim time
runs flat out while a drive or wait is pending (``speed 0``), so stood_s and periodic_save_s are real
sim seconds; every wait for the process is polling with a generous timeout.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from mapkeeper.components.posememory import read_pose_file
from mapkeeper.components.sim import SimParams, read_graph
from mapkeeper.store import MapStore
from tests.components.conftest import store_of, write_spec
from tests.components.simctl import SimProcess, short_dir


def check_store(store: MapStore) -> None:
    assert store.verify() == []
    assert not list((store.root / ".mapkeeper" / "staging").iterdir())


def kept_nodes(store: MapStore) -> int:
    return len(read_graph(store.root / "room", SimParams()).nodes)


@pytest.mark.slow
def test_a_day_of_the_robot(tmp_path: Path, maps_dir: Path) -> None:
    store = store_of(maps_dir)
    spec = write_spec(tmp_path, maps_dir, stood_s=5.0, periodic_save_s=120.0)
    world = tmp_path / "world.json"
    sock = short_dir()
    first = store.kept_version()
    assert first is not None
    n0 = kept_nodes(store)

    # 06:00 boot: localization first, the kept graph loaded at the start pose, confirmed, mapping
    p = SimProcess("supervise", spec, maps_dir, sock_dir=sock, world=world)
    try:
        st = p.wait_status(lambda s: s["mapping"] is True, "mapping after boot")
        assert st["state"] == "ready" and st["ready"] is True and st["graph_nodes"] == n0
        assert st["start"].startswith("default"), "no pose memory yet on the first boot"
        assert store.kept_version() == first, "booting saves nothing"
        check_store(store)
        p.cmd("speed 0")

        # a drive: 2 m and a turn, wheels off, stand 5 s -> one save after the drive
        p.run("enable", "drive 0.2 0 10", "drive 0 0.8 2", "disable", "wait 7")
        st = p.wait_status(lambda s: s["last_save"] is not None, "save after the drive")
        assert st["last_save"]["ok"] is True and st["last_save"]["why"] == "after a drive", st
        v1 = store.kept_version()
        assert v1 is not None and v1.why == "after a drive" and 1.9 < v1.driven_m < 2.1
        assert kept_nodes(store) > n0
        check_store(store)
        pose = read_pose_file(maps_dir / "last_pose.json")
        truth = p.sim()["truth"]
        assert pose is not None and abs(pose.x - truth[0]) < 0.02 and abs(pose.y - truth[1]) < 0.02

        # a long slow drive: a periodic save while driving, then the one after the drive
        p.run("enable", "drive 0.1 0.2 130", "disable", "wait 7")
        whys = [v.why for v in store.versions()[:2]]
        assert whys == ["after a drive", "periodic"], whys
        check_store(store)
        v2 = store.kept_version()

        # plugged in: back to localization; wheels spinning on the charger add no node and save nothing
        p.run("plug", "wait 1")
        st = p.status()
        assert st["mapping"] is False and st["plugged"] is True
        nodes = p.sim()["nodes"]
        p.run("stand on", "enable", "drive 0 0.8 10", "disable", "stand off", "wait 10")
        sim = p.sim()
        assert sim["nodes"] == nodes and sim["phantom_nodes"] == 0
        assert store.kept_version() == v2
        check_store(store)

        # unplugged: mapping again, nothing new to save
        p.run("unplug", "wait 2")
        assert p.status()["mapping"] is True
        p.run("wait 10")
        assert store.kept_version() == v2

        # pose lost (the robot was carried): a standing robot publishes no pose (only processed scans do),
        # the first scan processed on the way refutes it: localization at once, the drive is never saved
        p.run("kidnap 0.6 0.3 0", "wait 1")
        assert p.status()["mapping"] is True, "nothing noticed while standing: no scan was processed"
        p.run("enable", "drive 0.1 0 3")
        st = p.status()
        assert st["mapping"] is False and st["state"] == "lost" and st["ready"] is False
        p.run("drive 0.1 0 3", "disable", "wait 10")
        assert store.kept_version() == v2, "never saved in localization mode"
        # carried back: the next processed scan confirms the pose again
        p.run("kidnap -0.6 -0.3 0", "enable", "drive -0.1 0 3", "disable", "wait 2")
        assert p.wait_status(lambda s: s["mapping"] is True, "mapping after re-confirmation")["state"] == "ready"
        remembered = read_pose_file(maps_dir / "last_pose.json")
        assert remembered is not None
        truth = p.sim()["truth"]
        # the last pose slam_toolbox published: at most one node spacing (minimum_travel_distance) behind
        assert math.hypot(remembered.x - truth[0], remembered.y - truth[1]) <= 0.2 + 1e-6

        # slam_toolbox dies right after a drive and launch respawns it (issue 10.6): the supervisor sees a new
        # node, puts it in localization, loads the kept graph at the last confirmed pose, maps again
        p.run("enable", "drive 0.2 0 3", "disable", "kill-slam")
        assert p.wait_status(lambda s: s["state"] == "slam_toolbox gone", "the node noticed gone")["mapping"] is False
        v_before_crash = store.kept_version()
        n_before_crash = kept_nodes(store)
        p.run("wait 2", "start-slam")
        st = p.wait_status(lambda s: s["mapping"] is True and s["slam_restarts"] == 1, "mapping on the new node")
        assert st["start"] == "the last confirmed pose before the restart"
        assert st["graph_nodes"] >= kept_nodes(store), "the kept graph, not the new node's scratch graph"
        sim = p.sim()
        assert sim["node_process"] == 2 and sim["spoiled_nodes"] == 0
        assert store.kept_version() == v_before_crash, "the old node's unsaved drive is not saved from the new one"
        p.run("enable", "drive 0.2 0 5", "disable", "wait 7")
        p.wait_for(lambda: store.kept_version() != v_before_crash, what="a save after the respawn")
        assert p.status()["last_save"]["ok"] is True
        assert kept_nodes(store) >= n_before_crash + 5, "the drive on the new node grew the kept graph"
        check_store(store)

        # SIGKILL in the middle of a save (the graph half-written into staging): the store is intact
        p.run("enable", "drive 0.2 0 3", "disable", "stall-serialize 120")
        pending = p.send("wait 7")
        staging = maps_dir / ".mapkeeper" / "staging"
        p.wait_for(lambda: any(staging.glob("*/room.posegraph")), what="a save in flight")
        before_kill = store.kept_version()
        assert before_kill is not None
        p.kill()
        pending.close()
    finally:
        p.close()
    assert store.kept_version() == before_kill, "the half-done save never became the kept version"
    assert store.verify() == []

    # restart: the robot is where it was (world file), the start pose is the remembered one
    p = SimProcess("supervise", spec, maps_dir, sock_dir=short_dir(), world=world)
    try:
        st = p.wait_status(lambda s: s["mapping"] is True, "mapping after the restart")
        assert st["start"] == "last_pose.json"
        assert st["graph_nodes"] == kept_nodes(store)
        p.cmd("speed 0")
        p.run("enable", "drive 0.2 0.4 8", "disable", "wait 7")
        p.wait_status(lambda s: s["last_save"] is not None and s["last_save"]["ok"], "save after the restart")
        v3 = store.kept_version()
        assert v3 is not None and v3 != before_kill and v3.previous == before_kill.stamp
        check_store(store)
        assert p.terminate() == 0
        [stop] = [ln for ln in p.output().splitlines() if "stopping: no further saves" in ln]
        assert stop.endswith(("switching slam_toolbox to localization", "staying in localization"))
    finally:
        p.close()
    check_store(store)
    whys = [v.why for v in store.versions()]
    assert whys[0] == "after a drive" and whys[-1] == "first map" and "periodic" in whys
