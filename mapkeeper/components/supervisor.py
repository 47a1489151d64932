"""The supervisor core: events in, decisions out. No ROS, no systemd, no files.

The rules come from the seed's nav_supervisor (set_mapping, keep_map, the plugged-in rule) and from the
slam_toolbox 2.6.10 traps in FIELD_NOTES.md:

- Localization first. map_and_localization_slam_toolbox_node starts in *mapping* whatever ``mode`` says,
  and only set_localization_mode(true) creates its /initialpose subscriber, so the very first decision is
  ``SetMode(localization=True)``; nothing else happens until it succeeded.
- Start order (``slam.start_order``): ``safe`` = the node started without map_file_name, so after the
  mode call the kept graph is loaded with deserialize_map(match_type 3 LOCALIZE_AT_POSE, start pose);
  ``seed`` = the node loaded map_file_name + map_start_pose itself at launch (its first scan already
  became a permanent node), the supervisor only makes the mode call. Either way the running graph is
  checked before it is trusted: a failed load leaves a scratch graph of a node or two. The check is the
  first graph_visualization message received and *built after* the load returned (its stamp against the
  load's ``node_time``, both on slam_toolbox's clock), counting permanent node markers only
  (:func:`.slamview.count_graph`); none within
  ``graph_wait_s`` is a failed load too (an empty graph publishes no markers at all). A pose published
  after the load returned is kept for when the check passes: a standing robot publishes no other.
- A new slam_toolbox (:class:`SlamPresence` ``restarted``: launch respawned a node that died) starts in
  mapping with an empty graph. The supervisor forgets mode, graph, confirmation and unsaved motion and
  runs the safe start again, whatever the start order (a respawned seed-order node loaded the graph at
  the launch file's stale start pose; deserializing replaces it): localization first, then the kept
  graph at the last confirmed pose. While the node is ``gone`` nothing is asked of it.
- Mapping only while the pose is confirmed (fit >= confirm_fit, lost below lost_fit) and the robot is
  not plugged in (charger or stand: spinning wheels put phantom nodes into the graph); back to
  localization the moment either stops being true.
- Saves only in mapping mode (in localization serialize_map writes nothing yet answers 0): after a drive
  (wheels were on, are off, the robot stood longer than ``stood_s``) and every ``periodic_save_s`` while
  mapping. Both only when the graph can have changed since the last save (mapping while driving), so an
  idle robot does not push good versions out of the history. A save that failed for a reason outside
  the graph (a full disk, the store locked, slam_toolbox not answering: ``SaveResult.transient``) is tried
  again every ``save_retry_s``; a guard's refusal of the graph itself waits for the next drive.
- The pose is remembered while confirmed, throttled. Nothing on the hot path: a pose per processed scan
  is a few float operations, /map and the graph markers every map_update_interval are counted.

The runner (:mod:`.runner`) executes the returned actions and feeds the results back as events.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from mapkeeper.components.backend import Pose

# The records live in .messages and the rules' numbers in .policy; they are re-exported here, so callers
# may import them from either.
from mapkeeper.components.messages import (
    Action,
    Boot,
    DriverState,
    Event,
    GraphMarkers,
    GraphWait,
    LoadGraph,
    LoadResult,
    Log,
    MapMessage,
    ModeResult,
    PoseEstimate,
    PoseLost,
    PublishStatus,
    Ready,
    RememberPose,
    Save,
    SaveResult,
    SaveWhy,
    SetMode,
    Shutdown,
    SlamPresence,
    Stopped,
    Tick,
)
from mapkeeper.components.policy import Policy

__all__ = [  # noqa: RUF022 (the core's own names first, then the records it re-exports)
    "Policy",
    "Supervisor",
    "Action", "Boot", "DriverState", "Event", "GraphMarkers", "LoadGraph", "LoadResult", "Log", "MapMessage",
    "ModeResult", "PoseEstimate", "PoseLost", "PublishStatus", "Ready", "RememberPose", "Save", "SaveResult",
    "SetMode", "Shutdown", "SlamPresence", "Stopped", "Tick",
]  # fmt: skip

_STILL_M = _STILL_RAD = 1e-3
"""Pose changes below these are numerical noise of a standing robot, not driving."""


# ----------------------------------------------------------------------------------------------- core


@dataclass
class _LastSave:
    t: float
    why: SaveWhy
    ok: bool
    detail: str


@dataclass
class Supervisor:
    """The state machine. Feed every event to :meth:`handle`; execute the actions it returns in order."""

    policy: Policy
    state: str = "booting"
    mode: Literal["unknown", "localization", "mapping"] = "unknown"
    """What slam_toolbox is known to be in; "unknown" counts as mapping (the node starts in mapping)."""
    ready_sent: bool = False
    graph_ok: bool = False
    confirmed: bool = False
    plugged: bool = False
    enabled: bool = False
    pose: Pose | None = None
    fit: float | None = None
    stopping: bool = False
    map_messages: int = 0
    work: int = 0
    """Number of events that produced any action: the hot path must not move it."""
    slam_running: bool | None = None
    """Whether slam_toolbox is on the ROS graph (None: not seen yet, assumed there)."""
    restarts: int = 0
    """New slam_toolbox processes seen since boot."""
    _kept_graph: str = ""
    _start_pose: Pose = field(default_factory=lambda: Pose(0.0, 0.0, 0.0))
    _start_source: str = "default"
    _pending_mode: bool | None = None
    _mode_retry_at: float = 0.0
    _need_graph: bool = False
    """The kept graph must be (re)established once the node is in localization (boot, restart)."""
    _reload: bool = False
    """Load with deserialize_map even in seed order (after a restart)."""
    _graph_busy: bool = False
    _graph_wait: GraphWait | None = None
    _graph_retry_at: float = math.inf
    _graph_nodes: int | None = None
    _last_confirmed: Pose | None = None
    _pose_after_load: PoseEstimate | None = None
    _save_busy: bool = False
    _save_retry_at: float | None = None
    _dirty: bool = False
    _driven_m: float = 0.0
    _turned_rad: float = 0.0
    _prev_mapping_pose: Pose | None = None
    _stood_since: float | None = None
    _periodic_from: float = 0.0
    _last_save: _LastSave | None = None
    _pose_written: Pose | None = None
    _pose_written_t: float = -math.inf
    _status_t: float = -math.inf
    _status_key: tuple[object, ...] = ()
    _summary: str = ""
    _now: float = 0.0
    _give_up: bool = False
    _retry_why: SaveWhy = "after a drive"

    @property
    def waiting_for_graph(self) -> bool:
        """True while a graph_visualization message built after the load (or launch) is awaited."""
        return self._graph_wait is not None

    # ------------------------------------------------------------------------------------------ entry

    def handle(self, event: Event) -> list[Action]:
        """Apply one event; return the decisions it causes (usually none on the hot path)."""
        self._now = event.now
        out: list[Action] = []
        if isinstance(event, PoseEstimate):
            self._on_pose(event, out)
        elif isinstance(event, MapMessage):
            self.map_messages += 1
            return out
        elif isinstance(event, GraphMarkers):
            self._on_markers(event, out)
        elif isinstance(event, Tick):
            pass  # time itself is the news: standing time, periodic saves, retries, status (in _decide)
        elif isinstance(event, DriverState):
            self._on_driver(event, out)
        elif isinstance(event, PoseLost):
            if self.confirmed:
                out.append(Log("warning", f"pose lost: {event.reason}"))
            self.confirmed = False
        elif isinstance(event, ModeResult):
            self._on_mode_result(event, out)
        elif isinstance(event, LoadResult):
            self._on_load_result(event, out)
        elif isinstance(event, SlamPresence):
            self._on_presence(event, out)
        elif isinstance(event, SaveResult):
            self._on_save_result(event, out)
        elif isinstance(event, Boot):
            self._on_boot(event, out)
        elif isinstance(event, Shutdown):
            self._on_shutdown(out)
        self._decide(out)
        if out:
            self.work += 1
        return out

    # --------------------------------------------------------------------------------------- handlers

    def _on_boot(self, ev: Boot, out: list[Action]) -> None:
        self._kept_graph = ev.kept_graph
        self._start_pose = ev.start_pose
        self._start_source = ev.start_source
        self._need_graph = True
        self.state = "starting"
        p = ev.start_pose
        out.append(
            Log(
                "info",
                f"start ({self.policy.start_order} order): slam_toolbox to localization first; start pose "
                f"x {p.x:.3f} y {p.y:.3f} yaw {math.degrees(p.yaw):.1f} deg from {ev.start_source}",
            )
        )

    def _on_pose(self, ev: PoseEstimate, out: list[Action]) -> None:
        if not self.graph_ok:
            # before the kept graph is loaded and checked, the pose is on a scratch map: never trust it.
            # One from after the load returned is on the loaded graph (if it loaded): kept for the check,
            # because a standing robot publishes no other (only processed scans publish a pose)
            wait = self._graph_wait
            if wait is not None and wait.after(ev.now):
                self._pose_after_load = ev
            return
        if self.mode == "mapping" and self._prev_mapping_pose is not None:
            step = self._prev_mapping_pose.distance_to(ev.pose)
            turn = self._prev_mapping_pose.turn_to(ev.pose)
            if step <= self.policy.max_step_m and (step > _STILL_M or turn > _STILL_RAD):
                self._driven_m += step
                self._turned_rad += turn
                self._dirty = True
        self._prev_mapping_pose = ev.pose if self.mode == "mapping" else None
        self.pose = ev.pose
        self.fit = ev.fit
        if ev.fit >= self.policy.confirm_fit:
            if not self.confirmed:
                out.append(Log("info", f"pose confirmed (fit {ev.fit:.2f})"))
            self.confirmed = True
        elif ev.fit < self.policy.lost_fit:
            if self.confirmed:
                out.append(Log("warning", f"pose lost (fit {ev.fit:.2f} < {self.policy.lost_fit})"))
            self.confirmed = False
        if self.confirmed:
            self._last_confirmed = ev.pose
        if self.confirmed and self._pose_due(ev.pose, ev.now):
            self._pose_written = ev.pose
            self._pose_written_t = ev.now
            out.append(RememberPose(ev.pose, ev.fit, ev.now))

    def _pose_due(self, pose: Pose, now: float) -> bool:
        last = self._pose_written
        if last is None:
            return True
        if now - self._pose_written_t < self.policy.pose_write_interval_s:
            return False
        return (
            last.distance_to(pose) >= self.policy.pose_write_move_m
            or last.turn_to(pose) >= self.policy.pose_write_turn_rad
        )

    def _on_driver(self, ev: DriverState, out: list[Action]) -> None:
        if ev.plugged != self.plugged:
            out.append(Log("info", "plugged in: no mapping" if ev.plugged else "unplugged"))
        self.plugged = ev.plugged
        if self.enabled and not ev.enabled:
            self._stood_since = ev.now
        elif ev.enabled:
            self._stood_since = None
            if self.mode == "mapping":
                self._dirty = True
        self.enabled = ev.enabled

    def _on_mode_result(self, ev: ModeResult, out: list[Action]) -> None:
        self._pending_mode = None
        if not ev.ok:
            self.mode = "unknown" if ev.localization else self.mode
            if self.stopping:
                self._give_up = True
            self._mode_retry_at = ev.now + self.policy.retry_s
            out.append(
                Log("error", f"set_localization_mode({str(ev.localization).lower()}) failed: {ev.error}; retrying")
            )
            return
        self.mode = "localization" if ev.localization else "mapping"
        self._prev_mapping_pose = None
        if not ev.localization:
            self._periodic_from = ev.now
        out.append(
            Log(
                "info",
                "slam_toolbox: localization only"
                if ev.localization
                else "slam_toolbox: mapping - the kept map grows with this drive",
            )
        )
        if ev.localization and not self.ready_sent:
            self.ready_sent = True
            out.append(Ready())
        if ev.localization and self._need_graph and not self.stopping:
            self._start_graph(ev.now, out)

    def _start_graph(self, now: float, out: list[Action]) -> None:
        self._need_graph = False
        self._graph_busy = True
        self.state = "loading"
        if self.policy.start_order == "safe" or self._reload:
            out.append(LoadGraph(self._kept_graph, self._start_pose))
        else:
            # the node loaded map_file_name at launch: any message it builds from now on shows that graph
            self._graph_wait = GraphWait(now, now + self.policy.graph_wait_s, "the graph loaded at launch")

    def _on_load_result(self, ev: LoadResult, out: list[Action]) -> None:
        if not self._graph_busy:
            return  # a restart in between made this load void
        if not ev.ok:
            self._graph_failed(ev.now, ev.error, out)
            return
        self._graph_wait = GraphWait(ev.now, ev.now + self.policy.graph_wait_s, "the load", ev.node_time)

    def _on_markers(self, ev: GraphMarkers, out: list[Action]) -> None:
        if self._graph_nodes != ev.nodes:
            self._graph_nodes = ev.nodes
        wait = self._graph_wait
        if wait is None or not wait.answers(ev):
            return  # built before the load: it cannot tell whether the load worked
        self._graph_wait = None
        self._graph_busy = False
        if ev.nodes < self.policy.min_loaded_nodes:
            self._graph_failed(
                ev.now,
                f"the running graph has {ev.nodes} node(s) after {wait.what}: the load failed and the node maps "
                "from scratch",
                out,
            )
            return
        self._reload = False
        self.graph_ok = True
        self._graph_retry_at = math.inf
        self.state = "placing"
        out.append(Log("info", f"kept graph running ({ev.nodes} nodes); waiting for the scan to confirm the pose"))
        pending, self._pose_after_load = self._pose_after_load, None
        if pending is not None:
            self._on_pose(pending, out)

    def _graph_failed(self, now: float, why: str, out: list[Action]) -> None:
        self._graph_busy = False
        self._graph_wait = None
        self._pose_after_load = None
        self.graph_ok = False
        self.confirmed = False
        self.state = "no map"
        self._graph_retry_at = now + self.policy.reload_retry_s
        out.append(Log("error", f"kept graph not running: {why}; no mapping, no saves, no pose memory"))

    def _on_presence(self, ev: SlamPresence, out: list[Action]) -> None:
        detail = f" ({ev.detail})" if ev.detail else ""
        if ev.change == "gone":
            self.slam_running = False
            self.confirmed = False
            self.mode = "unknown"  # asked again once it is back
            self.state = "slam_toolbox gone"
            out.append(Log("error", f"slam_toolbox left the ROS graph{detail}: no mapping, no saves until it is back"))
            return
        self.slam_running = True
        if ev.change == "back":
            out.append(Log("warning", f"slam_toolbox is back (the same node){detail}"))
            if self.state == "slam_toolbox gone":
                self.state = "placing" if self.graph_ok else "starting"
            return
        self.restarts += 1
        if self._last_confirmed is not None:
            self._start_pose = self._last_confirmed
            self._start_source = "the last confirmed pose before the restart"
        p = self._start_pose
        unsaved = " (what was mapped since the last save is lost with the old node)" if self._dirty else ""
        out.append(
            Log(
                "warning",
                f"slam_toolbox restarted (a new node on the ROS graph{detail}){unsaved}: safe start again: "
                f"localization first, then the kept graph at x {p.x:.3f} y {p.y:.3f} "
                f"yaw {math.degrees(p.yaw):.1f} deg ({self._start_source})",
            )
        )
        self.mode = "unknown"
        self.graph_ok = False
        self.confirmed = False
        self._graph_busy = False
        self._graph_wait = None
        self._pose_after_load = None
        self._graph_retry_at = math.inf
        self._need_graph = True
        self._reload = True
        self._mode_retry_at = ev.now
        self._give_up = False
        self._dirty = False
        self._driven_m = 0.0
        self._turned_rad = 0.0
        self._prev_mapping_pose = None
        self._stood_since = None
        self._save_retry_at = None
        self.state = "starting"

    def _on_save_result(self, ev: SaveResult, out: list[Action]) -> None:
        self._save_busy = False
        self._last_save = _LastSave(ev.now, ev.why, ev.ok, ev.detail)
        self._periodic_from = ev.now
        self._save_retry_at = None
        if ev.ok:
            self._dirty = False
            self._driven_m = 0.0
            self._turned_rad = 0.0
            self._stood_since = None
            out.append(Log("info", f"map kept ({ev.why}): {ev.detail}"))
            return
        # not again for the same standstill: the next drive or the next period retries, and a failure
        # outside the graph (disk full, store locked) is tried again after save_retry_s
        self._stood_since = None
        again = ""
        if ev.transient:
            self._save_retry_at = ev.now + self.policy.save_retry_s
            self._retry_why = ev.why
            again = f"; the kept map is unchanged, trying again in {self.policy.save_retry_s:.0f} s"
        out.append(Log("error", f"map NOT kept ({ev.why}): {ev.detail}{again}"))

    def _on_shutdown(self, out: list[Action]) -> None:
        if self.stopping:
            return
        self.stopping = True
        self.state = "stopping"
        mode = "switching slam_toolbox to localization" if self.mode != "localization" else "staying in localization"
        out.append(
            Log(
                "info",
                "stopping: no further saves (a save under way finishes; what was mapped since the last save is "
                f"not kept); {mode}",
            )
        )
        if self.confirmed and self.pose is not None and self.pose != self._pose_written and self.fit is not None:
            out.append(RememberPose(self.pose, self.fit, self._now))
            self._pose_written = self.pose

    # ----------------------------------------------------------------------------------------- policy

    def _want_mapping(self) -> bool:
        return self.graph_ok and self.confirmed and not self.plugged and not self.stopping

    def _decide(self, out: list[Action]) -> None:
        now = self._now
        if self.state == "booting":
            return
        wait = self._graph_wait
        if wait is not None and now >= wait.deadline:
            self._graph_failed(
                now,
                f"no graph_visualization message within {self.policy.graph_wait_s:.0f} s after {wait.what}: the "
                "graph is empty or slam_toolbox does not publish it",
                out,
            )
        busy = self._pending_mode is not None or self._save_busy or self._graph_busy
        if self.slam_running is False:
            busy = True  # nothing to ask of a node that is not there
        if not busy:
            want_loc = not self.ready_sent or not self._want_mapping()
            current_loc = self.mode == "localization"
            if want_loc != current_loc and now >= self._mode_retry_at and not self._give_up:
                if self.mode == "mapping" and want_loc and not self.stopping:
                    why = "plugged in" if self.plugged else "pose not confirmed"
                    out.append(Log("info", f"back to localization: {why}"))
                self._pending_mode = want_loc
                out.append(SetMode(localization=want_loc))
                busy = True
        if (
            not busy
            and not self.stopping
            and not self.graph_ok
            and self.mode == "localization"
            and (self._need_graph or now >= self._graph_retry_at)
        ):
            self._start_graph(now, out)
            busy = True
        if not busy and not self.stopping and self.mode == "mapping":
            due = self._save_due(now)
            if due is not None:
                self._save_busy = True
                out.append(Save(due, round(self._driven_m, 3), round(self._turned_rad, 3)))
        if (
            self.stopping
            and self._pending_mode is None
            and (self.mode == "localization" or self._give_up or self.slam_running is False)
        ):
            self._emit_status(out, force=True)
            out.append(Stopped())
            return
        self._update_state()
        self._emit_status(out, force=False)

    def _save_due(self, now: float) -> SaveWhy | None:
        if not self._dirty:
            return None
        p = self.policy
        if self._save_retry_at is not None and now >= self._save_retry_at:
            self._save_retry_at = None
            return self._retry_why
        if (
            p.save_after_drive
            and not self.enabled
            and self._stood_since is not None
            and now - self._stood_since > p.stood_s
        ):
            return "after a drive"
        if now - self._periodic_from >= p.periodic_save_s:
            return "periodic"
        return None

    def _update_state(self) -> None:
        if self.stopping or self.state in ("booting", "starting", "loading", "no map", "slam_toolbox gone"):
            return
        if self.confirmed:
            self.state = "ready"
        elif self.state == "ready":
            self.state = "lost"

    # ----------------------------------------------------------------------------------------- status

    def status(self) -> dict[str, object]:
        """The status record (the seed's /nav/status shape plus the map-keeping fields)."""
        pose = None
        if self.pose is not None:
            pose = [round(self.pose.x, 3), round(self.pose.y, 3), round(math.degrees(self.pose.yaw), 1)]
        last = None
        if self._last_save is not None:
            s = self._last_save
            last = {"t": round(s.t, 1), "why": s.why, "ok": s.ok, "result": s.detail}
        pending: str | None = None
        if self._dirty and self.mode == "mapping":
            pending = "after a drive" if self._stood_since is not None else "drive in progress"
        elif self._dirty:
            pending = "waiting for mapping mode"
        return {
            "state": self.state,
            "ready": self.confirmed and self.graph_ok,
            "t": round(self._now, 1),
            "pose": pose,
            "fit": None if self.fit is None else round(self.fit, 2),
            "mapping": self.mode == "mapping",
            "mode": self.mode,
            "plugged": self.plugged,
            "enabled": self.enabled,
            "graph_nodes": self._graph_nodes,
            "start": self._start_source,
            "slam_restarts": self.restarts,
            "last_save": last,
            "save_pending": pending,
        }

    def _emit_status(self, out: list[Action], *, force: bool) -> None:
        key = (
            self.state,
            self.confirmed,
            self.mode,
            self.plugged,
            self._last_save.t if self._last_save else None,
            self._graph_nodes,
        )
        periodic = self._now - self._status_t >= self.policy.status_period_s
        if not (force or key != self._status_key or periodic):
            return
        self._status_key = key
        self._status_t = self._now
        summary = f"{self.state}, {'mode unknown' if self.mode == 'unknown' else self.mode}"
        if self._last_save is not None:
            summary += f", last save {'ok' if self._last_save.ok else 'FAILED'} ({self._last_save.why})"
        self._summary = summary
        out.append(PublishStatus(self.status(), summary))
