"""`mapkeeper bag check`: one streaming pass over a recorded drive, then the checks.

:mod:`.collect` reads the bag once; the summaries of the report are made from what it kept; then
every check of :data:`CHECKS` (one list, in report order) looks at that evidence and gives its
verdict, or none when it does not apply. The checks compare what was recorded with the robot's
spec (frames, lidar limits, slam_toolbox's map -> odom period), or with stock values when no spec
is given (:mod:`.settings`).
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from mapkeeper.bags.collect import LinkStats, Recording
from mapkeeper.bags.motion import MotionWindow
from mapkeeper.bags.reader import BagReader
from mapkeeper.bags.report import BagReport, Check, LinkSummary, ScanSummary, Status, TopicSummary, Window
from mapkeeper.bags.settings import CheckSettings, transform_publish_period
from mapkeeper.bags.tftree import sensor_mount, share_root

if TYPE_CHECKING:
    from mapkeeper.printer import Progress

__all__ = [
    "CHECKS",
    "BagReport",
    "Check",
    "CheckSettings",
    "CheckUnit",
    "Evidence",
    "check_bag",
    "transform_publish_period",
]

RATE_TOLERANCE = 0.2  # a link's rate may be off its expected rate by this share
LIMIT_TOLERANCE_M = 0.01  # header range limits vs the spec (float32 rounding is far below)
BEYOND_WARN_SHARE = 0.01  # share of readings beyond the header's range_max worth a warning
MAX_CHAIN = 32  # TF hops followed up from the base frame


class Hop(NamedTuple):
    """One recorded TF link on the way up from the base frame."""

    parent: str
    child: str
    link: LinkStats


@dataclass(frozen=True)
class TfChain:
    """The recorded TF path up from the base frame towards odom, and odom's own parent."""

    frames: list[str]  # base frame first
    hops: list[Hop]  # in the same order
    odom_parent: Hop | None

    @classmethod
    def of(cls, links: dict[tuple[str, str], LinkStats], odom: str, base: str) -> TfChain:
        """Follow each frame's first recorded parent up from ``base`` until ``odom`` (or a dead end)."""
        parent_of: dict[str, Hop] = {}
        for (parent, child), link in links.items():
            parent_of.setdefault(child, Hop(parent, child, link))
        frames, hops = [base], []
        while frames[-1] != odom and frames[-1] in parent_of and len(frames) < MAX_CHAIN:
            hop = parent_of[frames[-1]]
            hops.append(hop)
            frames.append(hop.parent)
        return cls(frames, hops, parent_of.get(odom))

    def reached(self, odom: str) -> bool:
        """Whether the path up from the base frame arrived at ``odom``."""
        return self.frames[-1] == odom


class Verdict(NamedTuple):
    """A check's outcome before it is named; ``items``: its separate findings when there are several."""

    status: Status
    detail: str
    items: tuple[str, ...] = ()

    @classmethod
    def of(cls, status: Status, items: list[str]) -> Verdict:
        """One verdict for several findings: the detail joins them, ``items`` keeps them apart."""
        return cls(status, "; ".join(items), tuple(items) if len(items) > 1 else ())


@dataclass(frozen=True)
class Evidence:
    """What every check may look at: the settings, the pass's collections and the report's summaries."""

    settings: CheckSettings
    recording: Recording
    report: BagReport
    chain: TfChain

    @property
    def is_drive(self) -> bool:
        """Anything a drive records at all: TF, odometry or scans."""
        r = self.recording
        return bool(r.links or r.odom_frames or r.scans)

    @property
    def main_scan(self) -> ScanSummary | None:
        """The scan topic the motion checks read (else the first), None without scans."""
        scans = self.report.scans
        return next((x for x in scans if x.topic == self.recording.motion_scan), scans[0]) if scans else None


@dataclass(frozen=True)
class CheckUnit:
    """One check: its name in the report and the function giving its verdict (None: not applicable)."""

    name: str
    run: Callable[[Evidence], Verdict | None]


def check_bag(
    path: Path,
    settings: CheckSettings,
    progress: Callable[[int], AbstractContextManager[Progress]] | None = None,
) -> BagReport:
    """Read the bag at ``path`` once and run every check.

    ``progress(total_messages)`` opens a progress context (e.g. :func:`mapkeeper.printer.progress`).
    """
    with BagReader(path) as bag:
        rec = Recording(bag, settings)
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
        if progress is None:
            rec.run(None)
        else:
            with progress(bag.message_count) as bar:
                rec.run(bar)
    ev = Evidence(settings, rec, report, TfChain.of(rec.links, settings.odom_frame, settings.base_frame))
    _summarize(ev)
    for unit in CHECKS:
        verdict = unit.run(ev)
        if verdict is not None:
            report.checks.append(Check(unit.name, verdict.status, verdict.detail, list(verdict.items)))
    return report


def _window(w: MotionWindow, start_ns: int) -> Window:
    return Window(
        round((w.start_ns - start_ns) / 1e9, 3),
        round((w.end_ns - start_ns) / 1e9, 3),
        w.start_ns,
        w.end_ns,
        round(w.claimed_m, 3),
        round(w.claimed_rad, 3),
    )


