"""The slam_toolbox interface the supervisor and the mapper need, as a protocol.

Two implementations: :class:`mapkeeper.components.ros2.Ros2Slam` (rclpy service clients, robot only) and
:class:`mapkeeper.components.sim.SimSlamToolbox` (the 2.6.10 simulator). Calls raise
:class:`~mapkeeper.errors.SlamError` when the service is missing or does not answer; result codes are
returned as slam_toolbox sends them, because a 0 from serialize_map proves nothing (in localization mode
it writes no file yet answers 0) and the caller must check the files.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

__all__ = ["MatchType", "Pose", "SlamBackend"]


@dataclass(frozen=True)
class Pose:
    """A pose in the map frame: metres and radians (always floats, as slam_toolbox's parameters need)."""

    x: float
    y: float
    yaw: float

    def distance_to(self, other: Pose) -> float:
        """Euclidean distance in metres."""
        return math.hypot(self.x - other.x, self.y - other.y)

    def turn_to(self, other: Pose) -> float:
        """Absolute heading difference in radians, wrapped to [0, pi]."""
        return abs(wrap_angle(other.yaw - self.yaw))

    def as_list(self) -> list[float]:
        """``[x, y, yaw]`` as floats (map_start_pose's shape)."""
        return [float(self.x), float(self.y), float(self.yaw)]


def wrap_angle(a: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


class MatchType(enum.IntEnum):
    """DeserializePoseGraph.match_type of slam_toolbox 2.6.10."""

    START_AT_FIRST_NODE = 1
    START_AT_GIVEN_POSE = 2
    LOCALIZE_AT_POSE = 3


class SlamBackend(Protocol):
    """The calls the supervisor makes on slam_toolbox (services under /slam_toolbox/).

    What the node publishes by itself (poses, /map, the graph markers, its presence on the ROS graph)
    comes as events from the event source (:class:`~mapkeeper.components.runner.EventSource`).
    """

    keepalive: Callable[[], None] | None
    """Called at least every few tenths of a second while a call is outstanding (the runner kicks the
    watchdog with it): a long call is not a hang."""

    def set_localization_mode(self, localization: bool) -> None:
        """set_localization_mode (std_srvs/SetBool): true = localization, false = mapping."""

    def deserialize_map(self, filename: str, match_type: MatchType, pose: Pose) -> None:
        """deserialize_map: the response is empty; a failed read is only logged by the node."""

    def serialize_map(self, filename: str) -> int:
        """serialize_map (filename without extension): 0 ok, 255 write failed."""
        ...

    def save_map(self, name: str) -> int:
        """save_map (map_saver_cli -f NAME): 0 ok, 1 no map yet, 255 failure; absent in localization."""
        ...

    def node_time(self) -> float | None:
        """The newest time of slam_toolbox's own clock seen so far (a scan's stamp: sim time under
        use_sim_time), None before the first scan. Stamps of what the node publishes compare with it."""
        ...

    def publish_initial_pose(self, pose: Pose) -> None:
        """Publish /initialpose (heard only after set_localization_mode(true)).

        The supervisor itself never needs it: the safe order places the robot with
        deserialize_map(LOCALIZE_AT_POSE, start pose), the seed order with map_start_pose, and a later
        /initialpose would throw the scan matcher's correction away. It is here for manual placing.
        """

    def publish_status(self, record: dict[str, object]) -> None:
        """Publish the status record (std_msgs/String JSON on the spec's status topic)."""
