"""The simulated node's world and graph files: the room, the parameters it reacts to, its graph pair.

The pair is a Boost-like binary archive (``22 serialization::archive 17`` and the sizes probe, as
boost::archive::binary_oarchive writes it on jammy), sized like the real one, measured on real 2.6.10:
a fixed block sized mostly by max_laser_range in the .posegraph (3.4 MB at 8 m, 18 MB at 20 m) and
per-node scan records of about 40 bytes a reading in each file (the seed's first room map, 4.0 MB +
0.61 MB, is about 32 nodes of 470 readings). Both files are written in place with no temporary file, as
karto's serialization does, so a crash leaves a truncated file.
"""

from __future__ import annotations

import hashlib
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

from mapkeeper.components.backend import Pose
from mapkeeper.mapfolder import graph_files

if TYPE_CHECKING:
    from mapkeeper.schema.models import RobotSpec

__all__ = [
    "ARCHIVE_SIGNATURE",
    "LoadedGraph",
    "Room",
    "SimGraphError",
    "SimNode",
    "SimParams",
    "pair_tags",
    "read_graph",
    "write_graph",
]

ARCHIVE_SIGNATURE = b"serialization::archive"
# measured on real 2.6.10 (see SimParams): what the .posegraph holds besides the grids, and the .data's frame
_PG_FIXED = 263147
_PG_PER_RANGE_METRE = 18244.5
_PG_PER_BEAM = 84
_DATA_FIXED = 1403
_LIBRARY_VERSION = 17  # Boost 1.74 (jammy) writes archive library version 17
_SIM_MAGIC = b"MKSIM1"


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
    minimum_time_interval: float = 0.5
    """shouldProcessScan's time filter (async node only)."""
    throttle_scans: int = 1
    scan_period_s: float = 0.1
    """The lidar's scan period (the simulated drive's 10 Hz)."""
    map_update_interval: float = 5.0
    """/map and the graph markers are published this often (slam_toolbox_common.cpp publishVisualizations)."""
    scan_buffer_size: int = 10
    """Localization-buffer vertices kept (Mapper.cpp AddScanToLocalizationBuffer)."""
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
            minimum_time_interval=value("minimum_time_interval"),
            throttle_scans=int(slam.value("throttle_scans")),
            map_update_interval=value("map_update_interval"),
            scan_buffer_size=int(slam.value("scan_buffer_size")),
        )

    def grid_bytes(self) -> int:
        """The fixed part of the .posegraph: karto's correlation grids (sequential and loop matcher) and the
        rest of the Mapper, whatever the node count.

        Karto sizes each grid as search dimension / resolution plus a margin of the laser range on both
        sides, one byte per cell: that is why max_laser_range dominates the graph's size. The rest (lookup
        tables along the range, the laser's description) was measured on real 2.6.10 (rendered slam.yaml,
        max_laser_range 4, 8 and 20 m, 360 and 720 readings): within 0.1 % of 1.19, 3.39 and 17.98 MB.
        """
        total = 0
        for dim, res in (
            (self.correlation_search_space_dimension, self.correlation_search_space_resolution),
            (self.loop_search_space_dimension, self.loop_search_space_resolution),
        ):
            side = round(dim / res) + 2 * math.ceil(self.max_laser_range / res)
            total += side * side
        return total + _PG_FIXED + round(_PG_PER_RANGE_METRE * self.max_laser_range) + _PG_PER_BEAM * self.beams

    def posegraph_node_bytes(self) -> int:
        """One vertex with its scan (pose, covariance, readings, point cache) in the .posegraph: real 2.6.10
        writes 547 bytes and 40 per reading (14947 at 360 readings, 29347 at 720)."""
        return 547 + 40 * self.beams

    def data_node_bytes(self) -> int:
        """One scan record in the .data (dataset) archive: real 2.6.10, 279 bytes and 40 per reading."""
        return 279 + 40 * self.beams

    def data_fixed_bytes(self) -> int:
        """The .data archive without its scans (real 2.6.10: 1403 bytes)."""
        return _DATA_FIXED


