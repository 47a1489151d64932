"""A simulator of slam_toolbox 2.6.10 (map_and_localization and async nodes) with the SlamBackend protocol.

No ROS 2 exists on our machines, so this is the one stand-in (DESIGN.md). It models the behaviour
FIELD_NOTES.md documents, traps included, on a simulated robot in a rectangular room:

- The node starts in *mapping* whatever ``mode`` says. Only set_localization_mode(true) creates the
  /initialpose subscriber (an initial pose published before is ignored) and removes save_map (calling
  it then fails like a missing service); set_localization_mode(false) goes back to mapping.
- serialize_map in localization writes nothing and still answers 0.
- deserialize_map of a missing, truncated or mismatched pair only logs; the node keeps mapping on its
  scratch graph (a node or two), which the next serialize would write over the kept graph.
- Nodes are added per minimum_travel_distance / minimum_travel_heading of *odometry* motion while
  mapping: wheels spinning on a stand add phantom nodes, because odometry moves and the room does not.
- Started with map_file_name + map_start_pose (the seed's start order), the first scan after loading is
  processed in mapping mode and becomes a permanent node at the matched pose: within +-0.25 m and
  +-20 deg of the truth it lands right, otherwise at the wrong start pose (doubled walls: ``spoiled``).
- Loop closures in localization mode move permanent nodes a little; the next serialize in mapping keeps
  the moved nodes.
- Graph files are Boost-like binary archives written in place without a temporary file, sized like the
  real ones: a correlation-grid block sized by max_laser_range (about 3 MB at 8 m, 16 MB at 20 m) in the
  .posegraph, and per-node scan records (the seed's first room map of ~160 nodes: 4.0 MB + 0.61 MB).
  ``crash_next_serialize`` kills the node half-way through writing the .posegraph (truncated file);
  ``serialize_stall_s`` stalls it half-way (so a test can kill the supervisor in the middle of a save).
- Poses carry a fit score: high while the estimate agrees with the truth and the scan sees mapped
  space, low once the estimate is off by more than the matcher's window (a wrong start pose, a kidnap).
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import struct
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from mapkeeper.components.backend import GraphSize, MatchType, Pose, wrap_angle
from mapkeeper.errors import SlamError
from mapkeeper.mapfolder import graph_files

if TYPE_CHECKING:
    import numpy as np
    import numpy.typing as npt

    from mapkeeper.schema.models import RobotSpec

__all__ = ["ARCHIVE_SIGNATURE", "Room", "SimNode", "SimParams", "SimRobot", "SimSlamToolbox", "read_graph"]

log = logging.getLogger(__name__)

ARCHIVE_SIGNATURE = b"serialization::archive"
_LIBRARY_VERSION = 17  # Boost 1.74 (jammy) writes archive library version 17
_SIM_MAGIC = b"MKSIM1"
_MATCH_WINDOW_M = 0.25
_MATCH_WINDOW_RAD = math.radians(20.0)


@dataclass(frozen=True)
class Room:
    """The simulated room: an axis-aligned rectangle in the world (= kept map) frame."""

    x0: float = -1.36
    y0: float = -3.11
    x1: float = 3.14
    y1: float = 3.89

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside, ``margin`` metres away from the walls."""
        return self.x0 + margin <= x <= self.x1 - margin and self.y0 + margin <= y <= self.y1 - margin


