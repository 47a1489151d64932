"""Phantom motion and motion while plugged in: odometry's claims checked against the lidar.

Wheels that spin on a stand or a charger make odometry report a drive that never happened, and
slam_toolbox then adds pose-graph nodes for it (the seed's phantom nodes of 2026-10-06). Odometry
alone cannot tell: a robot driving a straight corridor also sees nearly the same scan each time.
So every time odometry claims ``min_travel`` metres or ``min_turn`` radians since a reference
scan, the current scan is compared with that reference under two hypotheses: the claimed motion
(reference points moved into the current frame) and no motion (the reference scan itself). Only
beams where the two hypotheses predict clearly different ranges vote (|predicted change| >
``informative_m``); in a featureless corridor few beams do, the comparison is *undecided* and no
alarm is raised. A comparison whose informative beams mostly fit "no motion" is *phantom*;
consecutive phantom comparisons (undecided ones in between allowed) form a window.
Everything is vectorised over the beams of one scan (numpy); only one reference scan and the
current run of comparisons are kept, so memory does not grow with the bag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
import numpy.typing as npt

__all__ = ["Comparison", "MotionWindow", "PhantomDetector", "PluggedMotion", "compare_scans"]

Verdict = Literal["moved", "phantom", "undecided"]


@dataclass(frozen=True)
class MotionWindow:
    """A time window (bag time, ns) with the motion odometry claims in it."""

    start_ns: int
    end_ns: int
    claimed_m: float
    claimed_rad: float


@dataclass(frozen=True)
class Comparison:
    """One reference-to-current scan comparison and its verdict."""

    start_ns: int
    end_ns: int
    claimed_m: float
    claimed_rad: float
    informative: int
    static_share: float
    verdict: Verdict


def _relative(ref: tuple[float, float, float], cur: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose ``cur`` expressed in the frame of pose ``ref`` (planar)."""
    dx, dy = cur[0] - ref[0], cur[1] - ref[1]
    c, s = math.cos(ref[2]), math.sin(ref[2])
    dyaw = math.atan2(math.sin(cur[2] - ref[2]), math.cos(cur[2] - ref[2]))
    return c * dx + s * dy, -s * dx + c * dy, dyaw


def _compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]


def _inverse(a: tuple[float, float, float]) -> tuple[float, float, float]:
    c, s = math.cos(a[2]), math.sin(a[2])
    return -(c * a[0] + s * a[1]), s * a[0] - c * a[1], -a[2]


@lru_cache(maxsize=16)
def _beam_directions(n: int, angle_min: float, angle_increment: float) -> tuple[npt.NDArray[np.float64], ...]:
    phi = angle_min + angle_increment * np.arange(n)
    return np.cos(phi), np.sin(phi)


def compare_scans(
    ref: npt.NDArray[np.float32],
    cur: npt.NDArray[np.float32],
    *,
    angle_min: float,
    angle_increment: float,
    range_min: float,
    range_max: float,
    motion: tuple[float, float, float],
    informative_m: float = 0.05,
) -> tuple[int, float]:
    """Compare two scans of the same geometry under "``motion`` happened" and "nothing moved".

    ``motion`` is the lidar's pose at ``cur`` in the lidar frame at ``ref``. Returns the number of
    informative beams and the share of them that fit "nothing moved" better.
    """
    n = ref.shape[0]
    # readings outside the header limits (and inf/nan) become NaN once: every comparison with them
    # is then False, which masks them below without any further validity arrays
    a = np.where((ref > range_min) & (ref < range_max), ref, np.float32(np.nan))
    b = np.where((cur > range_min) & (cur < range_max), cur, np.float32(np.nan))
    cos_phi, sin_phi = _beam_directions(n, angle_min, angle_increment)
    idx = np.flatnonzero(~np.isnan(a))
    ra = a[idx]
    px, py = ra * cos_phi[idx] - motion[0], ra * sin_phi[idx] - motion[1]
    c, s = math.cos(motion[2]), math.sin(motion[2])
    qx, qy = c * px + s * py, c * py - s * px
    r_moved = np.hypot(qx, qy)
    # compare at the moved point's own bearing, interpolating both scans between their two nearest
    # beams; where neighbouring beams differ by more than informative_m (grazing walls, edges) the
    # bearing is too uncertain to vote, or a wall seen at a slant would look like a change
    f = (np.arctan2(qy, qx) - angle_min) / angle_increment
    full_circle = abs(n * angle_increment - 2 * math.pi) < 2 * abs(angle_increment)
    if full_circle:
        f %= n
        i0 = f.astype(np.int64)
        i1 = i0 + 1
        i0[i0 >= n] -= n
        i1[i1 >= n] -= n
    else:
        inside = (f >= 0) & (f <= n - 1)
        np.clip(f, 0, n - 1.000001, out=f)  # bearings outside the field of view: masked below
        i0 = f.astype(np.int64)
        i1 = i0 + 1
    w = f - i0
    a0, a1, b0, b1 = a[i0], a[i1], b[i0], b[i1]
    smooth = (np.abs(a1 - a0) < informative_m) & (np.abs(b1 - b0) < informative_m)
    r_static = a0 + w * (a1 - a0)
    seen = b0 + w * (b1 - b0)
    usable = smooth & (np.abs(r_moved - r_static) > informative_m)
    if not full_circle:
        usable &= inside
    count = int(np.count_nonzero(usable))
    if count == 0:
        return 0, 0.0
    fits_static = np.abs(seen[usable] - r_static[usable]) < np.abs(seen[usable] - r_moved[usable])
    return count, float(np.count_nonzero(fits_static)) / count


