"""Issue 11.3: `mapkeeper supervise` with the rclpy backend against real slam_toolbox 2.6.10 and a real drive.

The first map is made by `mapkeeper mapper` from the comprobo22 TurtleBot4 drive (as in
test_mapper_real.py). Then the kept-map node starts as nav.launch.py starts it (safe order, no
map_file_name) and the supervisor runs beside it with NOTIFY_SOCKET and WATCHDOG_USEC (a test socket),
while the drive is replayed again from its start (where the first map began, the default start pose).
What each step relies on upstream (slam_toolbox 2.6.10 unless named):

1. the safe start: set_localization_mode(true) (src/experimental/slam_toolbox_map_and_localization.cpp
   47-53, toggleMode 59-66 logs "Enabling localization"), then deserialize_map(kept graph,
   LOCALIZE_AT_POSE, start pose) (src/slam_toolbox_common.cpp 782-833, "Load From File" from karto's
   LoadFromFile), checked by the node markers of a graph_visualization message built after the load
   (src/loop_closure_assistant.cpp publishGraph 149-230, DELETEALL stamped node_->now() at 179; published
   every map_update_interval by publishVisualizations, slam_toolbox_common.cpp 273-300, under the
   smapper_mutex_ the load holds, 719);
2. a pose only for a processed scan (slam_toolbox_common.cpp 645) scored against the kept map: confirmed;
   the wheels are on (the driver's state): set_localization_mode(false), mapping (toggleMode, 81);
3. half-way the node is SIGKILLed and started again (what launch's respawn does): the supervisor sees a
   new process by the publisher GIDs of graph_visualization (rclpy/node.py get_publishers_info_by_topic,
   1893-1921), runs the safe start again at the last confirmed pose, maps again;
4. the drive ends, the wheels go off, the robot stands stood_s: serialize_map (slam_toolbox_common.cpp
   690-711) and save_map (src/map_saver.cpp 46-70, map_saver_cli) into the store's transaction,
   verified, of a graph that grew from the first map's (no scratch graph);
5. SIGTERM: exit 0, slam_toolbox left in localization (toggleMode's last log is "Enabling localization");
6. across all of it no two WATCHDOG=1 are further apart than half of WatchdogSec (sd_notify's datagrams
   on NOTIFY_SOCKET, systemd's sd_notify(3) protocol, mapkeeper/components/notify.py).
"""

from __future__ import annotations

import itertools
import signal
import socket
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from mapkeeper.store import MapStore
from tests.components.simctl import Datagrams, short_dir
from tests.ros.realdrive import (
    BAG_SECONDS,
    FakeDriver,
    RealRobot,
    crash,
    kept_node,
    last_status,
    map_the_drive,
    mapkeeper,
    real_robot,
    replay,
    replay_done,
    statuses,
    wait_status,
)
from tests.ros.rosutil import Probe, RosEnv, wait_until

pytestmark = pytest.mark.ros

WATCHDOG_USEC = 4_000_000
SPLIT_S = 22.0
"""Bag seconds driven before slam_toolbox is killed."""


def store_of(maps: Path) -> MapStore:
    return MapStore(maps, original="room_20260928", live_formats=("pgm", "png"))


@pytest.fixture(scope="module")
def first_map(module_ros: RosEnv, probe: Probe) -> RealRobot:
    """A robot whose store keeps the first map the mapper made from the drive."""
    robot = real_robot(module_ros.tmp / "robot", periodic_save_s=3600.0)
    map_the_drive(module_ros, probe, robot)
    module_ros.stop_all()
    assert store_of(robot.maps).kept_version() is not None
    return robot


class Notify(Datagrams):
    """A notify socket of its own (in a short folder: sun_path is 107 bytes) and what arrives on it."""

    def __init__(self) -> None:
        self.path = short_dir() / "notify"
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind(str(self.path))
        self._sock.settimeout(0.2)
        super().__init__(self._sock)

    def close(self) -> None:
        super().close()
        self._sock.close()


@dataclass
class Timeline:
    marks: dict[str, float]

    def mark(self, name: str) -> None:
        self.marks[name] = time.monotonic()


