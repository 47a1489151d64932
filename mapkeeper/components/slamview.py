"""What the supervisor reads off slam_toolbox's messages and the ROS graph, the same for both backends.

These are the rules the rclpy backend (:mod:`.ros2`) and the simulator (:mod:`.sim`, :mod:`.simdrive`)
share, kept free of rclpy so that the fast tests check exactly the code the robot runs:

- :func:`count_graph` reads a /slam_toolbox/graph_visualization MarkerArray the way upstream builds it.
  slam_toolbox 2.6.10 src/loop_closure_assistant.cpp publishGraph() (lines 149-265) publishes nothing
  for an empty graph (155-157), else one DELETEALL marker (178-181), one SPHERE marker per graph vertex
  in namespace ``slam_toolbox`` (183-205, via include/slam_toolbox/visualization_utils.hpp toMarker
  31-56), its id the vertex id and ``color.g`` 0.0 for a permanent vertex or 1.0 for a vertex of the
  localization buffer (188), then two LINE_LIST markers in namespace ``slam_toolbox_edges`` with ids 0
  and 1 (207-260). ``len(markers)`` is therefore nodes + 3, and a one-node scratch graph reads as 4.
  Only the permanent SPHERE markers are the kept graph's nodes: localization mode adds up to
  scan_buffer_size temporary vertices (lib/karto_sdk/src/Mapper.cpp AddScanToLocalizationBuffer
  2943-2967), which must not make a failed load look like a loaded graph.
- :class:`IncarnationWatch` tells a restarted slam_toolbox from the one the supervisor set up. A node
  that dies under ``ros2 launch`` does not make launch exit non-zero (launch humble
  launch/launch_service.py run_async: ``return_code`` is set to 1 only on an exception, lines 274-355),
  so systemd's ``Restart=on-failure`` never sees it; launch's respawn brings the node back as a new
  process, in mapping mode with an empty graph. Every new process has new DDS endpoints: the GIDs of
  its publishers (rclpy humble rclpy/node.py get_publishers_info_by_topic, 1893-1921; each
  TopicEndpointInfo carries ``endpoint_gid``) are ones never seen before. A GID-set is the one signal
  that is exact on the real node (no counter or stamp of slam_toolbox resets reliably: the graph marker
  count grows back within one map_update_interval, a dead node's endpoints can linger for the DDS
  lease) and that the simulator can model without pretending (one GID per incarnation).
- :class:`StampRing` pairs a pose with the scan that produced it: slam_toolbox stamps the pose with
  the scan's header stamp (src/slam_toolbox_common.cpp publishPose 624-645, called with
  ``scan->header.stamp`` at 614), so the fit is scored against that scan, not the newest one.
- :class:`StaticTree` turns /tf_static into the lidar's mounting on the base (:class:`Mount`): the pose
  is the robot's (karto's corrected pose, of base_frame), the scan's readings are in the lidar's frame,
  which real robots mount turned (a TurtleBot4's RPLIDAR: 90 deg about z) or upside down; scoring a
  scan as if it sat on base_frame scores a rotated scan (found on the comprobo22 TurtleBot4 drive).
- :func:`check_set_bool` reads a std_srvs/SetBool response: ``success`` false is a failed call, even
  though 2.6.10's map_and_localization always answers true (src/experimental/slam_toolbox_map_and_localization.cpp 55).
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Hashable, Iterable
from dataclasses import dataclass
from typing import Generic, Literal, TypeVar

from mapkeeper.components.backend import Pose, wrap_angle
from mapkeeper.errors import SlamError

__all__ = [
    "ADD",
    "DELETEALL",
    "EDGES_NS",
    "LINE_LIST",
    "NODES_NS",
    "SPHERE",
    "GraphCount",
    "GraphMarker",
    "IncarnationWatch",
    "Mount",
    "Presence",
    "StampRing",
    "StaticTree",
    "check_set_bool",
    "count_graph",
]

# visualization_msgs/msg/Marker.msg (common_interfaces humble, lines 9, 12, 20, 23)
SPHERE = 2
LINE_LIST = 5
ADD = 0
DELETEALL = 3
NODES_NS = "slam_toolbox"
EDGES_NS = "slam_toolbox_edges"


@dataclass(frozen=True)
class GraphMarker:
    """The fields of one visualization_msgs/Marker that tell what it stands for."""

    ns: str
    id: int
    type: int
    action: int
    color_g: float = 0.0
    points: int = 0
    """len(points): the LINE_LIST markers carry two points per edge."""


@dataclass(frozen=True)
class GraphCount:
    """One graph_visualization message, counted: ``nodes`` permanent vertices, ``localization`` temporary."""

    nodes: int
    localization: int
    markers: int


def count_graph(markers: Iterable[GraphMarker]) -> GraphCount:
    """Permanent and localization-buffer vertices of one graph_visualization message (see module doc)."""
    nodes = loc = total = 0
    for m in markers:
        total += 1
        if m.ns == NODES_NS and m.type == SPHERE and m.action == ADD:
            if m.color_g > 0.5:
                loc += 1
            else:
                nodes += 1
    return GraphCount(nodes, loc, total)


Presence = Literal["gone", "back", "restarted"]


class IncarnationWatch:
    """Follows the set of slam_toolbox's publisher GIDs; reports when it left, came back, or is new.

    The first non-empty set is the node the supervisor starts with (no report). Afterwards a GID never
    seen before is a new process (``restarted``; the old GID may linger until its DDS lease ends), an
    empty set is ``gone``, and the old GIDs reappearing after that is ``back`` (a discovery hiccup,
    the same node).
    """

    def __init__(self) -> None:
        self._known: set[bytes] = set()
        self._present: bool | None = None

    @property
    def present(self) -> bool | None:
        """Whether slam_toolbox is on the graph (None: not seen yet)."""
        return self._present

    def update(self, gids: Iterable[bytes]) -> Presence | None:
        """Feed the GIDs seen now; what changed, if anything."""
        current = set(gids)
        if not current:
            if self._present:
                self._present = False
                return "gone"
            return None
        new = current - self._known
        self._known |= current
        if self._present is None:
            self._present = True
            return None
        was = self._present
        self._present = True
        if new:
            return "restarted"
        return None if was else "back"


K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class StampRing(Generic[K, V]):
    """The last ``size`` items by key (a header stamp); :meth:`take` finds the one a later message names."""

    def __init__(self, size: int = 32) -> None:
        self._size = size
        self._items: OrderedDict[K, V] = OrderedDict()

    def put(self, key: K, item: V) -> None:
        """Remember ``item`` under ``key``; the oldest falls out beyond ``size``."""
        self._items[key] = item
        self._items.move_to_end(key)
        while len(self._items) > self._size:
            self._items.popitem(last=False)

    def take(self, key: K) -> V | None:
        """The item stored under ``key`` (and forget it and everything older), or None."""
        if key not in self._items:
            return None
        while True:
            k, v = self._items.popitem(last=False)
            if k == key:
                return v

    def __len__(self) -> int:
        return len(self._items)


def check_set_bool(success: bool, message: str, *, service: str, data: bool) -> None:
    """Raise SlamError when a std_srvs/SetBool response says it did not do it."""
    if not success:
        why = f": {message}" if message else ""
        raise SlamError(f"{service}({str(data).lower()}) answered success=false{why}")


# ------------------------------------------------------------------------------- the lidar's mounting

Matrix = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
Vector = tuple[float, float, float]


def _rotation(qx: float, qy: float, qz: float, qw: float) -> Matrix:
    n = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) or 1.0
    x, y, z, w = qx / n, qy / n, qz / n, qw / n
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)),
        (2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)),
        (2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)),
    )


def _mul(a: Matrix, b: Matrix) -> Matrix:
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))  # type: ignore[return-value]


def _apply(a: Matrix, v: Vector) -> Vector:
    return (
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2],
    )


_IDENTITY: Matrix = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Mount:
    """Where the lidar sits on the base, in the floor plane: offset, heading, and whether it is upside down."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    flipped: bool = False
    """Mounted upside down (its z axis points at the floor): its angles run the other way round."""

    def sensor_pose(self, robot: Pose) -> Pose:
        """The lidar's pose in the map for the robot's pose."""
        c, s = math.cos(robot.yaw), math.sin(robot.yaw)
        return Pose(
            robot.x + c * self.x - s * self.y, robot.y + s * self.x + c * self.y, wrap_angle(robot.yaw + self.yaw)
        )

    def angles(self, angle_min: float, angle_increment: float) -> tuple[float, float]:
        """(angle_min, angle_increment) of the readings in the floor plane, from the sensor pose's heading."""
        return (-angle_min, -angle_increment) if self.flipped else (angle_min, angle_increment)