@dataclass
class _Ref:
    ns: int
    pose: tuple[float, float, float]
    ranges: npt.NDArray[np.float32]
    geometry: tuple[int, float, float]


@dataclass
class PhantomDetector:
    """Streams odometry poses and scans; collects comparisons and phantom windows."""

    min_travel: float = 0.10
    min_turn: float = 0.10
    informative_m: float = 0.05
    min_informative: int = 12
    min_informative_share: float = 0.04
    phantom_share: float = 0.7
    moved_share: float = 0.5
    lidar_mount: tuple[float, float, float] = (0.0, 0.0, 0.0)  # lidar pose in the base frame
    max_beams: int = 400
    min_claimed_m: float = 0.2  # a window must claim this much motion (or min_claimed_rad)
    min_claimed_rad: float = 0.3
    verdicts: dict[str, int] = field(default_factory=lambda: {"moved": 0, "phantom": 0, "undecided": 0})
    last: Comparison | None = None
    _windows: list[MotionWindow] = field(default_factory=list)
    _run: list[float] | None = None  # start_ns, end_ns, metres, radians up to the last phantom comparison
    _pending: tuple[float, float] = (0.0, 0.0)  # undecided motion after the last phantom comparison
    _pose: tuple[float, float, float] | None = None
    _path_m: float = 0.0
    _turn: float = 0.0
    _ref: _Ref | None = None

    def on_odom(self, x: float, y: float, yaw: float) -> None:
        """A new odometry pose (base in the odom frame)."""
        if self._pose is not None:
            self._path_m += math.hypot(x - self._pose[0], y - self._pose[1])
            self._turn += abs(math.atan2(math.sin(yaw - self._pose[2]), math.cos(yaw - self._pose[2])))
        self._pose = (x, y, yaw)

    def on_scan(
        self,
        ns: int,
        ranges: npt.NDArray[np.float32],
        *,
        angle_min: float,
        angle_increment: float,
        range_min: float,
        range_max: float,
    ) -> None:
        """A new scan (bag time ``ns``); compares it with the reference once odometry claims enough motion."""
        if self._pose is None:
            return
        # at most max_beams beams take part: plenty for the vote, and the cost per comparison stays flat
        stride = -(-int(ranges.shape[0]) // self.max_beams)
        if stride > 1:
            ranges = ranges[::stride]
            angle_increment *= stride
        geometry = (int(ranges.shape[0]), round(angle_min, 6), round(angle_increment, 9))
        ref = self._ref
        if ref is None or ref.geometry != geometry:
            self._reset(ns, ranges, geometry)
            return
        if self._path_m < self.min_travel and self._turn < self.min_turn:
            return
        base_motion = _relative(ref.pose, self._pose)
        lidar_motion = _compose(_compose(_inverse(self.lidar_mount), base_motion), self.lidar_mount)
        count, share = compare_scans(
            ref.ranges,
            ranges,
            angle_min=angle_min,
            angle_increment=angle_increment,
            range_min=range_min,
            range_max=range_max,
            motion=lidar_motion,
            informative_m=self.informative_m,
        )
        usable = np.count_nonzero(np.isfinite(ranges))
        verdict: Verdict = "undecided"
        if count >= max(self.min_informative, self.min_informative_share * usable):
            if share >= self.phantom_share:
                verdict = "phantom"
            elif share <= self.moved_share:
                verdict = "moved"
        self._add(Comparison(ref.ns, ns, self._path_m, self._turn, count, share, verdict))
        self._reset(ns, ranges, geometry)

    def _add(self, c: Comparison) -> None:
        """Fold one comparison into the windows (only the current run is kept: memory stays flat)."""
        self.last = c
        self.verdicts[c.verdict] += 1
        if c.verdict == "phantom":
            if self._run is None:
                self._run = [float(c.start_ns), float(c.end_ns), c.claimed_m, c.claimed_rad]
            else:
                self._run[1] = float(c.end_ns)
                self._run[2] += self._pending[0] + c.claimed_m
                self._run[3] += self._pending[1] + c.claimed_rad
            self._pending = (0.0, 0.0)
        elif c.verdict == "undecided":
            if self._run is not None:
                self._pending = (self._pending[0] + c.claimed_m, self._pending[1] + c.claimed_rad)
        else:
            self._close()

    def _close(self) -> None:
        run, self._run, self._pending = self._run, None, (0.0, 0.0)
        if run is not None and (run[2] >= self.min_claimed_m or run[3] >= self.min_claimed_rad):
            self._windows.append(MotionWindow(int(run[0]), int(run[1]), run[2], run[3]))

    def _reset(self, ns: int, ranges: npt.NDArray[np.float32], geometry: tuple[int, float, float]) -> None:
        assert self._pose is not None
        self._ref = _Ref(ns, self._pose, np.array(ranges, dtype=np.float32), geometry)
        self._path_m = 0.0
        self._turn = 0.0

    def windows(self) -> list[MotionWindow]:
        """Phantom windows: runs of phantom comparisons (undecided ones between them allowed)."""
        self._close()
        return list(self._windows)


@dataclass
class PluggedMotion:
    """Motion odometry claims while a driver or battery topic says the robot is plugged in."""

    min_claimed_m: float = 0.05
    min_claimed_rad: float = 0.1
    still_gap_ns: int = 2_000_000_000
    sources: dict[str, bool] = field(default_factory=dict)
    windows: list[MotionWindow] = field(default_factory=list)
    seen_state: bool = False
    _pose: tuple[int, float, float, float] | None = None
    _open: list[float] | None = None  # start_ns, end_ns, metres, radians

    @property
    def plugged(self) -> bool:
        """Plugged in by any source that reports it."""
        return any(self.sources.values())

    def on_state(self, source: str, plugged: bool) -> None:
        """A plugged-in report from one source (driver state, battery state)."""
        self.seen_state = True
        self.sources[source] = plugged
        if not self.plugged:
            self._close()

    def on_odom(self, ns: int, x: float, y: float, yaw: float) -> None:
        """A new odometry pose."""
        prev, self._pose = self._pose, (ns, x, y, yaw)
        if prev is None or not self.plugged:
            return
        d = math.hypot(x - prev[1], y - prev[2])
        t = abs(math.atan2(math.sin(yaw - prev[3]), math.cos(yaw - prev[3])))
        if d < 1e-4 and t < 1e-4:
            if self._open is not None and ns - self._open[1] > self.still_gap_ns:
                self._close()
            return
        if self._open is None:
            self._open = [float(prev[0]), float(ns), 0.0, 0.0]
        self._open[1] = float(ns)
        self._open[2] += d
        self._open[3] += t

    def _close(self) -> None:
        w, self._open = self._open, None
        if w is not None and (w[2] >= self.min_claimed_m or w[3] >= self.min_claimed_rad):
            self.windows.append(MotionWindow(int(w[0]), int(w[1]), w[2], w[3]))

    def finish(self) -> list[MotionWindow]:
        """Close the open window at the end of the bag and return all windows."""
        self._close()
        return self.windows