def _summarize(ev: Evidence) -> None:
    """Fill the report's summaries (topics, TF, scans, motion windows) from the recording."""
    rec, report = ev.recording, ev.report
    for topic in sorted(rec.types):
        stats = rec.topics.get(topic)
        count, rate = (stats.count, stats.rate_hz) if stats else (0, None)
        report.topics.append(TopicSummary(topic, rec.types[topic], count, rate, rec.known[topic]))
    for (parent, child), link in sorted(rec.links.items()):
        report.tf_links.append(
            LinkSummary(
                parent,
                child,
                link.static,
                link.count,
                None if link.static else link.rate_hz,
                round(link.max_gap_ns / 1e9, 3) if link.count > 1 else None,
            )
        )
    if ev.is_drive:
        # odom's parent (map) belongs in front only when the path from the base frame reached odom
        chain = ev.chain
        head = [chain.odom_parent.parent] if chain.odom_parent and chain.reached(ev.settings.odom_frame) else []
        report.tf_chain = head + list(reversed(chain.frames))
    for topic in sorted(rec.scans):
        report.scans.append(rec.scans[topic].summary(topic))
    report.motion_source = rec.motion_source
    report.phantom_comparisons = dict(rec.phantom.verdicts)
    if report.motion_source and rec.motion_scan is not None:
        report.phantom_windows = [_window(w, report.start_ns) for w in rec.phantom.windows()]
    report.plugged_windows = [_window(w, report.start_ns) for w in rec.plugged.finish()]
    report.plugged_source = ", ".join(sorted(rec.plugged.sources))


def _tf_odom_base(ev: Evidence) -> Verdict:
    s, chain = ev.settings, ev.chain
    if not ev.is_drive:
        return Verdict("skip", "no TF, odometry or scans recorded: not a drive")
    if chain.reached(s.odom_frame):
        rates = ", ".join(
            f"{h.parent} -> {h.child} " + ("static" if h.link.static else f"{h.link.rate_hz or 0:.1f} Hz")
            for h in reversed(chain.hops)
        )
        return Verdict("ok", rates)
    path = chain.frames
    what = f"{s.base_frame} has no parent in TF" if len(path) == 1 else f"{' -> '.join(reversed(path))} stops"
    return Verdict("fail", f"no TF path {s.odom_frame} -> {s.base_frame}: {what}")


def _tf_map_odom(ev: Evidence) -> Verdict | None:
    s, hop = ev.settings, ev.chain.odom_parent
    if not ev.is_drive:
        return None
    if hop is None:
        return Verdict("warn", f"no {s.map_frame} -> {s.odom_frame} recorded (slam_toolbox not running?)")
    if hop.parent != s.map_frame:
        return Verdict("fail", f"{s.odom_frame}'s parent is {hop.parent!r}, the spec says {s.map_frame!r}")
    rate = None if hop.link.static else hop.link.rate_hz
    expected = s.map_odom_hz
    if expected is None:
        return Verdict("ok", f"{rate or 0:.1f} Hz (transform_publish_period 0: no rate)")
    if rate is None:
        return Verdict("fail", f"map -> odom recorded {hop.link.count} time(s), no rate")
    if abs(rate - expected) > RATE_TOLERANCE * expected:
        return Verdict(
            "fail", f"{rate:.1f} Hz, expected {expected:.1f} Hz (1 / transform_publish_period {1 / expected:g} s)"
        )
    return Verdict("ok", f"{rate:.1f} Hz (expected {expected:.1f} Hz)")


def _scan_topic(ev: Evidence) -> Verdict | None:
    s, scans = ev.settings, ev.recording.scans
    if not scans:
        return Verdict("fail" if s.scan_topic else "skip", "no LaserScan recorded")
    if s.scan_topic and s.scan_topic not in scans:
        return Verdict("fail", f"{s.scan_topic} not recorded (LaserScan on {', '.join(scans)})")
    return None


def _scan_header_limits(ev: Evidence) -> Verdict | None:
    scan = ev.main_scan
    if scan is None:
        return None
    if ev.settings.lidar_limits is None:
        return Verdict("skip", "no spec: nothing to compare the header limits with")
    lo, hi = ev.settings.lidar_limits
    bad = [(a, b) for a, b in scan.header_limits if abs(a - lo) > LIMIT_TOLERANCE_M or abs(b - hi) > LIMIT_TOLERANCE_M]
    limits = ", ".join(f"{a:g}..{b:g}" for a, b in scan.header_limits)
    if bad:
        return Verdict("fail", f"{scan.topic} header range {limits} m, spec lidar {lo:g}..{hi:g} m")
    return Verdict("ok", f"{scan.topic} {limits} m = spec lidar")


def _scan_readings(ev: Evidence) -> Verdict | None:
    scan = ev.main_scan
    if scan is None:
        return None
    beyond = scan.beyond_max_of_finite_share
    text = (
        f"{scan.topic}: {beyond:.1%} of finite readings beyond the header's range_max, "
        f"{scan.below_min_share:.1%} below range_min, {scan.nonfinite_share:.1%} inf/nan"
    )
    return Verdict("warn" if beyond > BEYOND_WARN_SHARE else "ok", text)


