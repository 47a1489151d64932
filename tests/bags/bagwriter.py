"""Test bags with known truth, written with rosbags' Writer the way Humble's rosbag2 would read them.

A simulated robot drives a circle in a small walled room with a few boxes. Its lidar is ray-cast
against the room (so scans really change with the motion), odometry integrates the commanded motion,
and :class:`Drive` adds the faults the checks must find: a stand window (wheels spin, odometry keeps
counting, the scan is frozen), plugged-in motion, a missing TF link, a wrong map -> odom rate, header
range limits that differ from the spec, readings beyond the header's range_max, other frame names.
Bags are written as version 8 (Humble reads 8, not 9), with transient_local offered QoS for /map
and /tf_static so that playback latches them.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import numpy.typing as npt
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

__all__ = [
    "Drive",
    "Room",
    "latched_qos",
    "scan_ranges",
    "typestore",
    "write_drive",
    "write_map_bag",
    "write_ros1_strings",
    "write_service_event_bag",
]

Floats = npt.NDArray[np.float64]
TS = get_typestore(Stores.ROS2_HUMBLE)
START_NS = 1_760_000_000_000_000_000  # bag time of the first message (2025-10-09)


def typestore() -> Any:
    """The Humble typestore the test bags are written with."""
    return TS


def _qos(durability: QosDurability) -> Qos:
    zero = QosTime(0, 0)
    return Qos(
        QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, durability, zero, zero, QosLiveliness.AUTOMATIC, zero, False
    )


def latched_qos() -> list[Qos]:
    """Offered QoS for /map and /tf_static: transient_local, or playback won't latch them."""
    return [_qos(QosDurability.TRANSIENT_LOCAL)]


@dataclass(frozen=True)
class Room:
    """Walls and boxes as line segments (x0, y0, x1, y1), metres, in the map frame."""

    segments: tuple[tuple[float, float, float, float], ...] = ()

    @staticmethod
    def default() -> Room:
        """A 6 x 4 m room (every wall within a 7.94 m lidar) with three boxes, centred on the origin."""
        segs: list[tuple[float, float, float, float]] = []

        def box(x0: float, y0: float, x1: float, y1: float) -> None:
            segs.extend([(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)])

        box(-3.0, -2.0, 3.0, 2.0)
        box(-0.4, -0.3, 0.4, 0.3)
        box(2.2, 1.2, 2.6, 1.6)
        box(-2.7, -1.7, -2.2, -1.4)
        return Room(tuple(segs))


def scan_ranges(room: Room, x: float, y: float, yaw: float, angles: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """Ray-cast beams at ``angles`` (robot frame) from (x, y, yaw) against the room; inf where nothing is hit."""
    seg = np.asarray(room.segments, dtype=np.float64)
    d = np.stack([np.cos(angles + yaw), np.sin(angles + yaw)], axis=1)[:, None, :]  # (beams, 1, 2)
    p0 = seg[None, :, 0:2]
    e = seg[None, :, 2:4] - p0
    w = p0 - np.array([x, y])[None, None, :]
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / den
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    out: Floats = np.where(hit, t, np.inf).min(axis=1)
    return out


@dataclass
class Drive:
    """A drive with known truth. Times are seconds from the bag start."""

    duration_s: float = 30.0
    speed: float = 0.3  # m/s along a circle of ``radius`` around the room's centre
    radius: float = 1.3
    still: Sequence[tuple[float, float]] = ()  # the robot really stands (odometry too)
    stand: Sequence[tuple[float, float]] = ()  # wheels spin on a stand: odometry moves, the world does not
    plugged: Sequence[tuple[float, float]] = ()  # the driver reports plugged=true
    plugged_via: Literal["driver", "battery", "both"] = "driver"
    scan_hz: float = 10.0
    odom_hz: float = 50.0
    tf_hz: float = 50.0
    map_odom_hz: float | None = 50.0  # None: no map -> odom (slam_toolbox not running)
    odom_base_tf: bool = True  # publish odom -> base on /tf
    odom_topic: str | None = "/odom"
    frames: tuple[str, str, str] = ("map", "odom", "base_link")
    scan_frame: str = "laser"
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # laser in the base frame (x, y, yaw)
    static_child: str | None = None  # frame /tf_static links to base (default: scan_frame)
    scan_topic: str = "/scan"
    scan_copies: tuple[str, ...] = ()  # more LaserScan topics carrying the same scans (a second lidar driver)
    beams: int = 360
    range_min: float = 0.12  # header values
    range_max: float = 7.94
    beyond_share: float = 0.0  # share of readings reported beyond the header's range_max
    noise_m: float = 0.005
    driver_topic: str = "/rosorin_board_driver/state"
    battery_topic: str = "/battery_state"
    storage: Literal["sqlite3", "mcap"] = "sqlite3"
    compression: Literal["none", "file", "message"] = "none"
    seed: int = 7


def _in(t: float, windows: Sequence[tuple[float, float]]) -> bool:
    return any(a <= t < b for a, b in windows)


def _stamp(ns: int) -> Any:
    return TS.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns: int, frame: str) -> Any:
    return TS.types["std_msgs/msg/Header"](stamp=_stamp(ns), frame_id=frame)


