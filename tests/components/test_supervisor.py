"""The supervisor core's rules, one test each (pure: events in, actions out; no backend, no files)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from mapkeeper.components.backend import Pose
from mapkeeper.components.supervisor import (
    Action,
    Boot,
    DriverState,
    Event,
    GraphMarkers,
    LoadGraph,
    LoadResult,
    Log,
    MapMessage,
    ModeResult,
    Policy,
    PoseEstimate,
    PoseLost,
    PublishStatus,
    Ready,
    RememberPose,
    Save,
    SaveResult,
    SetMode,
    Shutdown,
    SlamPresence,
    Stopped,
    Supervisor,
    Tick,
)

START = Pose(-0.33, 0.22, math.radians(12.0))
KEPT = "/maps/room"


class Driver:
    """Feeds a core and answers its backend actions the way a healthy slam_toolbox would."""

    def __init__(self, policy: Policy | None = None, *, nodes: int = 105) -> None:
        self.core = Supervisor(policy or Policy())
        self.t = 1000.0
        self.nodes = nodes
        self.actions: list[Action] = []
        self.mode_ok = True
        self.save_ok = True
        self.save_transient = False
        self.markers = True
        """Answer a load with a marker message at once (False: the node publishes none)."""

    def send(self, ev: Event) -> list[Action]:
        out: list[Action] = []
        queue = [ev]
        while queue:
            acts = self.core.handle(queue.pop(0))
            out.extend(acts)
            for a in acts:
                if isinstance(a, SetMode):
                    queue.append(ModeResult(self.t, a.localization, self.mode_ok, "" if self.mode_ok else "timeout"))
                elif isinstance(a, LoadGraph):
                    queue.append(LoadResult(self.t, True, node_time=self.t))
                elif isinstance(a, Save):
                    assert self.core.mode == "mapping", "a save was decided outside mapping mode"
                    detail = "graph ok, image ok" if self.save_ok else "refused: disk full"
                    queue.append(SaveResult(self.t, a.why, self.save_ok, detail, self.save_transient))
            if not queue and self.core.waiting_for_graph and self.markers:
                # the node's next graph_visualization message, built and received after the load
                queue.append(GraphMarkers(self.t + 0.01, self.nodes, 0, stamp=self.t + 0.01))
        self.actions.extend(out)
        return out

    def boot(self) -> list[Action]:
        return self.send(Boot(self.t, START, "last_pose.json", KEPT))

    def pose(self, fit: float = 0.88, pose: Pose = START) -> list[Action]:
        self.t += 0.1
        return self.send(PoseEstimate(self.t, pose, fit))

    def driver(self, *, enabled: bool = False, plugged: bool = False) -> list[Action]:
        return self.send(DriverState(self.t, enabled, plugged))

    def advance(self, seconds: float, *, fit: float = 0.88, pose: Pose = START) -> list[Action]:
        out: list[Action] = []
        end = self.t + seconds
        while self.t < end:
            out += self.pose(fit, pose)
            if round(self.t * 10) % 10 == 0:
                out += self.send(Tick(self.t))
        return out


def of(actions: list[Action], kind: type) -> list[Action]:
    return [a for a in actions if isinstance(a, kind)]


def mode_of(d: Driver) -> str:
    """The core's mode, read through a call so that mypy does not narrow it between events."""
    return d.core.mode


def graph_ok(d: Driver) -> bool:
    """The core's graph_ok, read through a call (mypy must not narrow it between events)."""
    return d.core.graph_ok


def messages(actions: list[Action], level: str | None = None) -> list[str]:
    """The Log lines among ``actions`` (of one level)."""
    return [a.message for a in actions if isinstance(a, Log) and (level is None or a.level == level)]


def saves(actions: list[Action]) -> list[Save]:
    return [a for a in actions if isinstance(a, Save)]


def calls(actions: list[Action]) -> list[Action]:
    """Only the decisions that touch slam_toolbox or the store."""
    return [a for a in actions if isinstance(a, SetMode | LoadGraph | Save)]


