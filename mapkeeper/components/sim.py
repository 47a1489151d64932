"""A simulator of slam_toolbox 2.6.10 (map_and_localization and async nodes) with the SlamBackend protocol.

No ROS 2 exists on our machines, so this is the one stand-in (DESIGN.md). It models the behaviour
FIELD_NOTES.md documents, traps included, on a simulated robot in a rectangular room:

- The node starts in *mapping* whatever ``mode`` says. Only set_localization_mode(true) creates the
  /initialpose subscriber (an initial pose published before is ignored) and removes save_map (calling
  it then fails like a missing service); set_localization_mode(false) goes back to mapping.
- serialize_map in localization writes nothing and still answers 0.
- deserialize_map of a missing, truncated or mismatched pair only logs; the node keeps mapping on its
  scratch graph (a node or two), which the next serialize would write over the kept graph.
- Scans are processed by 2.6.10's rule, on *odometry* motion (measured on the real nodes): the kept-map
  node (map_and_localization) hands every scan to karto, which keeps one that moved
  minimum_travel_distance or turned minimum_travel_heading from the last processed one, so wheels
  spinning on a stand add phantom nodes (odometry moves, the room does not); the async node (first
  maps) filters first with shouldProcessScan (minimum_time_interval and 0.8 times the squared travel
  distance, no heading), so it keeps a node per 0.36 m at 0.2 m travel and none for turning on the spot.
  Only a processed scan publishes a pose: a standing robot publishes none. After a load, and after a
  switch to mapping that cleared the localization buffer, karto has no last scan: the next scan is
  processed (a localization vertex, or a permanent node).
- Started with map_file_name + map_start_pose (the seed's start order), the first scan after loading is
  processed in mapping mode and becomes a permanent node at the matched pose: within +-0.25 m and
  +-20 deg of the truth it lands right, otherwise at the wrong start pose (doubled walls: ``spoiled``).
- Loop closures in localization mode move permanent nodes a little; the next serialize in mapping keeps
  the moved nodes.
- Graph files (:mod:`.simgraph`) are Boost-like binary archives written in place without a temporary
  file, sized like the real ones. ``crash_next_serialize`` kills the node half-way through writing the
  .posegraph (truncated file); ``serialize_stall_s`` stalls it half-way (so a test can kill the supervisor
  in the middle of a save).
- Poses carry a fit score: high while the estimate agrees with the truth and the scan sees mapped
  space, low once the estimate is off by more than the matcher's window (a wrong start pose, a kidnap).
- The graph markers (:meth:`SimSlamToolbox.graph_markers`) have upstream's shape exactly
  (:mod:`.slamview`): nothing for an empty graph, else DELETEALL, one SPHERE per vertex (localization
  buffer vertices with ``color.g`` 1), two LINE_LISTs. In localization mode a scan that moved far
  enough adds a temporary vertex to the localization buffer (at most ``scan_buffer_size``), which
  switching back to mapping clears, as karto does (Mapper.cpp AddScanToLocalizationBuffer,
  ClearLocalizationBuffer); the first mapping scan after that becomes a node (no last scan).
- The node can be killed and started again (:meth:`SimSlamToolbox.kill`, :meth:`SimSlamToolbox.start`,
  what launch's respawn does): a new process with new publisher GIDs (:meth:`publisher_gids`), in
  mapping with an empty graph (or, started with map_file_name + map_start_pose, the graph loaded at
  the launch file's start pose), whatever the old process had.
- Long calls (``serialize_stall_s``, ``deserialize_stall_s``) call :attr:`SimSlamToolbox.keepalive`
  while they last, as the rclpy backend does while it waits for an answer.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Literal

from mapkeeper.components.backend import MatchType, Pose, wrap_angle
from mapkeeper.components.simgraph import (
    ARCHIVE_SIGNATURE,
    Room,
    SimGraphError,
    SimNode,
    SimParams,
    read_graph,
    write_graph,
)
from mapkeeper.components.slamview import ADD, DELETEALL, EDGES_NS, LINE_LIST, NODES_NS, SPHERE, GraphMarker
from mapkeeper.errors import SlamError
from mapkeeper.mapfolder import graph_files

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

# the graph files and parameters live in .simgraph; re-exported, so callers may import them from either
__all__ = [
    "ARCHIVE_SIGNATURE",
    "Room",
    "SimGraphError",
    "SimNode",
    "SimParams",
    "SimRobot",
    "SimSlamToolbox",
    "read_graph",
]

log = logging.getLogger(__name__)

_MATCH_WINDOW_M = 0.25
_MATCH_WINDOW_RAD = math.radians(20.0)


def _compose(a: Pose, b: Pose) -> Pose:
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, wrap_angle(a.yaw + b.yaw))


def _inverse(a: Pose) -> Pose:
    c, s = math.cos(a.yaw), math.sin(a.yaw)
    return Pose(-c * a.x - s * a.y, s * a.x - c * a.y, wrap_angle(-a.yaw))


_ORIGIN = Pose(0.0, 0.0, 0.0)


@dataclass
class SimRobot:
    """The robot the node sees: its true pose in the room and its odometry (which can lie)."""

    truth: Pose = _ORIGIN
    odom: Pose = _ORIGIN
    enabled: bool = False
    plugged: bool = False
    cmd_vel_publishers: tuple[str, ...] = ()
    """Other nodes publishing /cmd_vel on this robot (a teleop left running, navigation's controller)."""

    def move(self, v: float, w: float, dt: float, *, on_stand: bool = False) -> None:
        """Drive at (v, w) for dt seconds; on a stand only the odometry moves (phantom motion)."""
        step = Pose(v * dt, 0.0, w * dt)
        self.odom = _compose(self.odom, step)
        if not on_stand:
            self.truth = _compose(self.truth, step)

    def kidnap(self, dx: float, dy: float, dyaw: float) -> None:
        """Carry the robot: the truth moves, odometry does not notice."""
        self.truth = Pose(self.truth.x + dx, self.truth.y + dy, wrap_angle(self.truth.yaw + dyaw))


@dataclass
class _Graph:
    nodes: list[SimNode]
    origin: Pose
    """Where this graph's map frame lies in the room (identity for the kept map's frame)."""
    last_node_odom: Pose | None = None


_MAX_STRING = 1 << 62
"""At least what std::string::max_size() is on 64-bit libstdc++ (a length beyond it: std::length_error)."""


def _aborts_reading(path: Path) -> bool:
    """Whether real 2.6.10 dies reading ``path`` as a Boost binary archive (measured, tests/ros/README.md).

    binary_iarchive's constructor reads the signature as a 64-bit length, then resizes a std::string to it
    (Boost 1.74 boost/archive/impl/basic_binary_iarchive.ipp init, 51-80); a file that is no archive (text, say) gives a
    length no std::string can hold, and the std::length_error that throws is not the archive_exception
    serialization::read catches (include/slam_toolbox/serialization.hpp 67-75): terminate, the process
    aborts. An empty or short file is a caught input stream error instead.
    """
    try:
        with path.open("rb") as f:
            head = f.read(8)
    except OSError:
        return False
    return len(head) == 8 and int.from_bytes(head, "little") > _MAX_STRING


class SimSlamToolbox:
    """One simulated slam_toolbox node on one :class:`SimRobot`; implements SlamBackend.

    ``node`` selects the executable: map_and_localization (the kept map, has set_localization_mode)
    or async (first maps: mapping only, no mode service). Drive it with :meth:`process_scan` at the
    scan rate; it returns the pose it publishes for that scan.
    """

    def __init__(
        self,
        robot: SimRobot,
        params: SimParams | None = None,
        *,
        node: Literal["map_and_localization", "async"] = "map_and_localization",
        map_file_name: str | None = None,
        map_start_pose: Pose | None = None,
    ) -> None:
        self.robot = robot
        self.params = params or SimParams()
        self.node = node
        self.keepalive: Callable[[], None] | None = None
        self.crash_next_serialize = False
        self.serialize_stall_s = 0.0
        """Wall seconds the next serialize stalls half-way (a 13.5 MB graph on a Jetson takes a while)."""
        self.deserialize_stall_s = 0.0
        """Wall seconds the next deserialize takes (reading a big graph)."""
        self.fit_override: float | None = None
        self.ignored_initial_poses = 0
        self.loop_closure_moves = 0
        self.incarnation = 0
        self._stamp = 0.0
        """The node's clock (scan stamps): scan periods since the simulation began."""
        self.logs: list[str] = []
        self.calls: list[str] = []
        self.last_status: dict[str, object] = {}
        self._launch = (map_file_name, map_start_pose)
        self.start()

    def start(self) -> None:
        """A new node process (the first, or launch's respawn): everything the old one had is gone."""
        robot = self.robot
        self.incarnation += 1
        self.dead = False
        self.mode: Literal["mapping", "localization"] = "mapping"  # whatever `mode` says
        self.initialpose_subscribed = False
        self._scans = 0
        self._processed = 0
        self._first_measurement = True
        self._sps_last: Pose | None = None
        self._sps_t = 0.0
        self._saves = 0
        # the graph's frame starts where the robot stands when the node starts (odometry origin)
        self._graph = _Graph([], _compose(robot.truth, _inverse(robot.odom)))
        self._loc_buffer: deque[SimNode] = deque()
        self._next_id = 0
        self._map_to_odom = _ORIGIN
        self._first_scan_pending = False
        map_file_name, map_start_pose = self._launch
        if map_file_name is not None and map_start_pose is not None:
            # map_file_name is honoured only together with map_start_pose (FIELD_NOTES)
            if self._load(map_file_name, map_start_pose, processing="mapping"):
                self._first_scan_pending = True
        elif map_file_name is not None:
            self._log("warn", "map_file_name set without map_start_pose or map_start_at_dock: ignored")
        if self.incarnation > 1:
            self._log("info", f"node started again (process {self.incarnation})")
        # the node's first scan almost surely arrives before any supervisor call: in mapping mode it
        # becomes a permanent node (of the loaded graph, or of a scratch graph)
        self.process_scan()

    def kill(self) -> None:
        """The process dies (SIGKILL, a segfault): no scans, no services, its publishers leave the graph."""
        if not self.dead:
            self.dead = True
            self._log("fatal", "process died")

    def publisher_gids(self) -> list[bytes]:
        """The GIDs of the node's publishers on the ROS graph: one per process, none while dead."""
        if self.dead:
            return []
        return [hashlib.blake2b(f"{id(self)}:{self.incarnation}".encode(), digest_size=16).digest()]

    def _stall(self, seconds: float) -> None:
        """Take ``seconds`` of wall time, calling the keepalive meanwhile (a long call, not a hang)."""
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            time.sleep(min(0.05, left))
            if self.keepalive is not None:
                self.keepalive()

    # ---------------------------------------------------------------------------------------- helpers

    def _log(self, level: str, msg: str) -> None:
        self.logs.append(f"[{level}] {msg}")
        log.info("sim slam_toolbox: %s", msg)

    def _alive(self, service: str) -> None:
        self.calls.append(service)
        if self.dead:
            raise SlamError(f"/slam_toolbox/{service}: no answer (the node is not running)")

    @property
    def nodes(self) -> list[SimNode]:
        """The running graph's permanent nodes."""
        return self._graph.nodes

    @property
    def localization_vertices(self) -> list[SimNode]:
        """The temporary vertices of the localization buffer (localization mode only)."""
        return list(self._loc_buffer)

    def estimate(self) -> Pose:
        """The pose the node publishes: map->odom composed with odometry."""
        return _compose(self._map_to_odom, self.robot.odom)

    def _truth_in_graph(self) -> Pose:
        return _compose(_inverse(self._graph.origin), self.robot.truth)

    # ----------------------------------------------------------------------------------------- scans

    def process_scan(self) -> tuple[Pose, float] | None:
        """One scan; (published pose, fit) when the node processed it, None when it dropped it (or is dead).

        Which scans are processed is 2.6.10's rule (see the module doc): the kept-map node hands every
        scan to karto (map_and_localization.cpp laserCallback 137-160), whose HasMovedEnough
        (Mapper.cpp 3142-3170) passes the first scan (no last scan), then one moved minimum_travel_distance
        or turned minimum_travel_heading from the last processed one; the async node first filters with
        shouldProcessScan (slam_toolbox_common.cpp 504-548: minimum_time_interval since, and 0.8 times
        the squared travel distance, no heading). Only a processed scan publishes a pose (614).
        """
        if self.dead:
            return None
        self._scans += 1
        self._stamp += self.params.scan_period_s
        if self.node == "async" and not self._should_process():
            return None
        if not (self._first_scan_pending or self._moved_enough()):
            return None
        self._processed += 1
        truth = self._truth_in_graph()
        est = self.estimate()
        err_m = est.distance_to(truth)
        err_rad = est.turn_to(truth)
        matched = err_m <= _MATCH_WINDOW_M and err_rad <= _MATCH_WINDOW_RAD
        covered = any(n.pose.distance_to(truth) <= self.params.max_laser_range for n in self._graph.nodes)
        if matched and (covered or self.mode == "mapping"):
            # the scan matcher pulls the estimate onto the truth: correct map->odom
            self._map_to_odom = _compose(truth, _inverse(self.robot.odom))
            est = truth
            fit = 0.88 if covered else 0.8
        else:
            fit = max(0.05, 0.85 - 1.5 * err_m - 1.0 * err_rad) if covered else 0.1
        if self.mode == "mapping":
            self._add_node(est, truth)
        else:
            self._add_localization_vertex(est)
            if self._processed % 5 == 0 and self._graph.nodes:
                self._loop_closure_nudge(est)
        self._graph.last_node_odom = self.robot.odom
        if self.fit_override is not None:
            fit = self.fit_override
        return est, fit

    def _should_process(self) -> bool:
        """slam_toolbox's shouldProcessScan (the async node only); its counter lives as long as the process."""
        odom, p = self.robot.odom, self.params
        if self._first_measurement:
            self._first_measurement = False
            self._sps_last, self._sps_t = odom, self._stamp
            return True
        if self._scans % p.throttle_scans != 0 or self._stamp - self._sps_t < p.minimum_time_interval - 1e-9:
            return False
        last = self._sps_last if self._sps_last is not None else odom
        d2 = (odom.x - last.x) ** 2 + (odom.y - last.y) ** 2
        if d2 < 0.8 * p.minimum_travel_distance**2 or self._scans < 5:
            return False
        self._sps_last, self._sps_t = odom, self._stamp
        return True

    def _moved_enough(self) -> bool:
        """karto's HasMovedEnough against the last processed scan (its time test is off: 3600 s, never set)."""
        last = self._graph.last_node_odom
        if last is None:
            return True
        odom, p = self.robot.odom, self.params
        return (
            last.turn_to(odom) >= p.minimum_travel_heading
            or (odom.x - last.x) ** 2 + (odom.y - last.y) ** 2 >= p.minimum_travel_distance**2 - 1e-6
        )

    def _new_id(self) -> int:
        nid = max(self._next_id, self._graph.nodes[-1].id + 1 if self._graph.nodes else 0)
        self._next_id = nid + 1
        return nid

    def _add_localization_vertex(self, est: Pose) -> None:
        """A localization-buffer vertex per processed scan; the oldest beyond scan_buffer_size goes."""
        self._loc_buffer.append(SimNode(self._new_id(), est, self.robot.truth))
        while len(self._loc_buffer) > self.params.scan_buffer_size:
            self._loc_buffer.popleft()

    def _add_node(self, est: Pose, truth: Pose) -> None:
        g = self._graph
        truth_world = self.robot.truth
        prev = g.nodes[-1].truth if g.nodes else None
        phantom = (
            prev is not None
            and g.last_node_odom is not None
            and prev.distance_to(truth_world) < 0.02
            and prev.turn_to(truth_world) < 0.02
        )
        spoiled = est.distance_to(truth) > _MATCH_WINDOW_M or est.turn_to(truth) > _MATCH_WINDOW_RAD
        nid = self._new_id()
        g.nodes.append(SimNode(nid, est, truth_world, phantom=phantom, spoiled=spoiled))
        if self._first_scan_pending:
            self._first_scan_pending = False
            self._log("info", f"first scan after loading became permanent node {nid}")

    def _loop_closure_nudge(self, est: Pose) -> None:
        nearest = min(self._graph.nodes, key=lambda n: n.pose.distance_to(est))
        if nearest.pose.distance_to(est) < 1.0:
            p = nearest.pose
            nearest.pose = Pose(p.x + 0.003, p.y - 0.002, p.yaw)
            self.loop_closure_moves += 1

    # -------------------------------------------------------------------------------------- services

    def set_localization_mode(self, localization: bool) -> None:
        """std_srvs/SetBool; always answers success (map_and_localization only)."""
        self._alive("set_localization_mode")
        if self.node != "map_and_localization":
            raise SlamError("/slam_toolbox/set_localization_mode: service not available (async node)")
        if localization and self.mode == "mapping":
            self.initialpose_subscribed = True
            self._log("info", "localization mode: /initialpose subscribed, save_map removed")
        elif not localization and self.mode == "localization":
            self.initialpose_subscribed = False
            if self._loc_buffer:
                # toggleMode(false): clearLocalizationBuffer also clears the last scan, so the next
                # scan becomes a node (Mapper.cpp ClearLocalizationBuffer, HasMovedEnough)
                self._loc_buffer.clear()
                self._graph.last_node_odom = None
            self._log("info", "mapping mode")
        self.mode = "localization" if localization else "mapping"

    def publish_initial_pose(self, pose: Pose) -> None:
        """/initialpose: heard only while the subscriber exists (after set_localization_mode(true))."""
        if self.dead or not self.initialpose_subscribed:
            self.ignored_initial_poses += 1
            return
        self._map_to_odom = _compose(pose, _inverse(self.robot.odom))
        self._log("info", f"initial pose set to {pose.x:.2f} {pose.y:.2f} {math.degrees(pose.yaw):.1f} deg")

    def publish_status(self, record: dict[str, object]) -> None:
        """The simulator has no topics; the runner keeps the last record."""
        self.last_status = record

    def node_time(self) -> float | None:
        """The newest scan stamp (the node's clock)."""
        return self._stamp if self._scans else None

    def graph_markers(self) -> list[GraphMarker] | None:
        """What publishGraph() would publish now (None: an empty graph publishes nothing); see slamview."""
        if self.dead:
            return None
        nodes = self._graph.nodes
        loc = list(self._loc_buffer)
        if not nodes and not loc:
            return None
        out = [GraphMarker("", 0, 0, DELETEALL)]
        out += [GraphMarker(NODES_NS, n.id, SPHERE, ADD, 0.0) for n in nodes]
        out += [GraphMarker(NODES_NS, n.id, SPHERE, ADD, 1.0) for n in loc]
        # the sim's edges: the chain of sequential scans (no loop closures modelled), localization
        # vertices linked to the vertex before them
        out.append(GraphMarker(EDGES_NS, 0, LINE_LIST, ADD, 0.0, 2 * max(0, len(nodes) - 1)))
        out.append(GraphMarker(EDGES_NS, 1, LINE_LIST, ADD, 1.0, 2 * len(loc)))
        return out

    def deserialize_map(self, filename: str, match_type: MatchType, pose: Pose) -> None:
        """Load a pair; a failure is only logged (the node keeps its scratch graph)."""
        self._alive("deserialize_map")
        if self.deserialize_stall_s > 0:
            stall, self.deserialize_stall_s = self.deserialize_stall_s, 0.0
            self._stall(stall)
        processing: Literal["mapping", "localization"] = (
            "localization" if match_type == MatchType.LOCALIZE_AT_POSE else "mapping"
        )
        for name in graph_files(filename):
            if _aborts_reading(Path(name)):
                self._log("fatal", f"{name}: terminate called after throwing an instance of 'std::length_error'")
                self.kill()
                raise SlamError("/slam_toolbox/deserialize_map: no answer (the node died)")
        if self._load(filename, pose, processing=processing) and match_type == MatchType.START_AT_GIVEN_POSE:
            self._first_scan_pending = True

    def _load(self, filename: str, pose: Pose, *, processing: Literal["mapping", "localization"]) -> bool:
        try:
            loaded = read_graph(filename, self.params)
        except SimGraphError as exc:
            self._log("error", f"failed to load pose graph: {exc}")
            return False
        self._graph = _Graph(loaded.nodes, loaded.origin)
        self._loc_buffer.clear()
        self._next_id = 0
        self._map_to_odom = _compose(pose, _inverse(self.robot.odom))
        if processing == "localization" and self.node == "map_and_localization":
            self.mode = "localization"
        # karto's last scan is now the file's, from another session's odometry: the next scan moved
        # "enough" (measured: a localization vertex at once, standing); shouldProcessScan starts over
        self._graph.last_node_odom = None
        self._first_measurement = True
        self._log("info", f"loaded pose graph {filename} ({len(loaded.nodes)} nodes)")
        return True

    def serialize_map(self, filename: str) -> int:
        """Write <filename>.posegraph and .data in place (no temp file); in localization: nothing, 0."""
        self._alive("serialize_map")
        if self.mode == "localization":
            return 0
        try:
            self._write(filename)
        except OSError as exc:
            self._log("error", f"serialize failed: {exc}")
            return 255
        return 0

    def _write(self, filename: str) -> None:
        self._saves += 1
        tag = hashlib.blake2b(
            f"{id(self)}:{self.incarnation}:{self._saves}:{os.getpid()}".encode(), digest_size=8
        ).digest()
        half = len(self._graph.nodes) // 2

        def half_way(i: int, f: IO[bytes]) -> None:
            if self.serialize_stall_s > 0 and i == half:
                f.flush()
                stall, self.serialize_stall_s = self.serialize_stall_s, 0.0
                self._stall(stall)
            if self.crash_next_serialize and i >= half:
                f.flush()
                self.crash_next_serialize = False
                self._log("fatal", "while writing the pose graph:")
                self.kill()
                raise SlamError("/slam_toolbox/serialize_map: no answer (the node died)")

        write_graph(filename, self._graph.nodes, self._graph.origin, tag, self.params, after_node=half_way)

    def save_map(self, name: str) -> int:
        """map_saver_cli -f NAME: PGM + YAML with free_thresh 0.25 (the map_saver trap, kept on purpose)."""
        self._alive("save_map")
        if self.node == "map_and_localization" and self.mode == "localization":
            raise SlamError("/slam_toolbox/save_map: service not available (removed in localization mode)")
        if not self._graph.nodes:
            return 1
        try:
            self._write_image(name)
        except OSError as exc:
            self._log("error", f"map_saver failed: {exc}")
            return 255
        return 0

    def occupancy(self) -> tuple[npt.NDArray[np.int8], float, tuple[float, float, float]]:
        """The grid the node would publish on /map (row 0 at the bottom): 0 free, 100 wall, -1 unknown.

        Built only when asked (save_map), never per /map message: the simulator draws the room's walls
        and free floor within max_laser_range of the graph's nodes.
        """
        import numpy as np

        p = self.params
        res = p.resolution
        room = p.room
        o = self._graph.origin
        to_graph = _inverse(o)
        corners = [_compose(to_graph, Pose(x, y, 0.0)) for x in (room.x0, room.x1) for y in (room.y0, room.y1)]
        reach = p.max_laser_range
        xs = [n.pose.x for n in self._graph.nodes]
        ys = [n.pose.y for n in self._graph.nodes]
        margin = 0.3
        x_lo = max(min(xs) - reach, min(c.x for c in corners) - margin)
        y_lo = max(min(ys) - reach, min(c.y for c in corners) - margin)
        x_hi = min(max(xs) + reach, max(c.x for c in corners) + margin)
        y_hi = min(max(ys) + reach, max(c.y for c in corners) + margin)
        ox = round(math.floor(x_lo / res) * res, 6)
        oy = round(math.floor(y_lo / res) * res, 6)
        w = max(1, math.ceil((x_hi - ox) / res))
        h = max(1, math.ceil((y_hi - oy) / res))
        gx, gy = np.meshgrid(ox + (np.arange(w) + 0.5) * res, oy + (np.arange(h) + 0.5) * res)
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        rx = o.x + c * gx - s * gy  # cell centres in room coordinates
        ry = o.y + s * gx + c * gy
        seen = np.zeros((h, w), dtype=bool)
        for x, y in zip(xs, ys, strict=False):
            seen |= (gx - x) ** 2 + (gy - y) ** 2 <= reach * reach
        inside = (rx > room.x0) & (rx < room.x1) & (ry > room.y0) & (ry < room.y1)
        near = (rx > room.x0 - res) & (rx < room.x1 + res) & (ry > room.y0 - res) & (ry < room.y1 + res)
        wall = near & (
            (np.abs(rx - room.x0) < res)
            | (np.abs(rx - room.x1) < res)
            | (np.abs(ry - room.y0) < res)
            | (np.abs(ry - room.y1) < res)
        )
        grid = np.full((h, w), -1, dtype=np.int8)
        grid[seen & inside] = 0
        grid[seen & wall] = 100
        return grid, res, (ox, oy, 0.0)

    def _write_image(self, name: str) -> None:
        from mapkeeper.maps import OccupancyMap, save_map

        grid, res, origin = self.occupancy()
        saved = save_map(
            OccupancyMap(data=grid, resolution=res, origin=origin),
            Path(name),
            image_format="pgm",
            mode="trinary",
            free_thresh=0.25,
            occupied_thresh=0.65,
            origin_digits=3,
        )
        for text in saved.warnings:
            log.debug("map_saver: %s", text)
