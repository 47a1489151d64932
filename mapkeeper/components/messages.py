"""What flows between the supervisor core and its runner: events in, actions out (plain frozen records).

The core (:mod:`.supervisor`) turns each :data:`Event` into a list of :data:`Action`; the runner
(:mod:`.runner`) executes them against slam_toolbox, the map store and the pose memory and feeds the
results back as events (:class:`ModeResult`, :class:`LoadResult`, :class:`SaveResult`). What
slam_toolbox publishes on its own comes from the event source: the pose per scan, /map, the graph
markers (:class:`GraphMarkers`) and whether the node is there at all (:class:`SlamPresence`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from mapkeeper.components.backend import Pose

__all__ = [
    "Action",
    "Boot",
    "DriverState",
    "Event",
    "GraphMarkers",
    "LoadGraph",
    "LoadResult",
    "Log",
    "MapMessage",
    "ModeResult",
    "PoseEstimate",
    "PoseLost",
    "PublishStatus",
    "Ready",
    "RememberPose",
    "Save",
    "SaveResult",
    "SaveWhy",
    "SetMode",
    "Shutdown",
    "SlamPresence",
    "Stopped",
    "Tick",
]

SaveWhy = Literal["after a drive", "periodic"]
"""Why the supervisor saves (the store's growth guards weigh both against the motion)."""

# ----------------------------------------------------------------------------------------------- events


@dataclass(frozen=True)
class Boot:
    """The process started: where the robot believes it stands and whether a kept graph exists."""

    now: float
    start_pose: Pose
    start_source: str
    kept_graph: str
    """The kept graph's base path (no extension), as deserialize_map takes it."""


@dataclass(frozen=True)
class PoseEstimate:
    """slam_toolbox's pose for one processed scan, with the scan's fit score (0..1)."""

    now: float
    pose: Pose
    fit: float


@dataclass(frozen=True)
class PoseLost:
    """Something outside the fit score says the pose is not to be trusted (e.g. a localizer failure)."""

    now: float
    reason: str


@dataclass(frozen=True)
class DriverState:
    """The base driver's state: wheels enabled, and its plugged-in belief (a voltage step)."""

    now: float
    enabled: bool
    plugged: bool


@dataclass(frozen=True)
class Tick:
    """A timer tick (about once a second): standing time, periodic saves, retries, status."""

    now: float


@dataclass(frozen=True)
class MapMessage:
    """/map arrived (every map_update_interval, changed or not). Deliberately carries nothing."""

    now: float


@dataclass(frozen=True)
class ModeResult:
    """The answer to a :class:`SetMode`."""

    now: float
    localization: bool
    ok: bool
    error: str = ""


@dataclass(frozen=True)
class LoadResult:
    """The answer to :class:`LoadGraph`: the deserialize_map call returned (its response is empty, so
    ``ok`` only says the call went through; the graph markers built after it tell what loaded).

    ``node_time`` is the newest time of slam_toolbox's own clock the backend had seen when the call
    returned (a scan's stamp), None when it had seen none.
    """

    now: float
    ok: bool
    error: str = ""
    node_time: float | None = None


@dataclass(frozen=True)
class GraphMarkers:
    """One /slam_toolbox/graph_visualization message, counted (:func:`.slamview.count_graph`).

    ``stamp`` is when the node built it, on its own clock (the DELETEALL marker's header stamp): one
    stamped before a load's ``node_time`` was built before the load returned and cannot answer for it.
    """

    now: float
    nodes: int
    localization: int
    stamp: float | None = None


@dataclass(frozen=True)
class SlamPresence:
    """slam_toolbox left the ROS graph, came back, or is a new process (:class:`.slamview.IncarnationWatch`)."""

    now: float
    change: Literal["gone", "back", "restarted"]
    detail: str = ""


@dataclass(frozen=True)
class SaveResult:
    """The answer to a :class:`Save`: ``ok`` only when the store committed a verified version."""

    now: float
    why: SaveWhy
    ok: bool
    detail: str = ""
    transient: bool = False
    """The save failed for a reason outside the graph (disk full, store locked, node not answering):
    the same graph may be kept by trying again later."""


@dataclass(frozen=True)
class Shutdown:
    """SIGTERM/SIGINT: stop starting things, leave slam_toolbox in localization, flush the pose."""

    now: float


Event = (
    Boot
    | PoseEstimate
    | PoseLost
    | DriverState
    | Tick
    | MapMessage
    | GraphMarkers
    | SlamPresence
    | ModeResult
    | LoadResult
    | SaveResult
    | Shutdown
)

# ---------------------------------------------------------------------------------------------- actions


@dataclass(frozen=True)
class SetMode:
    """Call set_localization_mode(localization)."""

    localization: bool


@dataclass(frozen=True)
class LoadGraph:
    """deserialize_map(filename, LOCALIZE_AT_POSE, pose) under the store lock."""

    filename: str
    pose: Pose


@dataclass(frozen=True)
class Save:
    """Save through the store's transaction: serialize_map + save_map + commit with the motion since the
    last save (the growth guards weigh the graph's growth against it)."""

    why: SaveWhy
    driven_m: float
    turned_rad: float


@dataclass(frozen=True)
class RememberPose:
    """Write last_pose.json (atomically)."""

    pose: Pose
    fit: float
    now: float


@dataclass(frozen=True)
class PublishStatus:
    """Publish the status record (and STATUS= to systemd when ``summary`` changed)."""

    record: dict[str, object]
    summary: str


@dataclass(frozen=True)
class Ready:
    """READY=1: the first mode call succeeded."""


@dataclass(frozen=True)
class Log:
    """A decision worth a journal line."""

    level: Literal["info", "warning", "error"]
    message: str


@dataclass(frozen=True)
class Stopped:
    """Shutdown finished: the runner may exit."""


@dataclass(frozen=True)
class GraphWait:
    """Waiting for a graph_visualization message received after ``since`` and, when both stamps are known,
    built at or after ``node_since`` (slam_toolbox's clock), until ``deadline``."""

    since: float
    deadline: float
    what: str
    node_since: float | None = None

    def after(self, now: float) -> bool:
        """Whether an event received at ``now`` came after the load returned.

        Strictly after: an event with the load's own time was taken before the load's result, so it was
        built on the graph the load replaced. The simulator's step makes its scan, pose and markers before
        the runner acts on the step's first event (a restart noticed in the step that also publishes the
        markers: its load returns at the step's time). The ROS 2 backend stamps a callback at receipt, and
        rclpy's executor runs ready subscriptions before a ready client's response in one wait
        (rclpy/executors.py 648-670), whose future the load's result is read after.
        """
        return now > self.since

    def answers(self, ev: GraphMarkers) -> bool:
        """Whether ``ev`` was built after what is waited for.

        The stamp test is not strict: while /clock stands still (a paused replay) node_->now() is the
        newest /clock, which a scan's stamp can equal, and every later message carries that same stamp.
        """
        if not self.after(ev.now):
            return False
        return self.node_since is None or ev.stamp is None or ev.stamp >= self.node_since


Action = SetMode | LoadGraph | Save | RememberPose | PublishStatus | Ready | Log | Stopped
