"""The scan comparison and the two motion detectors on hand-made inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapkeeper.bags.motion import PhantomDetector, PluggedMotion, compare_scans
from tests.bags.bagwriter import Room, scan_ranges

ROOM = Room.default()


def _scan(x: float, y: float, yaw: float, fov: float) -> tuple[np.ndarray, float, float]:
    n = 541 if fov < 2 * math.pi else 720
    inc = fov / (n - 1) if fov < 2 * math.pi else fov / n
    angle_min = -fov / 2
    angles = angle_min + inc * np.arange(n, dtype=np.float64)
    return scan_ranges(ROOM, x, y, yaw, angles).astype(np.float32), angle_min, inc


@pytest.mark.parametrize("fov", [2 * math.pi, math.radians(270)])
@pytest.mark.parametrize("motion", [(0.15, 0.0, 0.0), (0.0, 0.0, 0.15), (0.1, 0.05, -0.1)])
def test_real_motion_fits_moved_and_frozen_scan_fits_static(fov: float, motion: tuple[float, float, float]) -> None:
    start = (1.3, 0.2, 1.0)
    c, s = math.cos(start[2]), math.sin(start[2])
    end = (start[0] + c * motion[0] - s * motion[1], start[1] + s * motion[0] + c * motion[1], start[2] + motion[2])
    ref, angle_min, inc = _scan(*start, fov)
    moved, _, _ = _scan(*end, fov)
    kw = {"angle_min": angle_min, "angle_increment": inc, "range_min": 0.1, "range_max": 7.9, "motion": motion}
    count, share = compare_scans(ref, moved, **kw)  # type: ignore[arg-type]
    assert count > 20
    assert share < 0.2
    count, share = compare_scans(ref, ref.copy(), **kw)  # type: ignore[arg-type]
    assert count > 20
    assert share > 0.9


def test_readings_outside_the_limits_never_vote() -> None:
    ref, angle_min, inc = _scan(1.3, 0.2, 1.0, 2 * math.pi)
    out = np.full_like(ref, np.inf)
    count, _ = compare_scans(
        ref, out, angle_min=angle_min, angle_increment=inc, range_min=0.1, range_max=7.9, motion=(0.2, 0.0, 0.0)
    )
    assert count == 0


def test_phantom_detector_needs_claimed_motion_before_comparing() -> None:
    det = PhantomDetector()
    ref, angle_min, inc = _scan(1.3, 0.2, 1.0, 2 * math.pi)
    kw = {"angle_min": angle_min, "angle_increment": inc, "range_min": 0.1, "range_max": 7.9}
    for k in range(40):  # odometry creeps 1 cm per scan, the scan stays the same: the stand
        det.on_odom(0.01 * k, 0.0, 0.0)
        det.on_scan(k * 100_000_000, ref, **kw)
    assert det.verdicts["phantom"] == 3  # at 0.1 m, 0.2 m, 0.3 m (the first scan is the reference)
    (w,) = det.windows()
    assert w.claimed_m == pytest.approx(0.3, abs=0.02)


def test_plugged_motion_windows() -> None:
    pm = PluggedMotion()
    pm.on_odom(0, 0.0, 0.0, 0.0)
    pm.on_state("/driver", True)
    for k in range(1, 11):
        pm.on_odom(k * 100_000_000, 0.01 * k, 0.0, 0.0)
    pm.on_state("/driver", False)
    pm.on_odom(2_000_000_000, 1.0, 0.0, 0.0)  # unplugged: not counted
    (w,) = pm.finish()
    assert (w.start_ns, w.end_ns) == (0, 1_000_000_000)
    assert w.claimed_m == pytest.approx(0.1)