def _quat(yaw: float) -> Any:
    return TS.types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))


def _transform(ns: int, parent: str, child: str, pose: tuple[float, float, float]) -> Any:
    x, y, yaw = pose
    t = TS.types
    return t["geometry_msgs/msg/TransformStamped"](
        header=_header(ns, parent),
        child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.0), rotation=_quat(yaw)
        ),
    )


def _tf(transforms: list[Any]) -> Any:
    return TS.types["tf2_msgs/msg/TFMessage"](transforms=transforms)


class _Sim:
    """True and odometry poses over time: drive on a circle, except where still or on the stand."""

    def __init__(self, drive: Drive, dt: float = 0.002) -> None:
        self.dt = dt
        n = int(drive.duration_s / dt) + 2
        ts = np.arange(n) * dt
        moving = np.array([not _in(t, drive.still) for t in ts])
        on_stand = np.array([_in(t, drive.stand) for t in ts])
        w = drive.speed / drive.radius
        v_cmd = np.where(moving, drive.speed, 0.0)
        w_cmd = np.where(moving, w, 0.0)
        # odometry integrates the commanded motion; the world only where the wheels touch the floor
        self.odom = self._integrate(v_cmd, w_cmd, dt, drive.radius)
        real = ~on_stand
        self.true = self._integrate(v_cmd * real, w_cmd * real, dt, drive.radius)

    @staticmethod
    def _integrate(
        v: npt.NDArray[np.float64], w: npt.NDArray[np.float64], dt: float, r: float
    ) -> npt.NDArray[np.float64]:
        yaw = np.pi / 2 + np.concatenate([[0.0], np.cumsum(w[:-1] * dt)])
        x = r + np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(yaw[:-1]) * dt)])
        y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(yaw[:-1]) * dt)])
        return np.stack([x, y, yaw], axis=1)

    def at(self, which: npt.NDArray[np.float64], t: float) -> tuple[float, float, float]:
        i = min(round(t / self.dt), len(which) - 1)
        x, y, yaw = which[i]
        return float(x), float(y), float(yaw)


