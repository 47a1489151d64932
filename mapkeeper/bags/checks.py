"""`mapkeeper bag check`: one streaming pass over a recorded drive, then the checks.

The pass keeps per-topic counters, per-TF-link counters, block-wise range statistics of the scans,
the latest odometry pose and one reference scan (for the phantom-motion test) — memory does not
grow with the bag beyond a few numbers per comparison. The checks then compare what was recorded
with the robot's spec (frames, lidar limits, slam_toolbox's map -> odom period), or with stock
values when no spec is given.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import numpy.typing as npt

from mapkeeper.bags import _cdr
from mapkeeper.bags.motion import MotionWindow, PhantomDetector, PluggedMotion
from mapkeeper.bags.reader import BagReader
from mapkeeper.errors import BagError

if TYPE_CHECKING:
    from mapkeeper.printer import Progress
    from mapkeeper.schema import RobotSpec

__all__ = [
    "BagReport",
    "Check",
    "CheckSettings",
    "check_bag",
    "transform_publish_period",
]

Status = Literal["ok", "warn", "fail", "skip"]

STOCK_TRANSFORM_PUBLISH_PERIOD = 0.02  # slam_toolbox 2.6.10 stock value (50 Hz)
RATE_TOLERANCE = 0.2  # a link's rate may be off its expected rate by this share
LIMIT_TOLERANCE_M = 0.01  # header range limits vs the spec (float32 rounding is far below)
BEYOND_WARN_SHARE = 0.01  # share of readings beyond the header's range_max worth a warning

LASER_SCAN = "sensor_msgs/msg/LaserScan"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TYPES = {TF_MESSAGE, "tf/msg/tfMessage"}  # the second: ROS 1 bags recorded before tf2
STRING = "std_msgs/msg/String"
BATTERY = "sensor_msgs/msg/BatteryState"
PLUGGED_BATTERY_STATUS = {1, 4}  # POWER_SUPPLY_STATUS_CHARGING, POWER_SUPPLY_STATUS_FULL


def transform_publish_period(spec: RobotSpec | None) -> float:
    """slam_toolbox's transform_publish_period for this robot (s): its override, else the stock 0.02.

    The one place that knows where the value comes from, so it can later read the spec's
    resolved parameter set instead.
    """
    if spec is not None:
        override = spec.slam.overrides.get("transform_publish_period")
        if override is not None and isinstance(override.value, (int, float)) and not isinstance(override.value, bool):
            return float(override.value)
    return STOCK_TRANSFORM_PUBLISH_PERIOD


@dataclass(frozen=True)
class CheckSettings:
    """What the checks compare against: the spec's values, or the stock defaults without a spec."""

    map_frame: str = "map"
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    scan_topic: str | None = None  # None: the bag's only LaserScan topic (or /scan)
    lidar_limits: tuple[float, float] | None = None
    driver_topic: str = "/rosorin_board_driver/state"
    map_odom_hz: float | None = 1.0 / STOCK_TRANSFORM_PUBLISH_PERIOD
    spec: str | None = None

    @classmethod
    def from_spec(cls, spec: RobotSpec | None, name: str | None = None) -> CheckSettings:
        """Settings for ``spec`` (stock defaults and frames map/odom/base_link when None)."""
        if spec is None:
            return cls()
        period = transform_publish_period(spec)
        return cls(
            map_frame=spec.frames.map,
            odom_frame=spec.frames.odom,
            base_frame=spec.frames.base,
            scan_topic=spec.lidar.scan_topic,
            lidar_limits=(spec.lidar.range_min, spec.lidar.range_max),
            driver_topic=spec.topics.driver_state,
            map_odom_hz=1.0 / period if period > 0 else None,
            spec=name,
        )


@dataclass(frozen=True)
class Check:
    """The outcome of one check: ok, warn (worth knowing, not a failure), fail, or skip (nothing to check)."""

    name: str
    status: Status
    detail: str


@dataclass(frozen=True)
class TopicSummary:
    """One topic: type, messages, rate over its own span."""

    topic: str
    msgtype: str
    count: int
    rate_hz: float | None
    known_type: bool