def _frames(ev: Evidence) -> Verdict:
    """Scan and odometry frames against TF and the expected frames.

    Odometry whose child frame is not the base frame is only a warning when TF links both:
    slam_toolbox takes the robot's pose from TF (odom_frame -> base_frame), never from the
    odometry topic: GetPoseHelper::getOdomPose transforms base_frame_ into odom_frame_ with tf_
    (include/slam_toolbox/get_pose_helper.hpp lines 42-59, built in slam_toolbox_common.cpp line 61).
    """
    s, rec = ev.settings, ev.recording
    links = list(rec.links)
    frames_in_tf = {f for key in links for f in key}
    who = "spec" if s.spec else "stock"
    problems: list[str] = []
    notes: list[str] = []
    for scan in ev.report.scans:
        for frame in scan.frames:
            if frame not in frames_in_tf:
                problems.append(f"{scan.topic} frame {frame!r} is not in TF")
            elif sensor_mount(s.base_frame, frame, rec.static_parents) is None and not share_root(
                frame, s.base_frame, links
            ):
                problems.append(f"{scan.topic} frame {frame!r} is not linked to {s.base_frame!r}")
    for (frame, child), n in sorted(rec.odom_frames.items()):
        if frame != s.odom_frame or child != s.base_frame:
            text = f"odometry frames {frame} -> {child} ({n} messages), {who} {s.odom_frame} -> {s.base_frame}"
            linked = frame == s.odom_frame and child in frames_in_tf and share_root(child, s.base_frame, links)
            (notes if linked else problems).append(text + (" (both in TF)" if linked else ""))
    for name in (s.odom_frame, s.base_frame):
        if frames_in_tf and name not in frames_in_tf:
            problems.append(f"{who} frame {name!r} is not in TF")
    if problems:
        return Verdict.of("fail", problems + notes)
    if notes:
        return Verdict.of("warn", notes)
    if not frames_in_tf and not rec.odom_frames:
        return Verdict("skip", "no TF and no odometry recorded")
    return Verdict("ok", f"scan, odometry and TF frames match {s.odom_frame}/{s.base_frame}")


def _phantom_motion(ev: Evidence) -> Verdict:
    rec, report = ev.recording, ev.report
    source = report.motion_source
    if not source:
        return Verdict("skip", "no odometry recorded")
    if rec.motion_scan is None:
        if not rec.scans:
            return Verdict("skip", "no LaserScan recorded")
        hint = "" if ev.settings.scan_topic else ": a spec's lidar.scan_topic names the lidar's"
        others = ", ".join(sorted(rec.scans))
        return Verdict("skip", f"no LaserScan on {ev.settings.motion_scan_topic}, several others ({others}){hint}")
    if report.phantom_windows:
        text = "; ".join(w.describe() for w in report.phantom_windows)
        return Verdict("fail", f"{source} moves, {rec.motion_scan} does not: {text}")
    comps = report.phantom_comparisons
    n = sum(comps.values())
    return Verdict("ok", f"{n} scan comparisons ({comps['undecided']} undecided), none phantom")


def _plugged_motion(ev: Evidence) -> Verdict:
    report = ev.report
    if not ev.recording.plugged.seen_state:
        return Verdict("skip", "no plugged-in state recorded")
    if not report.motion_source:
        return Verdict("skip", "no odometry recorded")
    if report.plugged_windows:
        text = "; ".join(w.describe() for w in report.plugged_windows)
        return Verdict("fail", f"{report.motion_source} moves while plugged in: {text}")
    return Verdict("ok", f"none ({report.plugged_source})")


def _driver_state(ev: Evidence) -> Verdict | None:
    bad = ev.recording.bad_state
    if not bad:
        return None
    return Verdict("warn", f"{bad} message(s) on {ev.settings.driver_topic} without a JSON 'plugged' bool")


def _unusable(ev: Evidence) -> Verdict | None:
    counts = ev.recording.unusable
    if not counts:
        return None
    text = ", ".join(f"{n} {kind}" for kind, n in sorted(counts.items()))
    return Verdict(
        "warn",
        f"{text} left out (NaN or absurd values, a denormalized quaternion, a self or unnamed TF link; "
        "tf2 ignores such transforms too)",
    )


CHECKS: tuple[CheckUnit, ...] = (
    CheckUnit("tf odom -> base", _tf_odom_base),
    CheckUnit("tf map -> odom", _tf_map_odom),
    CheckUnit("scan", _scan_topic),
    CheckUnit("scan header limits", _scan_header_limits),
    CheckUnit("scan readings", _scan_readings),
    CheckUnit("frames", _frames),
    CheckUnit("phantom motion", _phantom_motion),
    CheckUnit("motion while plugged in", _plugged_motion),
    CheckUnit("driver state", _driver_state),
    CheckUnit("unusable messages", _unusable),
)
"""Every check, in the order the report lists them."""