def test_the_supervisor_keeps_the_map_of_a_real_drive(ros: RosEnv, probe: Probe, first_map: RealRobot) -> None:
    robot = first_map
    store = store_of(robot.maps)
    first = store.kept_version()
    assert first is not None
    first_bytes = first.graph_bytes("room")
    topics = robot.spec["topics"]
    inbox = statuses(probe, str(topics["status"]))
    driver = FakeDriver(probe, str(topics["driver_state"]))
    notify = Notify()
    t = Timeline({})
    node = kept_node(ros, probe, robot)
    try:
        probe.wait_service("/slam_toolbox/set_localization_mode", timeout=60)
        sup = mapkeeper(
            ros, robot, "supervise", env={"NOTIFY_SOCKET": str(notify.path), "WATCHDOG_USEC": str(WATCHDOG_USEC)}
        )
        t.mark("start")
        # 1. the safe start: localization, the kept graph loaded and checked by its node markers
        st = wait_status(inbox, lambda s: s["state"] == "placing", 90, "the kept graph running")
        assert st["mode"] == "localization" and st["mapping"] is False
        nodes_first = st["graph_nodes"]
        assert nodes_first is not None and nodes_first >= 10, st
        wait_until(lambda: notify.lines("READY=1"), 10, "READY=1")
        slam_log = node.log()
        assert slam_log.index("Enabling localization") < slam_log.index("Load From File"), "mode first, then load"

        # 2. the drive: confirmed by the scans, wheels on: mapping
        driver.enabled = True
        drive = replay(ros, robot, duration=SPLIT_S)
        st = wait_status(inbox, lambda s: s["mapping"] is True, 90, "mapping on the real drive")
        assert st["state"] == "ready" and st["fit"] >= 0.7, st
        t.mark("mapping")
        replay_done(drive, SPLIT_S * 3 + 30)
        drive.stop()

        # 3. slam_toolbox dies and is started again
        before = wait_status(inbox, lambda s: s["pose"] is not None, 10, "a pose")["pose"]
        crash(node)
        t.mark("crash")
        wait_status(inbox, lambda s: s["state"] == "slam_toolbox gone", 60, "the node gone (its DDS lease)")
        node = kept_node(ros, probe, robot)
        st = wait_status(inbox, lambda s: s["slam_restarts"] == 1 and s["state"] == "placing", 90, "the reload")
        assert st["start"] == "the last confirmed pose before the restart", st
        assert st["graph_nodes"] == nodes_first, "the kept graph again, not the new node's scratch graph"
        t.mark("reloaded")
        drive = replay(ros, robot, start=SPLIT_S)
        st = wait_status(inbox, lambda s: s["mapping"] is True, 90, "mapping on the new node")
        replay_done(drive, BAG_SECONDS * 3 + 30)

        # 4. wheels off, standing: the save after the drive
        driver.enabled = False
        st = wait_status(inbox, lambda s: s["last_save"] is not None, 60, "the save after the drive")
        assert st["last_save"]["ok"] is True and st["last_save"]["why"] == "after a drive", st
        t.mark("saved")
        kept = store.kept_version()
        assert kept is not None and kept != first and kept.why == "after a drive"
        assert store.verify() == []
        assert kept.graph_bytes("room") > first_bytes, "the graph grew with the drive after the restart"
        drive.stop()

        # 5. SIGTERM: a clean stop, slam_toolbox left in localization
        sup.popen.send_signal(signal.SIGTERM)
        code = sup.popen.wait(timeout=60)
        t.mark("stopped")
        log = sup.log()
        sup.stop()
        assert code == 0, log[-4000:]
        assert "Traceback" not in log
        assert notify.lines("STOPPING=1")
        slam_log = node.log()
        assert slam_log.rfind("Enabling localization") > slam_log.rfind("Enabling mapping"), "left in localization"
    finally:
        driver.close()
        inbox.unsubscribe()
        notify.close()

    # 6. the watchdog over the whole run
    kicks = notify.kicks(t.marks["start"], t.marks["stopped"])
    gaps = [b - a for a, b in itertools.pairwise(kicks)]
    limit = WATCHDOG_USEC / 1e6 / 2
    m = t.marks
    print(
        f"MEASURED real_supervisor watchdog_max_gap_s {max(gaps):.3f} (limit {limit:g}) over "
        f"{m['stopped'] - m['start']:.0f} s; boot to mapping {m['mapping'] - m['start']:.1f} s; "
        f"crash to reloaded {m['reloaded'] - m['crash']:.1f} s; pose before the crash {before}; "
        f"kept graph {first_bytes} -> {kept.graph_bytes('room')} bytes"
    )
    assert max(gaps) <= limit, gaps