@dataclass(frozen=True)
class LinkSummary:
    """One TF link (parent -> child) as recorded."""

    parent: str
    child: str
    static: bool
    count: int
    rate_hz: float | None
    max_gap_s: float | None


@dataclass(frozen=True)
class ScanSummary:
    """One LaserScan topic: frames, header limits, and where its readings fall."""

    topic: str
    count: int
    frames: list[str]
    header_limits: list[tuple[float, float]]
    readings: int
    nonfinite_share: float
    below_min_share: float
    beyond_max_share: float
    beyond_max_of_finite_share: float


@dataclass(frozen=True)
class Window:
    """A reported time window: seconds from the bag start and bag time (ns)."""

    start_s: float
    end_s: float
    start_ns: int
    end_ns: int
    claimed_m: float
    claimed_rad: float


@dataclass
class BagReport:
    """Everything `bag check` found; ``checks`` decide the exit code."""

    bag: str
    storage: str
    compression: str
    ros: int
    size_bytes: int
    messages: int
    start_ns: int
    duration_s: float
    settings: CheckSettings
    topics: list[TopicSummary] = field(default_factory=list)
    tf_links: list[LinkSummary] = field(default_factory=list)
    tf_chain: list[str] = field(default_factory=list)
    scans: list[ScanSummary] = field(default_factory=list)
    motion_source: str = ""
    phantom_windows: list[Window] = field(default_factory=list)
    phantom_comparisons: dict[str, int] = field(default_factory=dict)
    plugged_source: str = ""
    plugged_windows: list[Window] = field(default_factory=list)
    checks: list[Check] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """No check failed."""
        return all(c.status != "fail" for c in self.checks)

    def to_json(self) -> dict[str, Any]:
        """The report as one JSON-ready document."""
        doc = asdict(self)
        doc["ok"] = self.ok
        return doc


class _Link:
    __slots__ = ("count", "first", "last", "max_gap", "pose", "static")

    def __init__(self, static: bool) -> None:
        self.static = static
        self.count = 0
        self.first = 0
        self.last = 0
        self.max_gap = 0
        self.pose = (0.0, 0.0, 0.0)


class _ScanTopic:
    """Counts of one scan topic; range statistics are computed in blocks of scans (vectorised)."""

    BLOCK = 256

    def __init__(self) -> None:
        self.count = 0
        self.frames: Counter[str] = Counter()
        self.limits: Counter[tuple[float, float]] = Counter()
        self.readings = 0
        self.nonfinite = 0
        self.below = 0
        self.beyond = 0
        self._buf: npt.NDArray[np.float32] = np.empty((0, 0), dtype=np.float32)
        self._lim: npt.NDArray[np.float32] = np.empty((self.BLOCK, 2), dtype=np.float32)
        self._fill = 0

    def add(self, view: _cdr.ScanView) -> None:
        self.count += 1
        self.frames[view.frame_id] += 1
        self.limits[(view.range_min, view.range_max)] += 1
        n = view.ranges.shape[0]
        if n != self._buf.shape[1]:
            self.flush()
            self._buf = np.empty((self.BLOCK, n), dtype=np.float32)
        self._buf[self._fill] = view.ranges
        self._lim[self._fill] = (view.range_min, view.range_max)
        self._fill += 1
        if self._fill == self.BLOCK:
            self.flush()

    def flush(self) -> None:
        if not self._fill:
            return
        r = self._buf[: self._fill]
        lo = self._lim[: self._fill, 0:1]
        hi = self._lim[: self._fill, 1:2]
        finite = np.isfinite(r)
        self.readings += r.size
        self.nonfinite += r.size - int(np.count_nonzero(finite))
        with np.errstate(invalid="ignore"):
            self.below += int(np.count_nonzero(finite & (r < lo)))
            self.beyond += int(np.count_nonzero(finite & (r > hi)))
        self._fill = 0

    def summary(self, topic: str) -> ScanSummary:
        self.flush()
        total = max(self.readings, 1)
        finite = max(self.readings - self.nonfinite, 1)
        return ScanSummary(
            topic=topic,
            count=self.count,
            frames=sorted(self.frames),
            header_limits=sorted((round(a, 4), round(b, 4)) for a, b in self.limits),
            readings=self.readings,
            nonfinite_share=self.nonfinite / total,
            below_min_share=self.below / total,
            beyond_max_share=self.beyond / total,
            beyond_max_of_finite_share=self.beyond / finite,
        )