def test_first_decision_is_localization_then_the_safe_load_at_the_start_pose() -> None:
    core = Supervisor(Policy(start_order="safe"))
    first = core.handle(Boot(0.0, START, "last_pose.json", KEPT))
    assert calls(first) == [SetMode(localization=True)]
    assert not of(first, Ready), "READY=1 only after the first mode call succeeded"
    # nothing else is decided while the mode call is outstanding
    assert calls(core.handle(PoseEstimate(0.1, START, 0.9))) == []
    after = core.handle(ModeResult(0.2, True, True))
    assert of(after, Ready) == [Ready()]
    assert calls(after) == [LoadGraph(KEPT, START)]


def test_seed_order_only_makes_the_mode_call_and_checks_the_graph() -> None:
    core = Supervisor(Policy(start_order="seed"))
    assert calls(core.handle(Boot(0.0, START, "home_pose.json", KEPT))) == [SetMode(localization=True)]
    after = core.handle(ModeResult(0.1, True, True))
    assert calls(after) == []
    assert core.waiting_for_graph, "the graph the node loaded at launch is checked by its markers"
    core.handle(GraphMarkers(5.0, 105, 0, stamp=5.0))
    assert core.graph_ok and core.state == "placing"


def test_a_failed_first_mode_call_is_retried_and_nothing_else_happens() -> None:
    d = Driver(Policy(retry_s=2.0))
    d.mode_ok = False
    acts = d.boot()
    assert calls(acts) == [SetMode(True)]
    assert not of(acts, Ready)
    assert calls(d.send(Tick(d.t + 1.0))) == []
    d.mode_ok = True
    d.t += 2.5
    acts = d.send(Tick(d.t))
    assert calls(acts)[0] == SetMode(True)
    assert of(acts, Ready) == [Ready()]
    assert mode_of(d) == "localization"


def test_mapping_only_once_the_pose_is_confirmed_and_unplugged() -> None:
    d = Driver(Policy(confirm_fit=0.7, lost_fit=0.5))
    d.boot()
    assert mode_of(d) == "localization"
    assert calls(d.pose(fit=0.6)) == [], "0.6 is below confirm_fit: still placing"
    assert calls(d.pose(fit=0.75)) == [SetMode(False)]
    assert mode_of(d) == "mapping"
    # between lost_fit and confirm_fit the confirmed pose stays confirmed (hysteresis)
    assert calls(d.pose(fit=0.6)) == []
    assert mode_of(d) == "mapping"


def test_plugged_in_goes_back_to_localization_at_once_and_blocks_mapping() -> None:
    d = Driver()
    d.boot()
    d.pose()
    assert mode_of(d) == "mapping"
    assert calls(d.driver(plugged=True)) == [SetMode(True)]
    assert mode_of(d) == "localization"
    assert calls(d.advance(5.0)) == [], "a confirmed pose does not map while plugged in"
    assert calls(d.driver(plugged=False)) == [SetMode(False)]


def test_a_lost_pose_goes_back_to_localization_at_once() -> None:
    d = Driver()
    d.boot()
    d.pose()
    assert calls(d.pose(fit=0.3)) == [SetMode(True)]
    assert d.core.state == "lost"
    d.pose()
    assert mode_of(d) == "mapping"
    assert calls(d.send(PoseLost(d.t, "localizer died"))) == [SetMode(True)]


def test_a_tiny_running_graph_is_a_failed_load_no_mapping_and_a_later_retry() -> None:
    d = Driver(Policy(reload_retry_s=60.0), nodes=1)
    d.boot()
    assert d.core.state == "no map"
    assert calls(d.advance(10.0)) == [], "a scratch graph never maps, even with a perfect fit"
    assert not of(d.actions, RememberPose), "nor does it overwrite the pose memory"
    d.nodes = 105
    acts = d.advance(51.0)
    assert LoadGraph(KEPT, START) in calls(acts)
    assert mode_of(d) == "mapping"


def drive(d: Driver, seconds: float = 3.0) -> None:
    d.driver(enabled=True)
    x = START.x
    for _ in range(int(seconds * 10)):
        x += 0.02
        d.pose(pose=Pose(x, START.y, START.yaw))
    d.driver(enabled=False)


def after_drive(policy: Policy, *, save_ok: bool = True) -> tuple[Driver, Pose]:
    """A booted, mapping core right after a 0.6 m drive; returns it and where the robot stands."""
    d = Driver(policy)
    d.save_ok = save_ok
    d.boot()
    d.pose()
    drive(d)
    here = d.core.pose
    assert here is not None
    return d, here


