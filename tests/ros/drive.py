"""A synthetic robot for the real nodes: TF odom -> base_link -> laser, /odom and a ray-cast /scan.

The world is a closed room with a few boxes (a plain rectangle gives the scan matcher a degenerate
corridor along each wall). Odometry is exact, so whatever slam_toolbox does with the scans is its own
doing. Everything runs on a timer of the probe's rclpy node, stamped with wall time (the nodes run
without use_sim_time). slam_toolbox needs base_frame -> scan frame and odom_frame -> base_frame at
the scan's stamp (slam_toolbox 2.6.10 src/slam_toolbox_common.cpp setROSInterfaces: a
tf2_ros::MessageFilter on odom_frame; src/laser_utils.cpp looks up base -> laser); both are
published here with the scan's own stamp.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

Segment = tuple[float, float, float, float]


def box(x0: float, y0: float, x1: float, y1: float) -> list[Segment]:
    """The four walls of an axis-aligned rectangle."""
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


# The simulator's default room (mapkeeper/components/sim.py Room), with two boxes and a pillar.
ROOM: list[Segment] = [
    *box(-1.36, -3.11, 3.14, 3.89),
    *box(1.8, 1.9, 2.6, 2.7),
    *box(-0.9, -2.6, -0.3, -2.0),
    *box(2.3, -1.2, 2.5, -1.0),
]


def cast(pose: tuple[float, float, float], angles: np.ndarray, walls: Sequence[Segment], range_max: float) -> Any:
    """Ranges from pose along angles (robot frame) to the nearest wall; inf where none within range_max."""
    x, y, yaw = pose
    seg = np.asarray(walls, dtype=float)
    ax, ay, bx, by = seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3]
    dx = np.cos(angles + yaw)[:, None]
    dy = np.sin(angles + yaw)[:, None]
    ex, ey = (bx - ax)[None, :], (by - ay)[None, :]
    denom = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((ax - x)[None, :] * ey - (ay - y)[None, :] * ex) / denom
        u = ((ax - x)[None, :] * dy - (ay - y)[None, :] * dx) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    t = np.where(hit, t, np.inf)
    r = t.min(axis=1)
    return np.where(r <= range_max, r, np.inf)


def waypoints_path(points: Sequence[tuple[float, float]], speed: float, turn_rate: float) -> Callable[[float], Any]:
    """pose(t) driving from point to point: turn on the spot, then straight, then stop at the end."""
    legs: list[tuple[float, float, tuple[float, float, float], tuple[float, float, float]]] = []
    t = 0.0
    x, y = points[0]
    yaw = math.atan2(points[1][1] - y, points[1][0] - x) if len(points) > 1 else 0.0
    for nx, ny in points[1:]:
        target = math.atan2(ny - y, nx - x)
        dyaw = math.atan2(math.sin(target - yaw), math.cos(target - yaw))
        dt = abs(dyaw) / turn_rate
        legs.append((t, t + dt, (x, y, yaw), (x, y, yaw + dyaw)))
        t += dt
        yaw += dyaw
        dist = math.hypot(nx - x, ny - y)
        dt = dist / speed
        legs.append((t, t + dt, (x, y, yaw), (nx, ny, yaw)))
        t += dt
        x, y = nx, ny
    end = (x, y, yaw)

    def pose(now: float) -> tuple[float, float, float]:
        for t0, t1, a, b in legs:
            if now < t1:
                f = 0.0 if t1 <= t0 else (now - t0) / (t1 - t0)
                return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2]))
        return end

    pose.duration = t  # type: ignore[attr-defined]
    return pose


@dataclass
class SyntheticRobot:
    """Publishes the robot's TF, /odom and /scan at ``rate`` Hz from pose(t) on the probe's node.

    The odom frame coincides with the world at t = 0 shifted by ``start``: odometry reports the
    motion since the start, as a real base does; the room is fixed in the world frame.
    """

    node: Any
    path: Callable[[float], tuple[float, float, float]]
    walls: Sequence[Segment] = field(default_factory=lambda: list(ROOM))
    rate: float = 10.0
    beams: int = 360
    range_min: float = 0.12
    range_max: float = 8.0
    scan_topic: str = "/scan"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    laser_frame: str = "laser"
    publish_odom_tf: bool = True
    scans: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def __post_init__(self) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import LaserScan
        from tf2_ros import StaticTransformBroadcaster, TransformBroadcaster

        self._tf = TransformBroadcaster(self.node)
        self._static = StaticTransformBroadcaster(self.node)
        self._static.sendTransform(self._transform(self.base_frame, self.laser_frame, (0.0, 0.0, 0.0), None))
        self._scan_pub = self.node.create_publisher(LaserScan, self.scan_topic, qos_profile_sensor_data)
        self._odom_pub = self.node.create_publisher(Odometry, "/odom", 10)
        self._angles = -math.pi + np.arange(self.beams) * (2 * math.pi / self.beams)
        self._t0: float | None = None
        self._start = self.path(0.0)
        self.paused = False
        self._timer = self.node.create_timer(1.0 / self.rate, self._tick)

    def _transform(self, parent: str, child: str, pose: tuple[float, float, float], stamp: Any) -> Any:
        from geometry_msgs.msg import TransformStamped

        t = TransformStamped()
        t.header.frame_id = parent
        t.child_frame_id = child
        t.header.stamp = stamp if stamp is not None else self.node.get_clock().now().to_msg()
        t.transform.translation.x = float(pose[0])
        t.transform.translation.y = float(pose[1])
        t.transform.rotation.z = math.sin(pose[2] / 2.0)
        t.transform.rotation.w = math.cos(pose[2] / 2.0)
        return t

    def odom_pose(self, world: tuple[float, float, float]) -> tuple[float, float, float]:
        """The world pose as odometry reports it (relative to the start pose)."""
        sx, sy, syaw = self._start
        c, s = math.cos(-syaw), math.sin(-syaw)
        dx, dy = world[0] - sx, world[1] - sy
        return (c * dx - s * dy, s * dx + c * dy, world[2] - syaw)

    def elapsed(self) -> float:
        """Seconds along the path so far (pauses excluded)."""
        with self._lock:
            if self._t0 is None:
                return 0.0
            return float(self.node.get_clock().now().nanoseconds * 1e-9 - self._t0)

    def world_pose(self) -> tuple[float, float, float]:
        return self.path(self.elapsed())

    def _tick(self) -> None:
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import LaserScan

        with self._lock:
            clock_now = self.node.get_clock().now()
            now = clock_now.nanoseconds * 1e-9
            if self._t0 is None:
                self._t0 = now
            if self.paused:
                self._t0 += 1.0 / self.rate
            world = self.path(now - self._t0)
            stamp = clock_now.to_msg()
            odom = self.odom_pose(world)
            if self.publish_odom_tf:
                self._tf.sendTransform(self._transform(self.odom_frame, self.base_frame, odom, stamp))
            o = Odometry()
            o.header.stamp = stamp
            o.header.frame_id = self.odom_frame
            o.child_frame_id = self.base_frame
            o.pose.pose.position.x = float(odom[0])
            o.pose.pose.position.y = float(odom[1])
            o.pose.pose.orientation.z = math.sin(odom[2] / 2.0)
            o.pose.pose.orientation.w = math.cos(odom[2] / 2.0)
            self._odom_pub.publish(o)
            ranges = cast(world, self._angles, self.walls, self.range_max)
            scan = LaserScan()
            scan.header.stamp = stamp
            scan.header.frame_id = self.laser_frame
            scan.angle_min = float(self._angles[0])
            scan.angle_max = float(self._angles[-1])
            scan.angle_increment = float(2 * math.pi / self.beams)
            scan.scan_time = 1.0 / self.rate
            scan.range_min = self.range_min
            scan.range_max = self.range_max
            scan.ranges = [float(r) for r in ranges]
            self._scan_pub.publish(scan)
            self.scans += 1

    def stop(self) -> None:
        self.node.destroy_timer(self._timer)
        self.node.destroy_publisher(self._scan_pub)
        self.node.destroy_publisher(self._odom_pub)