def _rate(count: int, first: int, last: int) -> float | None:
    return (count - 1) / ((last - first) / 1e9) if count > 1 and last > first else None


def _pose_in_root(
    frame: str, parents: dict[str, tuple[str, tuple[float, float, float]]]
) -> tuple[str, tuple[float, float, float]]:
    """Walk static links up from ``frame``; return the root frame and ``frame``'s pose in it."""
    x, y, yaw = 0.0, 0.0, 0.0
    seen = {frame}
    while frame in parents:
        parent, (px, py, pyaw) = parents[frame]
        c, s = math.cos(pyaw), math.sin(pyaw)
        x, y, yaw = px + c * x - s * y, py + s * x + c * y, pyaw + yaw
        frame = parent
        if frame in seen:
            break
        seen.add(frame)
    return frame, (x, y, yaw)


def _mount(
    base: str, sensor: str, parents: dict[str, tuple[str, tuple[float, float, float]]]
) -> tuple[float, float, float] | None:
    """The sensor frame's pose in the base frame from static links, or None when they are not connected."""
    root_b, pb = _pose_in_root(base, parents)
    root_s, ps = _pose_in_root(sensor, parents)
    if root_b != root_s:
        return None
    c, s = math.cos(pb[2]), math.sin(pb[2])
    dx, dy = ps[0] - pb[0], ps[1] - pb[1]
    return c * dx + s * dy, -s * dx + c * dy, ps[2] - pb[2]