def test_save_after_a_drive_once_the_robot_stood_long_enough() -> None:
    d, here = after_drive(Policy(stood_s=5.0))
    assert not of(d.advance(4.5, pose=here), Save), "not before stood_s"
    done = saves(d.advance(1.5, pose=here))
    assert len(done) == 1
    s = done[0]
    assert s.why == "after a drive"
    assert 0.55 < s.driven_m < 0.65
    assert not of(d.advance(30.0, pose=here), Save), "one save per drive"
    last = d.core.status()["last_save"]
    assert isinstance(last, dict)
    assert (last["why"], last["ok"], last["result"]) == ("after a drive", True, "graph ok, image ok")


def test_no_save_in_localization_the_drive_save_waits_for_mapping() -> None:
    d, here = after_drive(Policy(stood_s=5.0))
    d.driver(plugged=True)  # docked right after the drive
    assert not of(d.advance(60.0, pose=here), Save)
    assert d.core.status()["save_pending"] == "waiting for mapping mode"
    acts = d.driver(plugged=False)
    assert calls(acts)[0] == SetMode(False), "mapping first, then the save"
    acts += d.advance(1.0, pose=here)
    assert [a.why for a in saves(acts)] == ["after a drive"]


def test_periodic_save_while_mapping_and_moving_but_not_while_idle() -> None:
    d = Driver(Policy(periodic_save_s=60.0, save_after_drive=False))
    d.boot()
    d.pose()
    assert not of(d.advance(130.0), Save), "an idle robot does not push good versions out of the history"
    d.driver(enabled=True)
    x = START.x
    done: list[Save] = []
    for _ in range(700):
        x += 0.01
        done += saves(d.pose(pose=Pose(x, START.y, START.yaw)))
        if round(d.t * 10) % 10 == 0:
            done += saves(d.send(Tick(d.t)))
    assert [a.why for a in done] == ["periodic"]


def test_a_failed_save_is_not_retried_for_the_same_standstill() -> None:
    d, here = after_drive(Policy(stood_s=2.0), save_ok=False)
    assert len(of(d.advance(30.0, pose=here), Save)) == 1
    last = d.core.status()["last_save"]
    assert isinstance(last, dict)
    assert last["ok"] is False
    d.save_ok = True
    drive(d)
    assert len(of(d.advance(3.0, pose=d.core.pose or here), Save)) == 1


def test_pose_memory_only_while_confirmed_and_throttled() -> None:
    d = Driver()
    d.boot()
    assert not of(d.advance(3.0, fit=0.6), RememberPose), "an unconfirmed pose is never remembered"
    first = of(d.pose(), RememberPose)
    assert len(first) == 1
    assert not of(d.advance(20.0), RememberPose), "a standing robot does not rewrite the file"
    writes = 0
    x = START.x
    for _ in range(100):  # 10 s of driving at 0.2 m/s
        x += 0.02
        writes += len(of(d.pose(pose=Pose(x, START.y, START.yaw)), RememberPose))
    assert 5 <= writes <= 11, writes


def test_status_record_has_the_seed_fields() -> None:
    d = Driver()
    d.boot()
    d.pose()
    rec = d.core.status()
    for key in ("state", "ready", "t", "pose", "fit", "mapping", "last_save"):
        assert key in rec
    assert rec["state"] == "ready"
    assert rec["ready"] is True
    assert rec["mapping"] is True
    assert rec["pose"] == [-0.33, 0.22, 12.0]
    assert rec["fit"] == 0.88
    statuses = of(d.actions, PublishStatus)
    assert statuses, "status is published"
    assert isinstance(statuses[-1], PublishStatus)
    assert statuses[-1].summary.startswith("ready, mapping")


def test_map_messages_cost_nothing() -> None:
    d = Driver()
    d.boot()
    d.pose()
    work = d.core.work
    for i in range(1000):
        assert d.core.handle(MapMessage(d.t + i * 5.0)) == []
    assert d.core.work == work
    assert d.core.map_messages == 1000


def test_a_standing_robot_costs_one_status_record_per_period() -> None:
    d = Driver(Policy(status_period_s=2.0))
    d.boot()
    d.pose()
    acts = d.advance(60.0)
    assert calls(acts) == []
    assert not of(acts, RememberPose)
    assert 25 <= len(of(acts, PublishStatus)) <= 32