@dataclass(frozen=True)
class SimParams:
    """The slam_toolbox parameters the simulator reacts to (the rest do not change what it models)."""

    max_laser_range: float = 8.0
    resolution: float = 0.05
    minimum_travel_distance: float = 0.2
    minimum_travel_heading: float = 0.3
    correlation_search_space_dimension: float = 0.5
    correlation_search_space_resolution: float = 0.01
    loop_search_space_dimension: float = 8.0
    loop_search_space_resolution: float = 0.05
    beams: int = 470
    """Readings per scan kept per node (sizes the per-node records)."""
    room: Room = field(default_factory=Room)

    @classmethod
    def from_spec(cls, spec: RobotSpec) -> SimParams:
        """Parameters as the spec's slam.yaml sets them: the spec's resolved slam parameter set (overrides,
        values derived from the lidar, stock values), resolved once by the loader."""
        slam = spec.resolved_slam

        def value(name: str) -> float:
            return float(slam.value(name))

        return cls(
            max_laser_range=value("max_laser_range"),
            resolution=value("resolution"),
            minimum_travel_distance=value("minimum_travel_distance"),
            minimum_travel_heading=value("minimum_travel_heading"),
            correlation_search_space_dimension=value("correlation_search_space_dimension"),
            correlation_search_space_resolution=value("correlation_search_space_resolution"),
            loop_search_space_dimension=value("loop_search_space_dimension"),
            loop_search_space_resolution=value("loop_search_space_resolution"),
        )

    def grid_bytes(self) -> int:
        """Size of the correlation grids karto stores in the .posegraph (sequential + loop matcher).

        Karto sizes each grid as search dimension / resolution plus a margin of the laser range on
        both sides, one byte per cell: that is why max_laser_range dominates the graph's size.
        """
        total = 0
        for dim, res in (
            (self.correlation_search_space_dimension, self.correlation_search_space_resolution),
            (self.loop_search_space_dimension, self.loop_search_space_resolution),
        ):
            side = round(dim / res) + 2 * math.ceil(self.max_laser_range / res)
            total += side * side
        return total

    def posegraph_node_bytes(self) -> int:
        """One vertex with its scan (pose, covariance, readings, point cache) in the .posegraph."""
        return 128 + self.beams * 14

    def data_node_bytes(self) -> int:
        """One scan record in the .data (dataset) archive."""
        return 64 + self.beams * 8


@dataclass
class SimNode:
    """A permanent node of the graph; ``truth`` is where the robot really was (for tests)."""

    id: int
    pose: Pose
    truth: Pose
    phantom: bool = False
    spoiled: bool = False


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


@dataclass(frozen=True)
class LoadedGraph:
    """What :func:`read_graph` found in a .posegraph + .data pair."""

    nodes: list[SimNode]
    origin: Pose
    tag: bytes


def _header() -> bytes:
    # boost::archive::binary_oarchive: signature as a length-prefixed string, library version, then
    # the sizes of int/long/float/double and an endianness probe
    return (
        struct.pack("<Q", len(ARCHIVE_SIGNATURE))
        + ARCHIVE_SIGNATURE
        + struct.pack("<H", _LIBRARY_VERSION)
        + bytes([4, 8, 4, 8])
        + struct.pack("<i", 1)
    )


_NODE = struct.Struct("<IBBdddddd")


def _filler(seed: bytes, n: int) -> bytes:
    """Deterministic bytes standing in for a node's readings (change when the node moves)."""
    block = hashlib.blake2b(seed, digest_size=64).digest()
    reps, rest = divmod(n, len(block))
    return block * reps + block[:rest]


class SimGraphError(Exception):
    """A graph pair the simulated node cannot read (what the real node only logs)."""