class _Pass:
    """The single streaming pass: decodes what the checks need and feeds the collectors."""

    def __init__(self, bag: BagReader, settings: CheckSettings) -> None:
        self.bag = bag
        self.ros2 = bag.ros2
        self.s = settings
        self.topic_stats: dict[str, list[int]] = {}
        self.links: dict[tuple[str, str], _Link] = {}
        self.static_parents: dict[str, tuple[str, tuple[float, float, float]]] = {}
        self.scans: dict[str, _ScanTopic] = {}
        self.odom_frames: Counter[tuple[str, str]] = Counter()
        self.phantom = PhantomDetector()
        self.plugged = PluggedMotion()
        self.bad_state = 0
        types = {t.topic: t.msgtype for t in bag.topics()}
        self.types = types
        scan_topics = sorted(t for t, m in types.items() if m == LASER_SCAN)
        wanted = settings.scan_topic or "/scan"
        self.motion_scan = wanted if wanted in scan_topics else (scan_topics[0] if len(scan_topics) == 1 else None)
        odoms = sorted(t for t, m in types.items() if m == ODOMETRY)
        self.odom_topic = "/odom" if "/odom" in odoms else (odoms[0] if odoms else None)
        self.tf_motion_child: str | None = None
        self.odom_child: str | None = None
        self.scan_frame: str | None = None
        self.handlers: dict[str, Callable[[int, bytes], None]] = {}
        for topic, msgtype in types.items():
            if msgtype == LASER_SCAN:
                self.scans[topic] = _ScanTopic()
                self.handlers[topic] = self._scan_handler(topic)
            elif msgtype == ODOMETRY:
                self.handlers[topic] = self._odom_handler(topic)
            elif msgtype in TF_TYPES and topic.rsplit("/", 1)[-1] in ("tf", "tf_static"):
                # /tf, /tf_static, and namespaced ones (/robot1/tf) as multi-robot setups remap them
                self.handlers[topic] = self._tf_handler(topic.endswith("tf_static"), msgtype)
            elif msgtype == STRING and topic == settings.driver_topic:
                self.handlers[topic] = self._driver_handler(topic)
            elif msgtype == BATTERY:
                self.handlers[topic] = self._battery_handler(topic)
        # topics the checks read by name: an unknown type there is bad input, not "nothing recorded"
        named = {wanted, "/tf", "/tf_static", "/odom", settings.driver_topic, *self.handlers}
        known = {t.topic: t.known for t in bag.topics()}
        unknown = sorted(f"{t} ({types[t]})" for t in named if t in types and not known[t])
        if unknown:
            raise BagError(
                "message types unknown to this bag's definitions and to the Humble typestore: " + ", ".join(unknown),
                path=bag.path,
            )

    # decoders: CDR fast path, rosbags for ROS 1 or anything unusual
    def _scan(self, raw: bytes) -> _cdr.ScanView:
        view = _cdr.read_scan(raw) if self.ros2 else None
        if view is not None:
            return view
        m = self.bag.deserialize(raw, LASER_SCAN)
        return _cdr.ScanView(
            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
            m.header.frame_id,
            m.angle_min,
            m.angle_max,
            m.angle_increment,
            m.range_min,
            m.range_max,
            np.asarray(m.ranges, dtype=np.float32),
        )

    def _odom(self, raw: bytes) -> _cdr.Pose2D:
        pose = _cdr.read_odometry(raw) if self.ros2 else None
        if pose is not None:
            return pose
        m = self.bag.deserialize(raw, ODOMETRY)
        p, q = m.pose.pose.position, m.pose.pose.orientation
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        return _cdr.Pose2D(stamp, m.header.frame_id, m.child_frame_id, p.x, p.y, _cdr.yaw_of(q.x, q.y, q.z, q.w))

    def _tf(self, raw: bytes, msgtype: str) -> list[_cdr.TfEdge]:
        edges = _cdr.read_tf(raw) if self.ros2 and msgtype == TF_MESSAGE else None
        if edges is not None:
            return edges
        out = []
        for t in self.bag.deserialize(raw, msgtype).transforms:
            tr, q = t.transform.translation, t.transform.rotation
            stamp = t.header.stamp.sec * 1_000_000_000 + t.header.stamp.nanosec
            yaw = _cdr.yaw_of(q.x, q.y, q.z, q.w)
            out.append(_cdr.TfEdge(stamp, t.header.frame_id, t.child_frame_id, tr.x, tr.y, yaw))
        return out

    def _moved_to(self, ns: int, x: float, y: float, yaw: float) -> None:
        self.phantom.on_odom(x, y, yaw)
        self.plugged.on_odom(ns, x, y, yaw)

    def _scan_handler(self, topic: str) -> Callable[[int, bytes], None]:
        stats = self.scans[topic]
        is_motion = topic == self.motion_scan

        def handle(ns: int, raw: bytes) -> None:
            view = self._scan(raw)
            stats.add(view)
            if is_motion:
                if view.frame_id != self.scan_frame:
                    self.scan_frame = view.frame_id
                    self._update_mount()
                self.phantom.on_scan(
                    ns,
                    view.ranges,
                    angle_min=view.angle_min,
                    angle_increment=view.angle_increment,
                    range_min=view.range_min,
                    range_max=view.range_max,
                )

        return handle

    def _odom_handler(self, topic: str) -> Callable[[int, bytes], None]:
        is_motion = topic == self.odom_topic

        def handle(ns: int, raw: bytes) -> None:
            pose = self._odom(raw)
            self.odom_frames[(pose.frame_id, pose.child_frame_id)] += 1
            if is_motion:
                if pose.child_frame_id != self.odom_child:
                    self.odom_child = pose.child_frame_id
                    self._update_mount()
                self._moved_to(ns, pose.x, pose.y, pose.yaw)

        return handle

    def _tf_handler(self, static: bool, msgtype: str) -> Callable[[int, bytes], None]:
        links = self.links
        odom = self.s.odom_frame

        def handle(ns: int, raw: bytes) -> None:
            for e in self._tf(raw, msgtype):
                key = (e.parent, e.child)
                link = links.get(key)
                if link is None:
                    link = links[key] = _Link(static)
                    link.first = ns
                elif ns - link.last > link.max_gap:
                    link.max_gap = ns - link.last
                link.count += 1
                link.last = ns
                if static:
                    self.static_parents[e.child] = (e.parent, (e.x, e.y, e.yaw))
                    self._update_mount()
                elif self.odom_topic is None and e.parent == odom:
                    if self.tf_motion_child is None and (e.child == self.s.base_frame or "footprint" in e.child):
                        self.tf_motion_child = e.child
                        self.odom_child = e.child
                        self._update_mount()
                    if e.child == self.tf_motion_child:
                        self._moved_to(ns, e.x, e.y, e.yaw)

        return handle

    def _driver_handler(self, topic: str) -> Callable[[int, bytes], None]:
        def handle(ns: int, raw: bytes) -> None:
            data = self.bag.deserialize(raw, STRING).data
            try:
                state = json.loads(data)
            except ValueError:
                self.bad_state += 1
                return
            if isinstance(state, dict) and isinstance(state.get("plugged"), bool):
                self.plugged.on_state(topic, state["plugged"])
            else:
                self.bad_state += 1

        return handle

    def _battery_handler(self, topic: str) -> Callable[[int, bytes], None]:
        def handle(ns: int, raw: bytes) -> None:
            status = int(self.bag.deserialize(raw, BATTERY).power_supply_status)
            self.plugged.on_state(topic, status in PLUGGED_BATTERY_STATUS)

        return handle

    def _update_mount(self) -> None:
        if self.scan_frame is None or self.odom_child is None:
            return
        mount = _mount(self.odom_child, self.scan_frame, self.static_parents)
        self.phantom.lidar_mount = mount if mount is not None else (0.0, 0.0, 0.0)

    def run(self, progress: Progress | None) -> None:
        stats = self.topic_stats
        handlers = self.handlers
        pending = 0
        for topic, _msgtype, ns, raw in self.bag.messages():
            st = stats.get(topic)
            if st is None:
                stats[topic] = [1, ns, ns]
            else:
                st[0] += 1
                st[2] = ns
            h = handlers.get(topic)
            if h is not None:
                h(ns, raw)
            pending += 1
            if pending == 4096 and progress is not None:
                progress.advance(pending)
                pending = 0
        if progress is not None and pending:
            progress.advance(pending)