def _messages(drive: Drive, room: Room) -> Iterator[tuple[str, int, Any]]:
    """(topic, bag time ns, message) in time order."""
    sim = _Sim(drive)
    rng = np.random.default_rng(drive.seed)
    map_f, odom_f, base_f = drive.frames
    events: list[tuple[float, int, str]] = []

    def every(hz: float | None, kind: str, prio: int) -> None:
        if not hz:
            return
        k = 0
        while (t := k / hz) < drive.duration_s:
            events.append((t + prio * 1e-6, prio, kind))
            k += 1

    every(drive.odom_hz if drive.odom_topic else None, "odom", 1)
    every(drive.tf_hz if drive.odom_base_tf else None, "tf_odom", 2)
    every(drive.map_odom_hz, "tf_map", 3)
    every(drive.scan_hz, "scan", 4)
    every(2.0, "plug", 5)
    events.sort()
    angles = np.linspace(-math.pi, math.pi, drive.beams, endpoint=False)
    inc = 2 * math.pi / drive.beams
    types = TS.types

    yield "/tf_static", 0, _tf([_transform(0, base_f, drive.static_child or drive.scan_frame, drive.lidar_mount)])
    for t, _prio, kind in events:
        ns = START_NS + int(t * 1e9)
        ox, oy, oyaw = sim.at(sim.odom, t)
        if kind == "odom":
            assert drive.odom_topic
            twist = types["geometry_msgs/msg/Twist"](
                linear=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
                angular=types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            )
            yield (
                drive.odom_topic,
                ns,
                types["nav_msgs/msg/Odometry"](
                    header=_header(ns, odom_f),
                    child_frame_id=base_f,
                    pose=types["geometry_msgs/msg/PoseWithCovariance"](
                        pose=types["geometry_msgs/msg/Pose"](
                            position=types["geometry_msgs/msg/Point"](x=ox, y=oy, z=0.0), orientation=_quat(oyaw)
                        ),
                        covariance=np.zeros(36),
                    ),
                    twist=types["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
                ),
            )
        elif kind == "tf_odom":
            yield "/tf", ns, _tf([_transform(ns, odom_f, base_f, (ox, oy, oyaw))])
        elif kind == "tf_map":
            # map -> odom = true * odom^-1 (slam's correction of the odometry drift)
            tx, ty, tyaw = sim.at(sim.true, t)
            dyaw = tyaw - oyaw
            c, s = math.cos(dyaw), math.sin(dyaw)
            mx, my = tx - (c * ox - s * oy), ty - (s * ox + c * oy)
            yield "/tf", ns, _tf([_transform(ns, map_f, odom_f, (mx, my, dyaw))])
        elif kind == "scan":
            tx, ty, tyaw = sim.at(sim.true, t)
            mx, my, myaw = drive.lidar_mount
            lx, ly = tx + math.cos(tyaw) * mx - math.sin(tyaw) * my, ty + math.sin(tyaw) * mx + math.cos(tyaw) * my
            r = scan_ranges(room, lx, ly, tyaw + myaw, angles) + rng.normal(0.0, drive.noise_m, drive.beams)
            if drive.beyond_share:
                pick = rng.random(drive.beams) < drive.beyond_share
                r[pick] = drive.range_max + 0.5 + rng.random(int(pick.sum()))
            scan = types["sensor_msgs/msg/LaserScan"](
                header=_header(ns, drive.scan_frame),
                angle_min=-math.pi,
                angle_max=math.pi - inc,
                angle_increment=inc,
                time_increment=0.0,
                scan_time=1.0 / drive.scan_hz,
                range_min=drive.range_min,
                range_max=drive.range_max,
                ranges=r.astype(np.float32),
                intensities=np.zeros(0, dtype=np.float32),
            )
            for topic in (drive.scan_topic, *drive.scan_copies):
                yield topic, ns, scan
        elif kind == "plug":
            plugged = _in(t, drive.plugged)
            if drive.plugged_via in ("driver", "both"):
                state = json.dumps({"enabled": True, "plugged": plugged, "voltage": 12.6 if plugged else 11.9})
                yield drive.driver_topic, ns, types["std_msgs/msg/String"](data=state)
            if drive.plugged_via in ("battery", "both"):
                yield (
                    drive.battery_topic,
                    ns,
                    types["sensor_msgs/msg/BatteryState"](
                        header=_header(ns, base_f),
                        voltage=12.0,
                        temperature=25.0,
                        current=0.5 if plugged else -1.0,
                        charge=1.0,
                        capacity=2.0,
                        design_capacity=2.0,
                        percentage=0.5,
                        power_supply_status=1 if plugged else 2,
                        power_supply_health=1,
                        power_supply_technology=2,
                        present=True,
                        cell_voltage=np.zeros(0, dtype=np.float32),
                        cell_temperature=np.zeros(0, dtype=np.float32),
                        location="",
                        serial_number="",
                    ),
                )


_MSGTYPES = {
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/tf": "tf2_msgs/msg/TFMessage",
}


def _open_writer(path: Path, storage: str, compression: str) -> Writer:
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    writer = Writer(path, version=8, storage_plugin=plugin)
    if compression != "none":
        mode = CompressionMode.FILE if compression == "file" else CompressionMode.MESSAGE
        writer.set_compression(mode, CompressionFormat.ZSTD)
    return writer


def write_drive(path: Path, drive: Drive | None = None, room: Room | None = None) -> Path:
    """Write ``drive`` as a rosbag2 directory at ``path`` (which must not exist); return ``path``."""
    drive = drive or Drive()
    room = room or Room.default()
    msgtypes = dict(_MSGTYPES)
    if drive.odom_topic:
        msgtypes[drive.odom_topic] = "nav_msgs/msg/Odometry"
    for topic in (drive.scan_topic, *drive.scan_copies):
        msgtypes[topic] = "sensor_msgs/msg/LaserScan"
    msgtypes[drive.driver_topic] = "std_msgs/msg/String"
    msgtypes[drive.battery_topic] = "sensor_msgs/msg/BatteryState"
    with _open_writer(path, drive.storage, drive.compression) as writer:
        conns: dict[str, Any] = {}
        for topic, ns, msg in _messages(drive, room):
            if topic not in conns:
                qos = latched_qos() if topic in ("/tf_static", "/map") else [_qos(QosDurability.VOLATILE)]
                conns[topic] = writer.add_connection(topic, msgtypes[topic], typestore=TS, offered_qos_profiles=qos)
            writer.write(conns[topic], ns if ns else START_NS, TS.serialize_cdr(msg, msgtypes[topic]))
    return path


def occupancy_grid(
    data: npt.NDArray[np.int8], resolution: float, origin: tuple[float, float, float], stamp_ns: int, frame: str = "map"
) -> Any:
    """A nav_msgs/msg/OccupancyGrid from a grid in Nav2 order (row 0 = bottom)."""
    t = TS.types
    height, width = data.shape
    return t["nav_msgs/msg/OccupancyGrid"](
        header=_header(stamp_ns, frame),
        info=t["nav_msgs/msg/MapMetaData"](
            map_load_time=_stamp(stamp_ns),
            resolution=resolution,
            width=width,
            height=height,
            origin=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](x=origin[0], y=origin[1], z=0.0), orientation=_quat(origin[2])
            ),
        ),
        data=np.ascontiguousarray(data, dtype=np.int8).reshape(-1),
    )


