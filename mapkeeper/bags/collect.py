"""The single streaming pass of `bag check`: decode what the checks need, keep a few numbers.

Per topic a count and its first and last bag time; per TF link its count and largest gap; per
scan topic block-wise range statistics (vectorised over blocks of scans); the static links; the
latest odometry pose inside the motion detectors, which keep one reference scan. Memory does not
grow with the bag beyond a few numbers per link and topic.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mapkeeper.bags import _cdr
from mapkeeper.bags.decode import BATTERY, LASER_SCAN, ODOMETRY, STRING, TF_TYPES, Decoders
from mapkeeper.bags.motion import PhantomDetector, PluggedMotion
from mapkeeper.bags.reader import BagReader
from mapkeeper.bags.report import ScanSummary
from mapkeeper.bags.settings import CheckSettings
from mapkeeper.bags.tftree import StaticParent, sensor_mount
from mapkeeper.errors import BagError

if TYPE_CHECKING:
    from mapkeeper.printer import Progress

__all__ = ["LinkStats", "Recording", "ScanStats", "TopicStats", "rate_hz"]

PLUGGED_BATTERY_STATUS = {1, 4}  # POWER_SUPPLY_STATUS_CHARGING, POWER_SUPPLY_STATUS_FULL
PROGRESS_EVERY = 4096  # messages between progress updates

Handler = Callable[[int, bytes], None]


def rate_hz(count: int, first_ns: int, last_ns: int) -> float | None:
    """Messages per second over a span, None with fewer than two messages or no span."""
    return (count - 1) / ((last_ns - first_ns) / 1e9) if count > 1 and last_ns > first_ns else None


@dataclass(slots=True)
class TopicStats:
    """One topic's message count and the bag times of its first and last message."""

    count: int
    first_ns: int
    last_ns: int

    @property
    def rate_hz(self) -> float | None:
        """Messages per second over the topic's own span."""
        return rate_hz(self.count, self.first_ns, self.last_ns)


@dataclass(slots=True)
class LinkStats:
    """One TF link (parent -> child): how often and how regularly it was recorded."""

    static: bool
    count: int = 0
    first_ns: int = 0
    last_ns: int = 0
    max_gap_ns: int = 0

    @property
    def rate_hz(self) -> float | None:
        """Transforms per second over the link's own span."""
        return rate_hz(self.count, self.first_ns, self.last_ns)

    def seen(self, ns: int) -> None:
        """Count one transform of this link at bag time ``ns``."""
        if self.count == 0:
            self.first_ns = ns
        elif ns - self.last_ns > self.max_gap_ns:
            self.max_gap_ns = ns - self.last_ns
        self.count += 1
        self.last_ns = ns