def _window(w: MotionWindow, start_ns: int) -> Window:
    return Window(
        round((w.start_ns - start_ns) / 1e9, 3),
        round((w.end_ns - start_ns) / 1e9, 3),
        w.start_ns,
        w.end_ns,
        round(w.claimed_m, 3),
        round(w.claimed_rad, 3),
    )


def _fmt_window(w: Window) -> str:
    return f"{w.start_s:.1f}-{w.end_s:.1f} s ({w.claimed_m:.2f} m, {w.claimed_rad:.2f} rad claimed)"


def check_bag(
    path: Path,
    settings: CheckSettings,
    progress: Callable[[int], AbstractContextManager[Progress]] | None = None,
) -> BagReport:
    """Read the bag at ``path`` once and run every check.

    ``progress(total_messages)`` opens a progress context (e.g. :func:`mapkeeper.printer.progress`).
    """
    with BagReader(path) as bag:
        p = _Pass(bag, settings)
        report = BagReport(
            bag=str(path),
            storage=bag.storage,
            compression=bag.compression,
            ros=2 if bag.ros2 else 1,
            size_bytes=bag.size_bytes(),
            messages=bag.message_count,
            start_ns=bag.start_ns,
            duration_s=round((bag.end_ns - bag.start_ns) / 1e9, 3),
            settings=settings,
        )
        known = {t.topic: t.known for t in bag.topics()}
        if progress is None:
            p.run(None)
        else:
            with progress(bag.message_count) as bar:
                p.run(bar)
    for topic in sorted(p.types):
        st = p.topic_stats.get(topic, [0, 0, 0])
        report.topics.append(TopicSummary(topic, p.types[topic], st[0], _rate(*st), known[topic]))
    _report_tf(report, p, settings)
    _report_scans(report, p, settings)
    _report_frames(report, p, settings)
    _report_motion(report, p)
    return report


