"""The ROS 2 backend: rclpy clients for slam_toolbox 2.6.10 and the supervisor's topics. Robot only.

It is the only module allowed to import rclpy (ruff's banned-api rule), and it is kept thin: it turns ROS
messages into supervisor events and service calls into :class:`~.backend.SlamBackend` calls, with no
policy of its own. The rules it shares with the simulator live in :mod:`.slamview` (so the fast suite
checks them); tests/ros/test_supervisor_real.py and test_mapper_real.py run this module against the real
slam_toolbox 2.6.10.

- Services under /slam_toolbox/: set_localization_mode (std_srvs/SetBool; ``success`` is checked),
  serialize_map (SerializePoseGraph), deserialize_map (DeserializePoseGraph), save_map (SaveMap). A
  service that is absent (save_map in localization mode) or does not answer raises SlamError. Every wait
  is bounded and calls :attr:`Ros2Slam.keepalive` every 0.2 s meanwhile (the runner's watchdog kick).
- The pose topic is subscribed RELIABLE + VOLATILE: slam_toolbox offers volatile (its pose publisher,
  src/slam_toolbox_common.cpp 209-210, the default QoS of depth 10), and a TRANSIENT_LOCAL ("latched")
  subscriber never receives a message (incompatible QoS, the seed's 2026-10-06 bug). Each pose is scored
  against the scan with the pose's header stamp (publishPose stamps it with the scan's, 614 and 631),
  from where the lidar sits on the base (/tf_static, :class:`.slamview.StaticTree`): the pose is
  base_frame's, the readings are in the lidar's frame.
- /map is TRANSIENT_LOCAL (slam_toolbox republishes it every map_update_interval, changed or not); its
  lookup for the scan fit is rebuilt only when the map really changed (:class:`.fit.MapIndex` key).
- The driver state topic is std_msgs/String JSON with "enabled" and "plugged".
- /slam_toolbox/graph_visualization (src/loop_closure_assistant.cpp 69-70: ``rclcpp::QoS(1)``,
  reliable and volatile) becomes :class:`~.messages.GraphMarkers`: permanent node markers only
  (:func:`.slamview.count_graph`), with the time the node built the message (the DELETEALL marker's
  stamp, ``node_->now()``, loop_closure_assistant.cpp 179). It is compared with :meth:`Ros2Slam.node_time`,
  the newest scan stamp seen: both are slam_toolbox's clock (sim time under use_sim_time), so this node
  needs no clock of its own for it (following sim time would mean a /clock subscription at 100 Hz).
- The publishers of graph_visualization, by GID (rclpy/node.py get_publishers_info_by_topic,
  1893-1921), are watched every second (:class:`.slamview.IncarnationWatch`): a new GID is a new
  slam_toolbox process (:class:`~.messages.SlamPresence`).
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
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import LaserScan
from slam_toolbox.srv import DeserializePoseGraph, SaveMap, SerializePoseGraph
from std_msgs.msg import String
from std_srvs.srv import SetBool
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from mapkeeper.components.backend import MatchType, Pose
from mapkeeper.components.fit import MapIndex, scan_fit
from mapkeeper.components.slamview import (
    GraphMarker,
    IncarnationWatch,
    Mount,
    StampRing,
    StaticTree,
    check_set_bool,
    count_graph,
)
from mapkeeper.components.supervisor import DriverState, Event, GraphMarkers, MapMessage, PoseEstimate, SlamPresence
from mapkeeper.errors import SlamError

if TYPE_CHECKING:
    from mapkeeper.schema.models import RobotSpec

__all__ = ["CMD_VEL_TOPIC", "GRAPH_TOPIC", "Ros2Slam"]

SERVICE_WAIT_S = 5.0
CALL_TIMEOUT_S = 30.0  # serializing a 13.5 MB graph on a Jetson takes seconds
KEEPALIVE_STEP_S = 0.2
WATCH_PERIOD_S = 1.0
GRAPH_TOPIC = "/slam_toolbox/graph_visualization"
CMD_VEL_TOPIC = "/cmd_vel"


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _stamp_key(stamp: Any) -> tuple[int, int]:
    return (int(stamp.sec), int(stamp.nanosec))


class Ros2Slam:
    """SlamBackend + event source over rclpy (the executor spins in a background thread)."""

    def __init__(
        self, spec: RobotSpec, *, node_name: str = "mapkeeper_supervisor", pose_topic: str | None = None
    ) -> None:
        # no signal handlers of rclpy's own: SIGTERM / SIGINT belong to the runner (a save in flight
        # must finish), and no ROS arguments from our command line
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.stop_requested = False
        self.keepalive: Callable[[], None] | None = None
        """Called every KEEPALIVE_STEP_S while a service call is outstanding (the runner kicks the watchdog)."""
        self._events: queue.Queue[Event] = queue.Queue()
        self._node = Node(node_name)
        n = self._node
        self._map_frame = spec.frames.map
        self._base_frame = spec.frames.base
        self._scans: StampRing[tuple[int, int], Any] = StampRing(64)
        self._index: MapIndex | None = None
        self._static = StaticTree()
        self._mounts: dict[str, Mount | None] = {}
        self._unmounted_warned: set[str] = set()
        self._watch = IncarnationWatch()
        self._next_watch = 0.0
        self._node_time: float | None = None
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
        n.create_subscription(MarkerArray, GRAPH_TOPIC, self._on_markers, volatile)
        n.create_subscription(TFMessage, "/tf_static", self._on_tf_static, latched)
        self._initialpose = n.create_publisher(PoseWithCovarianceStamped, spec.topics.initialpose, volatile)
        self._status = n.create_publisher(String, spec.topics.status, latched)
        # one thread runs every callback: they share the node's default callback group, which is mutually
        # exclusive (rclpy/node.py 163, 1269), so more threads could run none of them in
        # parallel, only wake for each of them; the service calls wait on their futures in the caller
        self._executor = SingleThreadedExecutor()
        self._executor.add_node(n)
        self._spin = threading.Thread(target=self._executor.spin, name="rclpy", daemon=True)
        self._spin.start()

    # ------------------------------------------------------------------------------- event source

    def clock(self) -> float:
        """Wall time (the robot's timers run on it)."""
        return time.time()

    def poll(self, timeout_s: float) -> list[Event]:
        """Events the callbacks queued, waiting up to ``timeout_s`` for the first; slam_toolbox's presence."""
        out: list[Event] = []
        if time.monotonic() >= self._next_watch:
            self._next_watch = time.monotonic() + WATCH_PERIOD_S
            change = self._watch.update(self._slam_gids())
            if change is not None:
                out.append(SlamPresence(time.time(), change, f"graph_visualization publishers {change}"))
        try:
            out.append(self._events.get(timeout=0.0 if out else timeout_s))
            while True:
                out.append(self._events.get_nowait())
        except queue.Empty:
            pass
        return out

    def _slam_gids(self) -> list[bytes]:
        return [bytes(i.endpoint_gid) for i in self._node.get_publishers_info_by_topic(GRAPH_TOPIC)]

    def close(self) -> None:
        """Stop spinning (the spin thread joined: a thread left in rclpy's C++ at exit aborts the process),
        then shut rclpy down."""
        self._executor.shutdown(timeout_sec=5.0)
        self._spin.join(timeout=5.0)
        self._node.destroy_node()
        rclpy.try_shutdown()

    # ---------------------------------------------------------------------------------- callbacks

    def _on_scan(self, msg: Any) -> None:
        key = _stamp_key(msg.header.stamp)
        self._scans.put(key, msg)  # scored when its pose arrives
        self._node_time = key[0] + key[1] * 1e-9

    def _on_tf_static(self, msg: Any) -> None:
        for tr in msg.transforms:
            t, q = tr.transform.translation, tr.transform.rotation
            self._static.add(tr.header.frame_id, tr.child_frame_id, (t.x, t.y, t.z), (q.x, q.y, q.z, q.w))
        self._mounts.clear()

    def _mount(self, frame: str) -> Mount | None:
        if frame not in self._mounts:
            same = frame.lstrip("/") == self._base_frame.lstrip("/")
            self._mounts[frame] = Mount() if same else self._static.mount(self._base_frame, frame)
        mount = self._mounts[frame]
        if mount is None and frame not in self._unmounted_warned:
            self._unmounted_warned.add(frame)
            self._node.get_logger().warning(
                f"no static transform {self._base_frame} -> {frame} on /tf_static (yet): scans not scored"
            )
        return mount

    def _on_pose(self, msg: Any) -> None:
        p = msg.pose.pose
        pose = Pose(float(p.position.x), float(p.position.y), _yaw(p.orientation))
        scan, index = self._scans.take(_stamp_key(msg.header.stamp)), self._index
        if scan is None or index is None:
            return
        mount = self._mount(scan.header.frame_id)
        if mount is None:
            return
        angle_min, angle_increment = mount.angles(scan.angle_min, scan.angle_increment)
        fit = scan_fit(
            index,
            mount.sensor_pose(pose),
            scan.ranges,
            angle_min=angle_min,
            angle_increment=angle_increment,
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
        markers = msg.markers
        if not markers:
            return
        count = count_graph(
            GraphMarker(m.ns, int(m.id), int(m.type), int(m.action), float(m.color.g), len(m.points)) for m in markers
        )
        sec, nsec = _stamp_key(markers[0].header.stamp)
        stamp = sec + nsec * 1e-9 if sec or nsec else None
        self._events.put(GraphMarkers(time.time(), count.nodes, count.localization, stamp))

    # ------------------------------------------------------------------------------------ services

    def _kick(self) -> None:
        if self.keepalive is not None:
            self.keepalive()

    def _call(self, client: Any, request: Any, name: str) -> Any:
        deadline = time.monotonic() + SERVICE_WAIT_S
        while not client.wait_for_service(timeout_sec=KEEPALIVE_STEP_S):
            self._kick()
            if time.monotonic() >= deadline:
                raise SlamError(f"{client.srv_name}: service not available (waited {SERVICE_WAIT_S:.0f} s)")
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        deadline = time.monotonic() + CALL_TIMEOUT_S
        # a bounded wait that keeps systemd's watchdog fed (a long serialize is not a hang)
        while not done.wait(KEEPALIVE_STEP_S):
            self._kick()
            if time.monotonic() >= deadline:
                future.cancel()
                raise SlamError(f"{client.srv_name}: no answer within {CALL_TIMEOUT_S:.0f} s")
        result = future.result()
        if result is None:
            raise SlamError(f"{client.srv_name}: call failed")
        return result

    def set_localization_mode(self, localization: bool) -> None:
        """true = localization (creates /initialpose, removes save_map), false = mapping."""
        res = self._call(self._mode, SetBool.Request(data=localization), "set_localization_mode")
        check_set_bool(res.success, res.message, service="/slam_toolbox/set_localization_mode", data=localization)

    def node_time(self) -> float | None:
        """The newest scan stamp seen (slam_toolbox's clock)."""
        return self._node_time

    def deserialize_map(self, filename: str, match_type: MatchType, pose: Pose) -> None:
        """The response is empty: the graph markers published afterwards tell whether it loaded."""
        req = DeserializePoseGraph.Request()
        req.filename = filename
        req.match_type = int(match_type)
        req.initial_pose = Pose2D(x=float(pose.x), y=float(pose.y), theta=float(pose.yaw))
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

    # ---------------------------------------------------------------------------------- the graph

    def cmd_vel_publishers(self, topic: str = CMD_VEL_TOPIC) -> list[str]:
        """Fully qualified names of the nodes that publish ``topic`` (the mapper's preflight)."""
        me = self._node.get_fully_qualified_name()
        names = []
        for info in self._node.get_publishers_info_by_topic(topic):
            ns = info.node_namespace.rstrip("/")
            full = f"{ns}/{info.node_name}"
            if full != me and full not in names:
                names.append(full)
        return names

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