def read_graph(base: str | Path, params: SimParams) -> LoadedGraph:
    """Read a pair the simulator wrote; SimGraphError when either file is missing, short or mismatched."""
    pg_file, data_file = graph_files(str(base))
    try:
        pg = Path(pg_file).read_bytes()
        data = Path(data_file).read_bytes()
    except OSError as exc:
        raise SimGraphError(f"cannot open {exc.filename}: {exc.strerror}") from exc
    head = _header()
    for name, blob in ((pg_file, pg), (data_file, data)):
        if not blob.startswith(head):
            raise SimGraphError(f"{name}: not a boost binary archive (invalid signature)")
    off = len(head)
    meta = struct.Struct("<6s8sQddd")
    if len(pg) < off + meta.size:
        raise SimGraphError(f"{pg_file}: input stream error (truncated)")
    magic, tag, count, ox, oy, oyaw = meta.unpack_from(pg, off)
    if magic != _SIM_MAGIC:
        raise SimGraphError(f"{pg_file}: unsupported archive content")
    off += meta.size
    node_bytes = params.posegraph_node_bytes()
    expect = off + count * node_bytes + params.grid_bytes()
    if len(pg) != expect:
        raise SimGraphError(f"{pg_file}: input stream error ({len(pg)} bytes, expected {expect})")
    nodes: list[SimNode] = []
    for i in range(count):
        nid, phantom, spoiled, x, y, yaw, tx, ty, tyaw = _NODE.unpack_from(pg, off + i * node_bytes)
        nodes.append(SimNode(nid, Pose(x, y, yaw), Pose(tx, ty, tyaw), bool(phantom), bool(spoiled)))
    dmeta = struct.Struct("<8sQ")
    if len(data) < len(head) + dmeta.size:
        raise SimGraphError(f"{data_file}: input stream error (truncated)")
    dtag, dcount = dmeta.unpack_from(data, len(head))
    if len(data) != len(head) + dmeta.size + dcount * params.data_node_bytes():
        raise SimGraphError(f"{data_file}: input stream error (truncated)")
    if dtag != tag or dcount != count:
        raise SimGraphError(f"{data_file} does not belong to {pg_file} (not from the same save)")
    return LoadedGraph(nodes, Pose(ox, oy, oyaw), tag)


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
        self.mode: Literal["mapping", "localization"] = "mapping"  # whatever `mode` says
        self.initialpose_subscribed = False
        self.dead = False
        self.crash_next_serialize = False
        self.serialize_stall_s = 0.0
        """Wall seconds the next serialize stalls half-way (a 13.5 MB graph on a Jetson takes a while)."""
        self.fit_override: float | None = None
        self.ignored_initial_poses = 0
        self.loop_closure_moves = 0
        self.logs: list[str] = []
        self.calls: list[str] = []
        self.last_status: dict[str, object] = {}
        self._scans = 0
        self._saves = 0
        # the graph's frame starts where the robot stands when the node starts (odometry origin)
        self._graph = _Graph([], _compose(robot.truth, _inverse(robot.odom)))
        self._map_to_odom = _ORIGIN
        self._first_scan_pending = False
        self._last_scan_odom = robot.odom
        if map_file_name is not None and map_start_pose is not None:
            # map_file_name is honoured only together with map_start_pose (FIELD_NOTES)
            if self._load(map_file_name, map_start_pose, processing="mapping"):
                self._first_scan_pending = True
        elif map_file_name is not None:
            self._log("warn", "map_file_name set without map_start_pose or map_start_at_dock: ignored")
        # the node's first scan almost surely arrives before any supervisor call: in mapping mode it
        # becomes a permanent node (of the loaded graph, or of a scratch graph)
        self.process_scan()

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

    def estimate(self) -> Pose:
        """The pose the node publishes: map->odom composed with odometry."""
        return _compose(self._map_to_odom, self.robot.odom)

    def _truth_in_graph(self) -> Pose:
        return _compose(_inverse(self._graph.origin), self.robot.truth)

    # ----------------------------------------------------------------------------------------- scans

    def process_scan(self) -> tuple[Pose, float] | None:
        """One scan: match, maybe add a node, return (published pose, fit); None when the node is dead."""
        if self.dead:
            return None
        self._scans += 1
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
            self._maybe_add_node(est, truth)
        elif self._scans % 50 == 0 and self._graph.nodes and self.robot.odom != self._last_scan_odom:
            self._loop_closure_nudge(est)
        self._last_scan_odom = self.robot.odom
        if self.fit_override is not None:
            fit = self.fit_override
        return est, fit

    def _maybe_add_node(self, est: Pose, truth: Pose) -> None:
        g = self._graph
        last = g.last_node_odom
        odom = self.robot.odom
        if self._first_scan_pending or last is None:
            add = True
        else:
            add = (
                last.distance_to(odom) >= self.params.minimum_travel_distance - 1e-9
                or last.turn_to(odom) >= self.params.minimum_travel_heading - 1e-9
            )
        if not add:
            return
        truth_world = self.robot.truth
        prev = g.nodes[-1].truth if g.nodes else None
        phantom = (
            prev is not None
            and last is not None
            and prev.distance_to(truth_world) < 0.02
            and prev.turn_to(truth_world) < 0.02
        )
        spoiled = est.distance_to(truth) > _MATCH_WINDOW_M or est.turn_to(truth) > _MATCH_WINDOW_RAD
        nid = g.nodes[-1].id + 1 if g.nodes else 0
        g.nodes.append(SimNode(nid, est, truth_world, phantom=phantom, spoiled=spoiled))
        g.last_node_odom = odom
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

    def graph_size(self) -> GraphSize:
        """Node count (graph_visualization markers on the real node)."""
        self._alive("graph_visualization")
        return GraphSize(len(self._graph.nodes))

    def deserialize_map(self, filename: str, match_type: MatchType, pose: Pose) -> None:
        """Load a pair; a failure is only logged (the node keeps its scratch graph)."""
        self._alive("deserialize_map")
        processing: Literal["mapping", "localization"] = (
            "localization" if match_type == MatchType.LOCALIZE_AT_POSE else "mapping"
        )
        if self._load(filename, pose, processing=processing) and match_type == MatchType.START_AT_GIVEN_POSE:
            self._first_scan_pending = True

    def _load(self, filename: str, pose: Pose, *, processing: Literal["mapping", "localization"]) -> bool:
        try:
            loaded = read_graph(filename, self.params)
        except SimGraphError as exc:
            self._log("error", f"failed to load pose graph: {exc}")
            return False
        self._graph = _Graph(loaded.nodes, loaded.origin)
        self._map_to_odom = _compose(pose, _inverse(self.robot.odom))
        if processing == "localization" and self.node == "map_and_localization":
            self.mode = "localization"
        self._graph.last_node_odom = self.robot.odom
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
        p = self.params
        self._saves += 1
        tag = hashlib.blake2b(f"{id(self)}:{self._saves}:{os.getpid()}".encode(), digest_size=8).digest()
        g = self._graph
        head = _header()
        node_bytes = p.posegraph_node_bytes()
        pg_file, data_file = graph_files(filename)
        with Path(pg_file).open("wb") as f:  # in place, like karto: a crash truncates it
            f.write(head)
            f.write(struct.pack("<6s8sQddd", _SIM_MAGIC, tag, len(g.nodes), g.origin.x, g.origin.y, g.origin.yaw))
            for i, n in enumerate(g.nodes):
                rec = _NODE.pack(n.id, n.phantom, n.spoiled, n.pose.x, n.pose.y, n.pose.yaw, *n.truth.as_list())
                f.write(rec + _filler(rec, node_bytes - len(rec)))
                if self.serialize_stall_s > 0 and i == len(g.nodes) // 2:
                    f.flush()
                    time.sleep(self.serialize_stall_s)
                    self.serialize_stall_s = 0.0
                if self.crash_next_serialize and i >= len(g.nodes) // 2:
                    f.flush()
                    self.dead = True
                    self.crash_next_serialize = False
                    self._log("fatal", "process died while writing the pose graph")
                    raise SlamError("/slam_toolbox/serialize_map: no answer (the node died)")
            f.write(bytes(p.grid_bytes()))
        dnode = p.data_node_bytes()
        with Path(data_file).open("wb") as f:
            f.write(head)
            f.write(struct.pack("<8sQ", tag, len(g.nodes)))
            for n in g.nodes:
                rec = struct.pack("<Iddd", n.id, n.pose.x, n.pose.y, n.pose.yaw)
                f.write(rec + _filler(rec + b"scan", dnode - len(rec)))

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