def _report_tf(report: BagReport, p: _Pass, s: CheckSettings) -> None:
    for (parent, child), link in sorted(p.links.items()):
        report.tf_links.append(
            LinkSummary(
                parent,
                child,
                link.static,
                link.count,
                None if link.static else _rate(link.count, link.first, link.last),
                round(link.max_gap / 1e9, 3) if link.count > 1 else None,
            )
        )
    parent_of: dict[str, tuple[str, _Link]] = {}
    for (parent, child), link in p.links.items():
        parent_of.setdefault(child, (parent, link))
    # odom -> ... -> base
    chain = [s.base_frame]
    hops: list[tuple[str, str, _Link]] = []
    while chain[-1] != s.odom_frame and chain[-1] in parent_of and len(chain) < 32:
        parent, link = parent_of[chain[-1]]
        hops.append((parent, chain[-1], link))
        chain.append(parent)
    if not p.links and not p.odom_frames and not p.scans:
        report.checks.append(Check("tf odom -> base", "skip", "no TF, odometry or scans recorded: not a drive"))
        report.tf_chain = []
        return
    if chain[-1] == s.odom_frame:
        rates = ", ".join(
            f"{a} -> {b} " + ("static" if lk.static else f"{_rate(lk.count, lk.first, lk.last) or 0:.1f} Hz")
            for a, b, lk in reversed(hops)
        )
        report.checks.append(Check("tf odom -> base", "ok", rates))
    else:
        what = f"{s.base_frame} has no parent in TF" if len(chain) == 1 else f"{' -> '.join(reversed(chain))} stops"
        report.checks.append(Check("tf odom -> base", "fail", f"no TF path {s.odom_frame} -> {s.base_frame}: {what}"))
    report.tf_chain = list(reversed(chain))
    # map -> odom
    odom_parent = parent_of.get(s.odom_frame)
    if odom_parent is None:
        report.checks.append(
            Check("tf map -> odom", "warn", f"no {s.map_frame} -> {s.odom_frame} recorded (slam_toolbox not running?)")
        )
        return
    report.tf_chain.insert(0, odom_parent[0])
    parent, link = odom_parent
    if parent != s.map_frame:
        report.checks.append(
            Check("tf map -> odom", "fail", f"{s.odom_frame}'s parent is {parent!r}, the spec says {s.map_frame!r}")
        )
        return
    rate = None if link.static else _rate(link.count, link.first, link.last)
    expected = s.map_odom_hz
    if expected is None:
        report.checks.append(Check("tf map -> odom", "ok", f"{rate or 0:.1f} Hz (transform_publish_period 0: no rate)"))
    elif rate is None:
        report.checks.append(Check("tf map -> odom", "fail", f"map -> odom recorded {link.count} time(s), no rate"))
    elif abs(rate - expected) > RATE_TOLERANCE * expected:
        report.checks.append(
            Check(
                "tf map -> odom",
                "fail",
                f"{rate:.1f} Hz, expected {expected:.1f} Hz (1 / transform_publish_period {1 / expected:g} s)",
            )
        )
    else:
        report.checks.append(Check("tf map -> odom", "ok", f"{rate:.1f} Hz (expected {expected:.1f} Hz)"))


def _report_scans(report: BagReport, p: _Pass, s: CheckSettings) -> None:
    for topic in sorted(p.scans):
        report.scans.append(p.scans[topic].summary(topic))
    if not report.scans:
        status: Status = "fail" if s.scan_topic else "skip"
        report.checks.append(Check("scan", status, "no LaserScan recorded"))
        return
    if s.scan_topic and s.scan_topic not in p.scans:
        report.checks.append(Check("scan", "fail", f"{s.scan_topic} not recorded (LaserScan on {', '.join(p.scans)})"))
    scan = next((x for x in report.scans if x.topic == p.motion_scan), report.scans[0])
    if s.lidar_limits is None:
        report.checks.append(Check("scan header limits", "skip", "no spec: nothing to compare the header limits with"))
    else:
        lo, hi = s.lidar_limits
        bad = [
            (a, b) for a, b in scan.header_limits if abs(a - lo) > LIMIT_TOLERANCE_M or abs(b - hi) > LIMIT_TOLERANCE_M
        ]
        limits = ", ".join(f"{a:g}..{b:g}" for a, b in scan.header_limits)
        if bad:
            report.checks.append(
                Check(
                    "scan header limits", "fail", f"{scan.topic} header range {limits} m, spec lidar {lo:g}..{hi:g} m"
                )
            )
        else:
            report.checks.append(Check("scan header limits", "ok", f"{scan.topic} {limits} m = spec lidar"))
    beyond = scan.beyond_max_of_finite_share
    text = (
        f"{scan.topic}: {beyond:.1%} of finite readings beyond the header's range_max, "
        f"{scan.below_min_share:.1%} below range_min, {scan.nonfinite_share:.1%} inf/nan"
    )
    report.checks.append(Check("scan readings", "warn" if beyond > BEYOND_WARN_SHARE else "ok", text))