class StaticTree:
    """The static transforms (/tf_static) as parent links; :meth:`mount` walks from the lidar up to the base."""

    def __init__(self) -> None:
        self._parent: dict[str, tuple[str, Matrix, Vector]] = {}

    def add(self, parent: str, child: str, translation: Vector, rotation: tuple[float, float, float, float]) -> None:
        """One geometry_msgs/TransformStamped of /tf_static: child's pose in parent."""
        self._parent[child.lstrip("/")] = (parent.lstrip("/"), _rotation(*rotation), translation)

    def mount(self, base: str, frame: str) -> Mount | None:
        """``frame``'s mounting on ``base``; None when /tf_static does not link them (yet)."""
        base, frame = base.lstrip("/"), frame.lstrip("/")
        rot, pos = _IDENTITY, (0.0, 0.0, 0.0)
        seen: set[str] = set()
        while frame != base:
            link = self._parent.get(frame)
            if link is None or frame in seen:
                return None
            seen.add(frame)
            parent, r, t = link
            # child-in-parent applied to what we have of frame-in-child
            moved = _apply(r, pos)
            rot, pos = _mul(r, rot), (moved[0] + t[0], moved[1] + t[1], moved[2] + t[2])
            frame = parent
        x_axis = (rot[0][0], rot[1][0])
        return Mount(pos[0], pos[1], math.atan2(x_axis[1], x_axis[0]), rot[2][2] < 0.0)