class ScanStats:
    """Counts of one scan topic; range statistics are computed in blocks of scans (vectorised).

    A block holds up to ``BLOCK`` scans and never more than ``BLOCK_BYTES`` of ranges, so a lidar
    with many beams gets shorter blocks instead of a larger buffer.
    """

    BLOCK = 256
    BLOCK_BYTES = 8 << 20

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
        self._rows = 0  # scans per block for the current beam count

    def add(self, view: _cdr.ScanView) -> None:
        """Count one scan; its ranges join the current block."""
        self.count += 1
        self.frames[view.frame_id] += 1
        self.limits[(view.range_min, view.range_max)] += 1
        n = view.ranges.shape[0]
        if n != self._buf.shape[1] or not self._rows:
            self.flush()
            self._rows = max(1, min(self.BLOCK, self.BLOCK_BYTES // (4 * max(n, 1))))
            self._buf = np.empty((self._rows, n), dtype=np.float32)
        self._buf[self._fill] = view.ranges
        self._lim[self._fill] = (view.range_min, view.range_max)
        self._fill += 1
        if self._fill == self._rows:
            self.flush()

    def flush(self) -> None:
        """Fold the current block into the counts."""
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
        """The topic's frames, header limits and reading shares."""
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


def _usable_geometry(view: _cdr.ScanView) -> bool:
    """Whether a scan's angles and limits can place its beams (finite, a step between 0 and one turn)."""
    step = abs(view.angle_increment)
    return (
        math.isfinite(view.angle_min)
        and abs(view.angle_min) <= 4 * math.pi
        and 0.0 < step <= 2 * math.pi
        and math.isfinite(view.range_min)
        and math.isfinite(view.range_max)
    )


class Recording:
    """What the pass over one bag collected; :meth:`run` reads the bag once.

    The motion detectors compare odometry (``odom_topic``, else the TF link odom -> the base
    frame) with the scans of ``motion_scan``; the lidar's mount on the base comes from /tf_static.
    """

    def __init__(self, bag: BagReader, settings: CheckSettings) -> None:
        self.bag = bag
        self.settings = settings
        self.decode = Decoders(bag)
        infos = bag.topics()
        self.types = {t.topic: t.msgtype for t in infos}
        self.known = {t.topic: t.known for t in infos}
        self.topics: dict[str, TopicStats] = {}
        self.links: dict[tuple[str, str], LinkStats] = {}
        self.static_parents: dict[str, StaticParent] = {}
        self.scans: dict[str, ScanStats] = {}
        self.odom_frames: Counter[tuple[str, str]] = Counter()
        self.phantom = PhantomDetector()
        self.plugged = PluggedMotion()
        self.bad_state = 0
        self.unusable: Counter[str] = Counter()  # messages the motion checks cannot use, by kind
        scan_topics = sorted(t for t, m in self.types.items() if m == LASER_SCAN)
        wanted = settings.motion_scan_topic
        self.motion_scan = wanted if wanted in scan_topics else (scan_topics[0] if len(scan_topics) == 1 else None)
        odoms = sorted(t for t, m in self.types.items() if m == ODOMETRY)
        self.odom_topic = "/odom" if "/odom" in odoms else (odoms[0] if odoms else None)
        self.tf_motion_child: str | None = None
        self.odom_child: str | None = None
        self.scan_frame: str | None = None
        self.handlers = self._handlers()
        # topics the checks read by name: an unknown type there is bad input, not "nothing recorded"
        named = {wanted, "/tf", "/tf_static", "/odom", settings.driver_topic, *self.handlers}
        problems = {t.topic: t.problem for t in infos}
        unknown = sorted(
            f"{t} ({self.types[t]}{': ' + problems[t] if problems[t] else ''})"
            for t in named
            if t in self.types and not self.known[t]
        )
        if unknown:
            raise BagError(
                "message types unknown to this bag's definitions and to the Humble typestore: " + ", ".join(unknown),
                path=bag.path,
            )

    def _handlers(self) -> dict[str, Handler]:
        handlers: dict[str, Handler] = {}
        for topic, msgtype in self.types.items():
            if msgtype == LASER_SCAN:
                self.scans[topic] = ScanStats()
                handlers[topic] = self._scan_handler(topic)
            elif msgtype == ODOMETRY:
                handlers[topic] = self._odom_handler(topic)
            elif msgtype in TF_TYPES and topic.rsplit("/", 1)[-1] in ("tf", "tf_static"):
                # /tf, /tf_static, and namespaced ones (/robot1/tf) as multi-robot setups remap them
                handlers[topic] = self._tf_handler(topic.endswith("tf_static"), msgtype)
            elif msgtype == STRING and topic == self.settings.driver_topic:
                handlers[topic] = self._driver_handler(topic)
            elif msgtype == BATTERY:
                handlers[topic] = self._battery_handler(topic)
        return handlers

    @property
    def motion_source(self) -> str:
        """Where odometry's claims come from: the odometry topic, the odom TF link, or '' (none)."""
        if self.odom_topic:
            return self.odom_topic
        return f"tf {self.settings.odom_frame} -> {self.tf_motion_child}" if self.tf_motion_child else ""

    def _moved_to(self, ns: int, x: float, y: float, yaw: float) -> None:
        self.phantom.on_odom(x, y, yaw)
        self.plugged.on_odom(ns, x, y, yaw)

    def _scan_handler(self, topic: str) -> Handler:
        stats = self.scans[topic]
        is_motion = topic == self.motion_scan
        decode = self.decode.scan

        def handle(ns: int, raw: bytes) -> None:
            view = decode(raw)
            stats.add(view)
            if not _usable_geometry(view):
                self.unusable["scan(s)"] += 1
            elif is_motion:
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

    def _odom_handler(self, topic: str) -> Handler:
        is_motion = topic == self.odom_topic
        decode = self.decode.odometry

        def handle(ns: int, raw: bytes) -> None:
            pose = decode(raw)
            self.odom_frames[(pose.frame_id, pose.child_frame_id)] += 1
            if not pose.usable:
                self.unusable["odometry pose(s)"] += 1
            elif is_motion:
                if pose.child_frame_id != self.odom_child:
                    self.odom_child = pose.child_frame_id
                    self._update_mount()
                self._moved_to(ns, pose.x, pose.y, pose.yaw)

        return handle

    def _tf_handler(self, static: bool, msgtype: str) -> Handler:
        links = self.links
        odom, base = self.settings.odom_frame, self.settings.base_frame
        decode = self.decode.tf

        def handle(ns: int, raw: bytes) -> None:
            for e in decode(raw, msgtype):
                if not e.usable or e.parent == e.child or not e.parent or not e.child:
                    # tf2 ignores these (NaN, denormalized quaternion, self transform, empty frame):
                    # they never become a link (geometry2 tf2/src/buffer_core.cpp lines 209-262)
                    self.unusable["transform(s)"] += 1
                    continue
                key = (e.parent, e.child)
                link = links.get(key)
                if link is None:
                    link = links[key] = LinkStats(static)
                link.seen(ns)
                if static:
                    self.static_parents[e.child] = StaticParent(e.parent, (e.x, e.y, e.yaw))
                    self._update_mount()
                elif self.odom_topic is None and e.parent == odom:
                    if self.tf_motion_child is None and (e.child == base or "footprint" in e.child):
                        self.tf_motion_child = e.child
                        self.odom_child = e.child
                        self._update_mount()
                    if e.child == self.tf_motion_child:
                        self._moved_to(ns, e.x, e.y, e.yaw)

        return handle

    def _driver_handler(self, topic: str) -> Handler:
        def handle(ns: int, raw: bytes) -> None:
            try:
                state = json.loads(self.decode.string(raw))
            except (ValueError, RecursionError):  # not JSON, or nested deeper than the parser goes
                self.bad_state += 1
                return
            if isinstance(state, dict) and isinstance(state.get("plugged"), bool):
                self.plugged.on_state(topic, state["plugged"])
            else:
                self.bad_state += 1

        return handle

    def _battery_handler(self, topic: str) -> Handler:
        def handle(ns: int, raw: bytes) -> None:
            self.plugged.on_state(topic, self.decode.battery_status(raw) in PLUGGED_BATTERY_STATUS)

        return handle

    def _update_mount(self) -> None:
        if self.scan_frame is None or self.odom_child is None:
            return
        mount = sensor_mount(self.odom_child, self.scan_frame, self.static_parents)
        self.phantom.lidar_mount = mount if mount is not None else (0.0, 0.0, 0.0)

    def run(self, progress: Progress | None) -> None:
        """Stream every message of the bag once through the handlers."""
        topics = self.topics
        handlers = self.handlers
        pending = 0
        for topic, _msgtype, ns, raw in self.bag.messages():
            stats = topics.get(topic)
            if stats is None:
                topics[topic] = TopicStats(1, ns, ns)
            else:
                stats.count += 1
                stats.last_ns = ns
            h = handlers.get(topic)
            if h is not None:
                try:
                    h(ns, raw)
                except BagError as exc:  # name the message: topic, its number, time from the bag start
                    n = topics[topic].count
                    at = (ns - self.bag.start_ns) / 1e9
                    raise BagError(f"{topic} message {n} at {at:.3f} s: {exc.message}", path=exc.path) from None
            pending += 1
            if pending == PROGRESS_EVERY and progress is not None:
                progress.advance(pending)
                pending = 0
        if progress is not None and pending:
            progress.advance(pending)
