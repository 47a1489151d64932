"""The ROS 2 backend: rclpy clients for slam_toolbox 2.6.10 and the supervisor's topics. Robot only.

NOT EXERCISED HERE: there is no ROS 2 on the development machines or in CI, so this module is only
linted and type-checked; the behaviour it relies on is modelled by :mod:`.sim`, which every test uses.
It is the only module allowed to import rclpy (ruff's banned-api rule), and it is kept thin: it turns
ROS messages into supervisor events and service calls into :class:`~.backend.SlamBackend` calls, with
no policy of its own.

- Services under /slam_toolbox/: set_localization_mode (std_srvs/SetBool), serialize_map
  (SerializePoseGraph), deserialize_map (DeserializePoseGraph), save_map (SaveMap). A service that is
  absent (save_map in localization mode) or does not answer raises SlamError.
- The pose topic is subscribed RELIABLE + VOLATILE: slam_toolbox offers volatile, and a TRANSIENT_LOCAL
  ("latched") subscriber never receives a message (incompatible QoS, the seed's 2026-10-06 bug).
- /map is TRANSIENT_LOCAL (slam_toolbox republishes it every map_update_interval, changed or not); its
  lookup for the scan fit is rebuilt only when the map really changed (:class:`.fit.MapIndex` key).
- The driver state topic is std_msgs/String JSON with "enabled" and "plugged".
- The node count comes from /slam_toolbox/graph_visualization (one marker per node).
"""

from __future__ import annotations

import json
import math
import queue
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import rclpy
from geometry_msgs.msg import Pose2D, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from slam_toolbox.srv import DeserializePoseGraph, SaveMap, SerializePoseGraph
from std_msgs.msg import String
from std_srvs.srv import SetBool
from visualization_msgs.msg import MarkerArray

from mapkeeper.components.backend import GraphSize, MatchType, Pose
from mapkeeper.components.fit import MapIndex, scan_fit
from mapkeeper.components.supervisor import DriverState, Event, MapMessage, PoseEstimate
from mapkeeper.errors import SlamError

if TYPE_CHECKING:
    from mapkeeper.schema.models import RobotSpec

__all__ = ["Ros2Slam"]