def _report_frames(report: BagReport, p: _Pass, s: CheckSettings) -> None:
    frames_in_tf = {f for key in p.links for f in key}
    problems: list[str] = []
    for scan in report.scans:
        for frame in scan.frames:
            if frame not in frames_in_tf:
                problems.append(f"{scan.topic} frame {frame!r} is not in TF")
            elif _mount(s.base_frame, frame, p.static_parents) is None and not _linked(frame, s.base_frame, p):
                problems.append(f"{scan.topic} frame {frame!r} is not linked to {s.base_frame!r}")
    for (frame, child), n in sorted(p.odom_frames.items()):
        if frame != s.odom_frame or child != s.base_frame:
            problems.append(f"odometry frames {frame} -> {child} ({n} messages), spec {s.odom_frame} -> {s.base_frame}")
    for name in (s.odom_frame, s.base_frame):
        if frames_in_tf and name not in frames_in_tf:
            problems.append(f"spec frame {name!r} is not in TF")
    if problems:
        report.checks.append(Check("frames", "fail", "; ".join(problems)))
    elif not frames_in_tf and not p.odom_frames:
        report.checks.append(Check("frames", "skip", "no TF and no odometry recorded"))
    else:
        report.checks.append(Check("frames", "ok", f"scan, odometry and TF frames match {s.odom_frame}/{s.base_frame}"))


def _linked(a: str, b: str, p: _Pass) -> bool:
    """Whether frames ``a`` and ``b`` share a root in the recorded TF tree (static and dynamic links)."""
    parent_of = {child: parent for (parent, child) in p.links}

    def root(f: str) -> str:
        seen = {f}
        while f in parent_of and parent_of[f] not in seen:
            f = parent_of[f]
            seen.add(f)
        return f

    return root(a) == root(b)


def _report_motion(report: BagReport, p: _Pass) -> None:
    start = report.start_ns
    source = p.odom_topic or (f"tf {p.s.odom_frame} -> {p.tf_motion_child}" if p.tf_motion_child else "")
    report.motion_source = source
    comps = p.phantom.verdicts
    report.phantom_comparisons = dict(comps)
    if not source or p.motion_scan is None:
        missing = "odometry" if not source else "a scan"
        report.checks.append(Check("phantom motion", "skip", f"no {missing} recorded"))
    else:
        report.phantom_windows = [_window(w, start) for w in p.phantom.windows()]
        if report.phantom_windows:
            text = "; ".join(_fmt_window(w) for w in report.phantom_windows)
            report.checks.append(Check("phantom motion", "fail", f"{source} moves, {p.motion_scan} does not: {text}"))
        else:
            n = sum(comps.values())
            report.checks.append(
                Check("phantom motion", "ok", f"{n} scan comparisons ({comps['undecided']} undecided), none phantom")
            )
    report.plugged_windows = [_window(w, start) for w in p.plugged.finish()]
    sources = sorted(p.plugged.sources)
    report.plugged_source = ", ".join(sources)
    if not p.plugged.seen_state:
        report.checks.append(Check("motion while plugged in", "skip", "no plugged-in state recorded"))
    elif not source:
        report.checks.append(Check("motion while plugged in", "skip", "no odometry recorded"))
    elif report.plugged_windows:
        text = "; ".join(_fmt_window(w) for w in report.plugged_windows)
        report.checks.append(Check("motion while plugged in", "fail", f"{source} moves while plugged in: {text}"))
    else:
        report.checks.append(Check("motion while plugged in", "ok", f"none ({report.plugged_source})"))
    if p.bad_state:
        report.checks.append(
            Check(
                "driver state", "warn", f"{p.bad_state} message(s) on {p.s.driver_topic} without a JSON 'plugged' bool"
            )
        )
