"""What `bag check` compares a recorded drive with: the robot's spec, or stock values without one.

Stock values are slam_toolbox 2.6.10's own, read from mapkeeper's table of its stock
mapper_params_online_async.yaml (:mod:`mapkeeper.schema.slam_2_6_10`), never written here: that
file sets ``base_frame: base_footprint`` (config/mapper_params_online_async.yaml line 15 of
../shared/reference/slam_toolbox-2.6.10), as does the code default
(source/src/slam_toolbox_common.cpp line 135), map/odom (lines 13-14), ``scan_topic: /scan``
(line 16) and ``transform_publish_period: 0.02`` (line 29; the code default is 0.05,
slam_toolbox_common.cpp line 74, but the stock file is what a stock launch loads).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mapkeeper.schema import RobotSpec

__all__ = ["STOCK_TRANSFORM_PUBLISH_PERIOD", "CheckSettings", "stock_slam", "transform_publish_period"]


@cache
def stock_slam() -> tuple[str, dict[str, Any]]:
    """The stock slam_toolbox release and its stock parameter values (the table's online-async file)."""
    from mapkeeper.schema import slam_2_6_10
    from mapkeeper.schema.slam import table

    return slam_2_6_10.VERSION, table(slam_2_6_10.VERSION).stock_values()


STOCK_TRANSFORM_PUBLISH_PERIOD = float(stock_slam()[1]["transform_publish_period"])  # 0.02 s: 50 Hz


def transform_publish_period(spec: RobotSpec | None) -> float:
    """slam_toolbox's transform_publish_period for this robot (s): the spec's resolved slam parameter set
    (its override, else the stock value), or the stock value without a spec."""
    if spec is not None:
        return float(spec.resolved_slam.value("transform_publish_period"))
    return STOCK_TRANSFORM_PUBLISH_PERIOD


def _map_odom_hz(period: float) -> float | None:
    return 1.0 / period if period > 0 else None


@dataclass(frozen=True)
class CheckSettings:
    """What the checks compare against: the spec's values (:meth:`from_spec`), or :meth:`stock` ones."""

    map_frame: str
    odom_frame: str
    base_frame: str
    scan_topic: str | None  # None: the bag's only LaserScan topic (or /scan)
    lidar_limits: tuple[float, float] | None  # None: no spec, nothing to compare the header limits with
    driver_topic: str
    map_odom_hz: float | None  # None: transform_publish_period 0, no rate expected
    spec: str | None = None  # the spec file, None for stock values

    @classmethod
    def stock(cls) -> CheckSettings:
        """Stock slam_toolbox values (frames, map -> odom rate) and the spec model's default driver topic."""
        from mapkeeper.schema.models import Topics

        _version, stock = stock_slam()
        return cls(
            map_frame=stock["map_frame"],
            odom_frame=stock["odom_frame"],
            base_frame=stock["base_frame"],
            scan_topic=None,
            lidar_limits=None,
            driver_topic=Topics.model_fields["driver_state"].default,
            map_odom_hz=_map_odom_hz(transform_publish_period(None)),
        )

    @classmethod
    def from_spec(cls, spec: RobotSpec | None, name: str | None = None) -> CheckSettings:
        """Settings for ``spec``; the stock ones when it is None."""
        if spec is None:
            return cls.stock()
        return cls(
            map_frame=spec.frames.map,
            odom_frame=spec.frames.odom,
            base_frame=spec.frames.base,
            scan_topic=spec.lidar.scan_topic,
            lidar_limits=(spec.lidar.range_min, spec.lidar.range_max),
            driver_topic=spec.topics.driver_state,
            map_odom_hz=_map_odom_hz(transform_publish_period(spec)),
            spec=name,
        )

    @property
    def motion_scan_topic(self) -> str:
        """The scan topic the motion checks prefer: the spec's, else slam_toolbox's stock scan_topic."""
        return self.scan_topic or str(stock_slam()[1]["scan_topic"])

    @property
    def against(self) -> str:
        """What the report says it checked against: the spec file, or the stock values spelled out."""
        if self.spec is not None:
            return self.spec
        version = stock_slam()[0]
        rate = "no map -> odom rate" if self.map_odom_hz is None else f"map -> odom {self.map_odom_hz:g} Hz"
        return (
            f"stock slam_toolbox {version} values (no spec): frames {self.map_frame}/{self.odom_frame}/"
            f"{self.base_frame}, scan {self.motion_scan_topic}, {rate}"
        )