SERVICE_WAIT_S = 5.0
CALL_TIMEOUT_S = 30.0  # serializing a 13.5 MB graph on a Jetson takes seconds
GRAPH_WAIT_S = 12.0  # graph_visualization comes with the map updates (map_update_interval 5 s)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class Ros2Slam:
    """SlamBackend + event source over rclpy (the executor spins in a background thread)."""

    def __init__(
        self, spec: RobotSpec, *, node_name: str = "mapkeeper_supervisor", pose_topic: str | None = None
    ) -> None:
        rclpy.init()
        self.stop_requested = False
        self.keepalive: Callable[[], None] | None = None
        """Called every few seconds while a service call is outstanding (the runner feeds the watchdog)."""
        self._events: queue.Queue[Event] = queue.Queue()
        self._node = Node(node_name)
        n = self._node
        self._map_frame = spec.frames.map
        self._base_frame = spec.frames.base
        self._scan: Any = None
        self._index: MapIndex | None = None
        self._markers: tuple[float, int] | None = None
        self._markers_seen = threading.Condition()
        self._mode = n.create_client(SetBool, "/slam_toolbox/set_localization_mode")
        self._serialize = n.create_client(SerializePoseGraph, "/slam_toolbox/serialize_map")
        self._deserialize = n.create_client(DeserializePoseGraph, "/slam_toolbox/deserialize_map")
        self._save = n.create_client(SaveMap, "/slam_toolbox/save_map")
        volatile = QoSProfile(
            depth=10,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.VOLATILE,
        )
        latched = QoSProfile(
            depth=1,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        n.create_subscription(PoseWithCovarianceStamped, pose_topic or spec.topics.pose, self._on_pose, volatile)
        n.create_subscription(LaserScan, spec.lidar.scan_topic, self._on_scan, qos_profile_sensor_data)
        n.create_subscription(OccupancyGrid, spec.topics.map, self._on_map, latched)
        n.create_subscription(String, spec.topics.driver_state, self._on_driver, volatile)
        n.create_subscription(MarkerArray, "/slam_toolbox/graph_visualization", self._on_markers, volatile)
        self._initialpose = n.create_publisher(PoseWithCovarianceStamped, spec.topics.initialpose, volatile)
        self._status = n.create_publisher(String, spec.topics.status, latched)
        self._executor = MultiThreadedExecutor()
        self._executor.add_node(n)
        self._spin = threading.Thread(target=self._executor.spin, name="rclpy", daemon=True)
        self._spin.start()

    # ------------------------------------------------------------------------------- event source

    def clock(self) -> float:
        """Wall time (the robot's timers run on it)."""
        return time.time()

    def poll(self, timeout_s: float) -> list[Event]:
        """Events the callbacks queued, waiting up to ``timeout_s`` for the first."""
        out: list[Event] = []
        try:
            out.append(self._events.get(timeout=timeout_s))
            while True:
                out.append(self._events.get_nowait())
        except queue.Empty:
            pass
        return out

    def close(self) -> None:
        """Stop spinning and shut rclpy down."""
        self._executor.shutdown()
        self._node.destroy_node()
        rclpy.try_shutdown()

    # ---------------------------------------------------------------------------------- callbacks

    def _on_scan(self, msg: Any) -> None:
        self._scan = msg  # scored when its pose arrives: nothing else per scan

    def _on_pose(self, msg: Any) -> None:
        p = msg.pose.pose
        pose = Pose(float(p.position.x), float(p.position.y), _yaw(p.orientation))
        scan, index = self._scan, self._index
        if scan is None or index is None:
            return
        fit = scan_fit(
            index,
            pose,
            scan.ranges,
            angle_min=scan.angle_min,
            angle_increment=scan.angle_increment,
            range_min=scan.range_min,
            range_max=scan.range_max,
        )
        if fit is not None:
            self._events.put(PoseEstimate(time.time(), pose, fit))

    def _on_map(self, msg: Any) -> None:
        info = msg.info
        o = info.origin
        origin = (float(o.position.x), float(o.position.y), _yaw(o.orientation))
        raw = bytes(memoryview(msg.data).cast("B")) if not isinstance(msg.data, bytes) else msg.data
        key = MapIndex.key_of(info.width, info.height, float(info.resolution), origin, raw)
        if self._index is None or self._index.key != key:
            import numpy as np

            grid = np.frombuffer(raw, dtype=np.int8).reshape(info.height, info.width)
            self._index = MapIndex.build(grid, float(info.resolution), origin, key)
        self._events.put(MapMessage(time.time()))

    def _on_driver(self, msg: Any) -> None:
        try:
            d = json.loads(msg.data)
        except ValueError:
            return
        if isinstance(d, dict):
            self._events.put(DriverState(time.time(), bool(d.get("enabled")), bool(d.get("plugged"))))

    def _on_markers(self, msg: Any) -> None:
        with self._markers_seen:
            self._markers = (time.monotonic(), len(msg.markers))
            self._markers_seen.notify_all()

    # ------------------------------------------------------------------------------------ services

    def _call(self, client: Any, request: Any, name: str) -> Any:
        if not client.wait_for_service(timeout_sec=SERVICE_WAIT_S):
            raise SlamError(f"/slam_toolbox/{name}: service not available")
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + CALL_TIMEOUT_S
        # a bounded wait: keep systemd's watchdog fed meanwhile (a long serialize is not a hang)
        while not done.wait(min(5.0, max(0.0, deadline - time.monotonic()))):
            if time.monotonic() >= deadline:
                future.cancel()
                raise SlamError(f"/slam_toolbox/{name}: no answer within {CALL_TIMEOUT_S:.0f} s")
            if self.keepalive is not None:
                self.keepalive()
        result = future.result()
        if result is None:
            raise SlamError(f"/slam_toolbox/{name}: call failed")
        return result

    def set_localization_mode(self, localization: bool) -> None:
        """true = localization (creates /initialpose, removes save_map), false = mapping."""
        self._call(self._mode, SetBool.Request(data=localization), "set_localization_mode")

    def deserialize_map(self, filename: str, match_type: MatchType, pose: Pose) -> None:
        """The response is empty: the caller checks the graph size afterwards."""
        req = DeserializePoseGraph.Request()
        req.filename = filename
        req.match_type = int(match_type)
        req.initial_pose = Pose2D(x=float(pose.x), y=float(pose.y), theta=float(pose.yaw))
        with self._markers_seen:
            self._markers = None
        self._call(self._deserialize, req, "deserialize_map")

    def serialize_map(self, filename: str) -> int:
        """0 ok, 255 write failed; 0 also in localization mode, where nothing is written."""
        res = self._call(self._serialize, SerializePoseGraph.Request(filename=filename), "serialize_map")
        return int(res.result)

    def save_map(self, name: str) -> int:
        """map_saver_cli -f NAME through slam_toolbox."""
        req = SaveMap.Request()
        req.name = String(data=name)
        res = self._call(self._save, req, "save_map")
        return int(res.result)

    def graph_size(self) -> GraphSize:
        """Markers on /slam_toolbox/graph_visualization (waits briefly for a fresh message)."""
        deadline = time.monotonic() + GRAPH_WAIT_S
        with self._markers_seen:
            while self._markers is None and time.monotonic() < deadline:
                self._markers_seen.wait(max(0.0, deadline - time.monotonic()))
            return GraphSize(None if self._markers is None else self._markers[1])

    def publish_initial_pose(self, pose: Pose) -> None:
        """/initialpose in the map frame (heard only after set_localization_mode(true))."""
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = self._map_frame
        msg.header.stamp = self._node.get_clock().now().to_msg()
        msg.pose.pose.position.x = float(pose.x)
        msg.pose.pose.position.y = float(pose.y)
        msg.pose.pose.orientation.z = math.sin(pose.yaw / 2.0)
        msg.pose.pose.orientation.w = math.cos(pose.yaw / 2.0)
        self._initialpose.publish(msg)

    def publish_status(self, record: dict[str, object]) -> None:
        """std_msgs/String JSON on the status topic (latched: a late reader sees the latest)."""
        self._status.publish(String(data=json.dumps(record)))

    def transform_ready(self, timeout_s: float) -> bool:
        """Whether map -> base_link resolves (the mapper's check that the chain is complete)."""
        from tf2_ros import Buffer, TransformListener

        buf = Buffer()
        TransformListener(buf, self._node)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if buf.can_transform(self._map_frame, self._base_frame, rclpy.time.Time()):
                return True
            time.sleep(0.1)
        return False