@dataclass
class SimNode:
    """A permanent node of the graph; ``truth`` is where the robot really was (for tests)."""

    id: int
    pose: Pose
    truth: Pose
    phantom: bool = False
    spoiled: bool = False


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


_META = struct.Struct("<6s8sQddd")
_DMETA = struct.Struct("<8sQ")


def read_graph(base: str | Path, params: SimParams) -> LoadedGraph:
    """Read a pair the simulator wrote; SimGraphError when either file is missing, short or not an archive.

    A .posegraph beside the .data of another save loads, as on real 2.6.10 (serialization::read checks
    nothing across the two files, measured in tests/ros/test_sim_vs_real_start.py): the graph is the
    .posegraph's. ``LoadedGraph.tag`` differs from the .data's then (:func:`pair_tags`).
    """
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
    if len(pg) < off + _META.size:
        raise SimGraphError(f"{pg_file}: input stream error (truncated)")
    magic, tag, count, ox, oy, oyaw = _META.unpack_from(pg, off)
    if magic != _SIM_MAGIC:
        raise SimGraphError(f"{pg_file}: unsupported archive content")
    off += _META.size
    node_bytes = params.posegraph_node_bytes()
    expect = count * node_bytes + params.grid_bytes()
    if len(pg) != expect:
        raise SimGraphError(f"{pg_file}: input stream error ({len(pg)} bytes, expected {expect})")
    nodes: list[SimNode] = []
    for i in range(count):
        nid, phantom, spoiled, x, y, yaw, tx, ty, tyaw = _NODE.unpack_from(pg, off + i * node_bytes)
        nodes.append(SimNode(nid, Pose(x, y, yaw), Pose(tx, ty, tyaw), bool(phantom), bool(spoiled)))
    if len(data) < len(head) + _DMETA.size:
        raise SimGraphError(f"{data_file}: input stream error (truncated)")
    _, dcount = _DMETA.unpack_from(data, len(head))
    if len(data) != params.data_fixed_bytes() + dcount * params.data_node_bytes():
        raise SimGraphError(f"{data_file}: input stream error (truncated)")
    return LoadedGraph(nodes, Pose(ox, oy, oyaw), tag)


def pair_tags(base: str | Path) -> tuple[bytes, bytes]:
    """The save tags of a pair's .posegraph and .data (equal when both come from one save)."""
    pg_file, data_file = graph_files(str(base))
    off = len(_header())
    return (
        _META.unpack_from(Path(pg_file).read_bytes(), off)[1],
        _DMETA.unpack_from(Path(data_file).read_bytes(), off)[0],
    )


def write_graph(
    filename: str,
    nodes: Sequence[SimNode],
    origin: Pose,
    tag: bytes,
    params: SimParams,
    *,
    after_node: Callable[[int, IO[bytes]], None] | None = None,
) -> None:
    """Write ``<filename>.posegraph`` and ``.data`` in place, of real 2.6.10's sizes; ``after_node(i, file)``
    runs after the .posegraph record of node ``i`` (where the simulator stalls or dies half-way)."""
    head = _header()
    node_bytes = params.posegraph_node_bytes()
    pg_file, data_file = graph_files(filename)
    with Path(pg_file).open("wb") as f:
        f.write(head)
        f.write(_META.pack(_SIM_MAGIC, tag, len(nodes), origin.x, origin.y, origin.yaw))
        for i, n in enumerate(nodes):
            rec = _NODE.pack(n.id, n.phantom, n.spoiled, n.pose.x, n.pose.y, n.pose.yaw, *n.truth.as_list())
            f.write(rec + _filler(rec, node_bytes - len(rec)))
            if after_node is not None:
                after_node(i, f)
        f.write(bytes(params.grid_bytes() - len(head) - _META.size))
    dnode = params.data_node_bytes()
    with Path(data_file).open("wb") as f:
        f.write(head)
        f.write(_DMETA.pack(tag, len(nodes)))
        f.write(bytes(params.data_fixed_bytes() - len(head) - _DMETA.size))
        for n in nodes:
            rec = struct.pack("<Iddd", n.id, n.pose.x, n.pose.y, n.pose.yaw)
            f.write(rec + _filler(rec + b"scan", dnode - len(rec)))