def write_map_bag(
    path: Path,
    grids: Sequence[tuple[int, Any]],
    *,
    topic: str = "/map",
    storage: Literal["sqlite3", "mcap"] = "sqlite3",
) -> Path:
    """Write OccupancyGrid messages ``(bag time ns, grid)`` on ``topic`` with transient_local QoS."""
    with _open_writer(path, storage, "none") as writer:
        conn = writer.add_connection(
            topic, "nav_msgs/msg/OccupancyGrid", typestore=TS, offered_qos_profiles=latched_qos()
        )
        for ns, grid in grids:
            writer.write(conn, ns, TS.serialize_cdr(grid, "nav_msgs/msg/OccupancyGrid"))
    return path


def write_service_event_bag(path: Path, drive: Drive | None = None) -> Path:
    """An MCAP drive that also recorded a service's events, with the schema rosbag2 writes for them.

    rosbag2 (Iron and later) records ``/add_two_ints/_service_event`` as
    ``example_interfaces/srv/AddTwoInts_Event`` and stores the service's .srv text as its ros2msg
    schema (ros2/rosbag2 issue 2365: "raw service definition is stored in mcap schema").
    """
    write_drive(path, drive or Drive(duration_s=4.0, storage="mcap"))
    srv = "=" * 80 + "\nSRV: example_interfaces/srv/AddTwoInts\nint64 a\nint64 b\n---\nint64 sum\n"
    events = path.parent / f"{path.name}.events"
    with Writer(events, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection(
            "/add_two_ints/_service_event",
            "example_interfaces/srv/AddTwoInts_Event",
            msgdef=srv,
            rihs01="RIHS01_" + "0" * 64,
        )
        writer.write(conn, START_NS + 10**9, bytes(4) + bytes(40))
    _merge_mcap_dirs(path, events)
    return path


def _merge_mcap_dirs(path: Path, extra: Path) -> None:
    """Add ``extra``'s storage file to the bag at ``path`` (rosbag2 bags may have several files)."""
    import shutil

    import yaml

    meta = yaml.safe_load((path / "metadata.yaml").read_text())
    more = yaml.safe_load((extra / "metadata.yaml").read_text())
    info, add = meta["rosbag2_bagfile_information"], more["rosbag2_bagfile_information"]
    for name in add["relative_file_paths"]:
        shutil.move(extra / name, path / f"events_{name}")
        info["relative_file_paths"].append(f"events_{name}")
    info["files"] += [dict(f, path=f"events_{f['path']}") for f in add["files"]]
    info["topics_with_message_count"] += add["topics_with_message_count"]
    info["message_count"] += add["message_count"]
    (path / "metadata.yaml").write_text(yaml.safe_dump(meta))
    shutil.rmtree(extra)


_U32 = struct.Struct("<I")


def write_ros1_strings(path: Path, count: int = 5, *, index_field: bool = False) -> Path:
    """A ROS 1 (v2.0) bag of ``count`` std_msgs/String messages on /chatter.

    ``index_field`` adds one field to every INDEX_DATA record's header. The format allows it (a
    record header is a list of name=value fields; readers look fields up by name), but rosbags'
    rosbag1 reader expects exactly the four fields rosbag writes (``assert size == 47`` in
    ``read_index_data``), so it cannot index such a bag.
    """
    from rosbags.rosbag1 import Writer as Ros1Writer

    ts1 = get_typestore(Stores.ROS1_NOETIC)
    string = ts1.types["std_msgs/msg/String"]
    with Ros1Writer(path) as writer:
        conn = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts1)
        for i in range(count):
            writer.write(
                conn, START_NS + i * 10**8, ts1.serialize_ros1(string(data=f"hello {i}"), "std_msgs/msg/String")
            )
    if index_field:
        _widen_index_records(path)
    return path


