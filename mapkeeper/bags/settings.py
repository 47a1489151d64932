"""What `bag check` compares a recorded drive with: the robot's spec, or stock values without one."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from mapkeeper.schema.slam import table

if TYPE_CHECKING:
    from mapkeeper.schema import RobotSpec

__all__ = ["STOCK_TRANSFORM_PUBLISH_PERIOD", "CheckSettings", "transform_publish_period"]

# the stock mapper_params_online_async.yaml of slam_toolbox 2.6.10 (0.02 s = 50 Hz), from the slam table
STOCK_TRANSFORM_PUBLISH_PERIOD = float(table("2.6.10").stock_values()["transform_publish_period"])


def transform_publish_period(spec: RobotSpec | None) -> float:
    """slam_toolbox's transform_publish_period for this robot (s): the spec's resolved slam parameter set
    (its override, else the stock value), or the stock value without a spec."""
    if spec is not None:
        return float(spec.resolved_slam.value("transform_publish_period"))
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