def test_shutdown_leaves_localization_flushes_the_pose_and_stops_without_saving() -> None:
    d, here = after_drive(Policy(stood_s=1.0))
    d.pose(pose=Pose(here.x + 0.01, here.y, here.yaw))  # moved since the last (throttled) write
    acts = d.send(Shutdown(d.t))
    assert not of(acts, Save), "no save is started after SIGTERM"
    assert SetMode(True) in calls(acts)
    assert of(acts, RememberPose), "the last confirmed pose is flushed"
    assert isinstance(acts[-1], Stopped)
    assert mode_of(d) == "localization"


def test_the_stopping_line_says_what_happens_to_saves_and_to_the_mode() -> None:
    """Issue 13.8: "stopping: no new saves" read as "there were no new saves"; it says what happens now."""

    def stopping_line(d: Driver) -> str:
        logs = [a.message for a in d.send(Shutdown(d.t)) if isinstance(a, Log)]
        [line] = [m for m in logs if m.startswith("stopping:")]
        return line

    mapping, _ = after_drive(Policy(stood_s=100.0))
    assert mode_of(mapping) == "mapping"
    line = stopping_line(mapping)
    assert "no further saves (a save under way finishes; what was mapped since the last save is not kept)" in line
    assert line.endswith("; switching slam_toolbox to localization")

    plugged = Driver()
    plugged.boot()
    plugged.pose()
    plugged.driver(plugged=True)
    assert mode_of(plugged) == "localization"
    assert stopping_line(plugged).endswith("; staying in localization")


def test_shutdown_gives_up_when_slam_toolbox_does_not_answer() -> None:
    d = Driver()
    d.boot()
    d.pose()
    d.mode_ok = False
    acts = d.send(Shutdown(d.t))
    assert isinstance(acts[-1], Stopped)


_events = st.lists(
    st.one_of(
        st.tuples(st.just("pose"), st.floats(0.0, 1.0), st.floats(-0.5, 0.5)),
        st.tuples(st.just("driver"), st.booleans(), st.booleans()),
        st.tuples(st.just("tick"), st.floats(0.1, 700.0), st.just(0.0)),
        st.tuples(st.just("lost"), st.just(0.0), st.just(0.0)),
        st.tuples(st.just("modefail"), st.booleans(), st.just(0.0)),
    ),
    max_size=60,
)


@settings(max_examples=150, deadline=None)
@given(_events, st.sampled_from(["safe", "seed"]), st.integers(0, 200))
def test_never_saves_outside_mapping_nor_maps_unconfirmed_or_plugged(
    events: list[tuple[str, object, object]], order: str, nodes: int
) -> None:
    d = Driver(Policy(start_order=order, stood_s=5.0, periodic_save_s=600.0), nodes=nodes)  # type: ignore[arg-type]
    d.boot()
    x = 0.0
    for kind, a, b in events:
        if kind == "pose":
            assert isinstance(a, float) and isinstance(b, float)
            x += b
            d.pose(fit=a, pose=Pose(x, 0.0, 0.0))
        elif kind == "driver":
            assert isinstance(a, bool) and isinstance(b, bool)
            d.driver(enabled=a, plugged=b)
        elif kind == "tick":
            assert isinstance(a, float)
            d.t += a
            d.send(Tick(d.t))
        elif kind == "lost":
            d.send(PoseLost(d.t, "test"))
        else:
            assert isinstance(a, bool)
            d.mode_ok = a
        core = d.core
        if core.mode == "mapping":
            assert core.confirmed and not core.plugged and core.graph_ok
        if core.graph_ok is False:
            assert core.mode != "mapping"
    # Driver.send asserts that every Save was decided in mapping mode