def test_a_failed_load_is_seen_on_the_real_node(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    """Issue 10.5 for real: the kept pair does not load (empty files), the node keeps its scratch
    graph and graph_visualization shows DELETEALL + its node markers + 2 LINE_LISTs; the supervisor counts
    the permanent node markers of a message built after the load and refuses: no mapping, no saves."""
    robot = real_robot(tmp_path)
    # empty files: binary_iarchive's signature read fails, serialization::read catches that archive_exception
    # and returns false (include/slam_toolbox/serialization.hpp 67-77), the node keeps its scratch graph. A
    # pair cut short segfaults the node in 3 of 4 runs (tests/ros/README.md), a text file aborts it (below)
    (robot.maps / "room.posegraph").write_bytes(b"")
    (robot.maps / "room.data").write_bytes(b"")
    inbox = statuses(probe, str(robot.spec["topics"]["status"]))
    driver = FakeDriver(probe, str(robot.spec["topics"]["driver_state"]))
    node = kept_node(ros, probe, robot)
    try:
        probe.wait_service("/slam_toolbox/set_localization_mode", timeout=60)
        drive = replay(ros, robot, duration=20.0)
        sup = mapkeeper(ros, robot, "supervise")
        st = wait_status(inbox, lambda s: s["state"] == "no map", 90, "the failed load noticed")
        assert st["mapping"] is False and st["ready"] is False
        assert st["graph_nodes"] is not None and st["graph_nodes"] < 2, st
        driver.enabled = True
        replay_done(drive, 90)
        assert last_status(inbox)["mapping"] is False, "a scratch graph never maps"
        assert not (robot.maps / "history").exists() or not any((robot.maps / "history").glob("2*"))
        log = sup.log()
        assert "kept graph not running" in log and "the load failed and the node maps from scratch" in log
        assert "Failed to read" in node.log() or "Failed to open" in node.log() or "input stream" in node.log()
    finally:
        driver.close()
        inbox.unsubscribe()


def test_a_pair_that_is_no_archive_aborts_the_real_node(ros: RosEnv, probe: Probe, tmp_path: Path) -> None:
    """A text file as the .posegraph: binary_iarchive reads its first 8 bytes as the signature's length and
    resizes a std::string to it (Boost 1.74 basic_binary_iarchive.ipp init 51-80); std::length_error is no
    archive_exception, serialization.hpp 67-75 does not catch it, the process aborts. The simulator does
    the same (sim._aborts_reading); the supervisor therefore never hands the node a pair the store did not
    verify (runner._kept_damage)."""
    robot = real_robot(tmp_path)
    (robot.maps / "room.posegraph").write_bytes(b"not a pose graph\n" * 64)
    (robot.maps / "room.data").write_bytes(b"")
    node = kept_node(ros, probe, robot)
    probe.wait_service("/slam_toolbox/deserialize_map", timeout=60)
    from geometry_msgs.msg import Pose2D
    from slam_toolbox.srv import DeserializePoseGraph

    req = DeserializePoseGraph.Request(filename=str(robot.maps / "room"), match_type=3, initial_pose=Pose2D())
    with pytest.raises(AssertionError, match="did not answer"):
        probe.call(DeserializePoseGraph, "/slam_toolbox/deserialize_map", req, timeout=15)
    wait_until(lambda: not node.alive(), 30, "the node to die")
    log = node.log()
    node.stop()  # the group is gone: this closes its log
    assert "std::length_error" in log, log[-2000:]