def _records(raw: bytes, pos: int) -> Iterator[tuple[int, list[tuple[bytes, bytes]], bytes]]:
    """Each ROS 1 bag record from ``pos``: offset, header fields, data."""
    while pos < len(raw):
        (hlen,) = _U32.unpack_from(raw, pos)
        header, fields, at = raw[pos + 4 : pos + 4 + hlen], [], 0
        while at < hlen:
            (flen,) = _U32.unpack_from(header, at)
            name, _, value = header[at + 4 : at + 4 + flen].partition(b"=")
            fields.append((name, value))
            at += 4 + flen
        dpos = pos + 4 + hlen
        (dlen,) = _U32.unpack_from(raw, dpos)
        yield pos, fields, raw[dpos + 4 : dpos + 4 + dlen]
        pos = dpos + 4 + dlen


def _record(fields: list[tuple[bytes, bytes]], data: bytes) -> bytes:
    header = b"".join(_U32.pack(len(n) + 1 + len(v)) + n + b"=" + v for n, v in fields)
    return _U32.pack(len(header)) + header + _U32.pack(len(data)) + data


def _widen_index_records(path: Path) -> None:
    """Rewrite the bag with an extra ``hint=1`` field in each INDEX_DATA header; fix the offsets."""
    raw = path.read_bytes()
    magic = b"#ROSBAG V2.0\n"
    records = list(_records(raw, len(magic)))
    for _pos, fields, _data in records:
        if dict(fields)[b"op"] == b"\x04":  # INDEX_DATA
            fields.append((b"hint", b"1"))
    moved, at = {}, len(magic)
    for pos, fields, data in records:
        moved[pos] = at
        at += len(_record(fields, data))
    out = bytearray(magic)
    for _pos, fields, data in records:
        for i, (name, value) in enumerate(fields):
            if name in (b"index_pos", b"chunk_pos"):  # BAGHEADER, CHUNK_INFO: u64 file offsets
                fields[i] = (name, struct.pack("<Q", moved[struct.unpack("<Q", value)[0]]))
        out += _record(fields, data)
    path.write_bytes(bytes(out))