def test_the_core_imports_neither_ros_nor_systemd_nor_numpy() -> None:
    import subprocess
    import sys

    from tests.helpers import REPO

    code = (
        "import sys, mapkeeper.components.supervisor, mapkeeper.components.runner\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'systemd', 'numpy'))\n"
        "print(bad)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"


# ------------------------------------------------------------------- the load check (issue 10.5)


def test_a_marker_message_built_before_the_load_cannot_answer_for_it() -> None:
    d = Driver(Policy(graph_wait_s=12.0))
    d.markers = False
    d.boot()
    assert d.core.waiting_for_graph and d.core.state == "loading"
    # the kept graph's markers, received after the load but built before it returned (a message in flight)
    d.send(GraphMarkers(d.t + 0.05, 105, 0, stamp=d.t - 0.5))
    assert d.core.waiting_for_graph and not d.core.graph_ok
    # one received before the load returned never answers, whatever its stamp
    d.send(GraphMarkers(d.t - 0.1, 105, 0, stamp=d.t + 0.5))
    assert d.core.waiting_for_graph and not d.core.graph_ok
    # the first one built after the load shows the scratch graph the failed load left
    acts = d.send(GraphMarkers(d.t + 5.0, 1, 0, stamp=d.t + 4.9))
    assert d.core.state == "no map" and not d.core.graph_ok
    [err] = messages(acts, "error")
    assert "1 node(s) after the load" in err


def test_a_marker_message_and_a_pose_with_the_loads_own_time_were_taken_before_it() -> None:
    """test_day's flake: a restart noticed in the simulator step that also publishes the scratch graph's
    markers and a pose. The runner loads the kept graph while feeding the step's first event, so the load
    returns at the step's time; the step's markers (1 node) and pose, fed next, came before the load."""
    core = Supervisor(Policy())
    core.handle(Boot(0.0, START, "last_pose.json", KEPT))
    core.handle(ModeResult(0.0, True, True))
    core.handle(LoadResult(0.0, True, node_time=0.0))
    core.handle(PoseEstimate(0.0, Pose(0.0, 0.0, 0.0), 0.9))  # on the scratch graph
    acts = core.handle(GraphMarkers(0.0, 1, 0, stamp=0.0))
    assert core.waiting_for_graph and core.state == "loading", "not an answer for the load"
    assert messages(acts, "error") == []
    acts = core.handle(GraphMarkers(5.0, 105, 0, stamp=5.0))  # the next one, built after the load
    assert core.graph_ok and not core.confirmed, "the scratch graph's pose is not kept for the check"
    assert calls(acts) == []


def test_no_marker_message_after_the_load_is_a_failed_load_and_retried() -> None:
    """An empty graph publishes nothing (publishGraph 155-157): silence is no proof of a load."""
    d = Driver(Policy(graph_wait_s=12.0, reload_retry_s=60.0))
    d.markers = False
    d.boot()
    assert calls(d.advance(11.0)) == [] and d.core.waiting_for_graph
    acts = d.advance(2.0)
    assert d.core.state == "no map"
    assert any("no graph_visualization message within 12 s after the load" in m for m in messages(acts))
    d.markers = True
    acts = d.advance(61.0)
    assert LoadGraph(KEPT, START) in calls(acts)
    assert mode_of(d) == "mapping"


def test_localization_buffer_vertices_do_not_make_a_scratch_graph_pass() -> None:
    d = Driver(Policy(min_loaded_nodes=2))
    d.markers = False
    d.boot()
    d.send(GraphMarkers(d.t + 5.0, 1, 10, stamp=d.t + 5.0))
    assert d.core.state == "no map"


# ------------------------------------------------------------- a new slam_toolbox (issue 10.6)


def mapping_after_a_drive(order: str = "safe") -> tuple[Driver, Pose]:
    d = Driver(Policy(start_order=order, stood_s=100.0))  # type: ignore[arg-type]
    d.boot()
    d.pose()
    drive(d)
    here = d.core.pose
    assert here is not None and mode_of(d) == "mapping"
    return d, here


def test_a_restarted_node_gets_the_safe_start_again_at_the_last_confirmed_pose() -> None:
    d, here = mapping_after_a_drive()
    d.markers = False
    acts = d.send(SlamPresence(d.t, "restarted", "process 2"))
    assert calls(acts) == [SetMode(True), LoadGraph(KEPT, here)], "localization first, then the kept graph"
    assert not of(acts, Ready), "READY=1 was sent once, at boot"
    assert d.core.state == "loading" and not d.core.graph_ok and not d.core.confirmed
    [warn] = messages(acts, "warning")
    assert "slam_toolbox restarted" in warn and "last confirmed pose" in warn and "lost with the old node" in warn
    assert calls(d.advance(3.0, pose=here)) == [], "its scratch graph's poses are never trusted"
    d.send(GraphMarkers(d.t, 105, 0, stamp=d.t))
    assert graph_ok(d)
    d.pose(pose=here)
    assert mode_of(d) == "mapping"
    assert d.core.status()["slam_restarts"] == 1
    assert d.core.status()["save_pending"] is None, "the old node's unsaved drive is gone: nothing to save"


def test_a_restart_in_seed_order_loads_the_graph_too() -> None:
    """The respawned node loaded map_file_name at the launch file's start pose; deserialize replaces that."""
    d, here = mapping_after_a_drive("seed")
    acts = d.send(SlamPresence(d.t, "restarted"))
    assert calls(acts) == [SetMode(True), LoadGraph(KEPT, here)]
    assert d.core.graph_ok
    d.send(SlamPresence(d.t, "restarted"))
    assert LoadGraph(KEPT, here) in calls(d.actions[-5:]), "every restart, not only the first"


def test_while_slam_toolbox_is_gone_nothing_is_asked_of_it_and_the_same_node_back_resumes() -> None:
    d, here = mapping_after_a_drive()
    acts = d.send(SlamPresence(d.t, "gone"))
    assert calls(acts) == []
    assert d.core.state == "slam_toolbox gone" and d.core.status()["ready"] is False
    assert calls(d.advance(30.0, pose=here)) == []
    d.send(SlamPresence(d.t, "back"))
    assert d.core.graph_ok, "the same node (a discovery hiccup): its graph is still the kept one"
    d.pose(pose=here)
    assert d.core.state == "ready"


def test_sigterm_while_slam_toolbox_is_gone_stops_at_once() -> None:
    d, _ = mapping_after_a_drive()
    d.send(SlamPresence(d.t, "gone"))
    acts = d.send(Shutdown(d.t))
    assert calls(acts) == [] and isinstance(acts[-1], Stopped)


# ------------------------------------------------------------------------- a full disk (issue 14.7)


def test_a_save_failed_outside_the_graph_is_tried_again_later_a_refused_one_is_not() -> None:
    policy = Policy(stood_s=5.0, save_retry_s=300.0, periodic_save_s=3600.0)
    for transient, expect in ((True, ["after a drive"]), (False, [])):
        d, here = after_drive(policy, save_ok=False)
        d.save_transient = transient
        assert len(saves(d.advance(6.0, pose=here))) == 1
        last = d.core.status()["last_save"]
        assert isinstance(last, dict) and last["ok"] is False and last["why"] == "after a drive"
        assert d.core.status()["mapping"] is True, "the supervisor carries on"
        assert not saves(d.advance(290.0, pose=here))
        assert [a.why for a in saves(d.advance(15.0, pose=here))] == expect
    logs = messages(d.actions, "error")
    assert not any("trying again" in m for m in logs), "a guard's verdict on the graph waits for the next drive"


def test_a_pose_published_after_the_load_confirms_once_the_graph_check_passes() -> None:
    """Only processed scans publish a pose (slam_toolbox_common.cpp 614): the one after the load is the only
    one a standing robot gets, and it arrives before the graph markers; one from before the load never counts."""
    core = Supervisor(Policy())
    core.handle(Boot(0.0, START, "last_pose.json", KEPT))
    core.handle(ModeResult(0.1, True, True))
    core.handle(PoseEstimate(0.15, START, 0.9))  # on the scratch graph, before the load returned
    core.handle(LoadResult(0.2, True, node_time=0.2))
    assert core.waiting_for_graph and not core.confirmed
    acts = core.handle(GraphMarkers(5.0, 105, 0, stamp=4.9))
    assert core.graph_ok and not core.confirmed, "the pose from before the load is forgotten"
    assert calls(acts) == []
    core = Supervisor(Policy())
    core.handle(Boot(0.0, START, "last_pose.json", KEPT))
    core.handle(ModeResult(0.1, True, True))
    core.handle(LoadResult(0.2, True, node_time=0.2))
    core.handle(PoseEstimate(0.3, START, 0.9))  # the first scan processed after the load
    acts = core.handle(GraphMarkers(5.0, 105, 0, stamp=4.9))
    assert core.confirmed and calls(acts) == [SetMode(False)], "confirmed by it: mapping"
