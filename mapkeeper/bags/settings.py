"""What `bag check` compares a recorded drive with: the robot's spec, or stock values without one."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mapkeeper.schema import RobotSpec

__all__ = ["STOCK_TRANSFORM_PUBLISH_PERIOD", "CheckSettings", "transform_publish_period"]

STOCK_TRANSFORM_PUBLISH_PERIOD = 0.02  # slam_toolbox 2.6.10 stock value (50 Hz)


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
