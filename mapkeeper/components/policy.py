"""The supervisor's rules as numbers (:class:`Policy`), from the spec's ``slam`` and ``keeping`` sections."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    from mapkeeper.schema.models import RobotSpec

__all__ = ["Policy"]


@dataclass(frozen=True)
class Policy:
    """The supervisor's rules as numbers, from the spec's ``slam`` and ``keeping`` sections."""

    start_order: Literal["safe", "seed"] = "safe"
    confirm_fit: float = 0.7
    lost_fit: float = 0.5
    save_after_drive: bool = True
    stood_s: float = 5.0
    periodic_save_s: float = 600.0
    retry_s: float = 2.0
    """Retry a failed mode call after this many seconds."""
    reload_retry_s: float = 60.0
    """Retry loading (safe) or checking (seed) the kept graph after this many seconds."""
    min_loaded_nodes: int = 2
    """A running graph with fewer nodes is a scratch map (a failed load), never the kept one."""
    graph_wait_s: float = 12.0
    """How long after a load to wait for a graph_visualization message built after it (the node
    publishes one every map_update_interval: two intervals and a margin)."""
    save_retry_s: float = 300.0
    """Try a save that failed for a reason outside the graph (disk full, store locked) again after this."""
    pose_write_move_m: float = 0.05
    pose_write_turn_rad: float = 0.05
    pose_write_interval_s: float = 1.0
    status_period_s: float = 2.0
    max_step_m: float = 0.5
    """A pose jump larger than this between two scans is a relocalization, not driving."""

    @classmethod
    def from_spec(cls, spec: RobotSpec) -> Policy:
        """The policy a robot's spec asks for."""
        k = spec.keeping
        interval = float(spec.resolved_slam.value("map_update_interval"))
        return cls(
            graph_wait_s=2.0 * interval + 2.0,
            start_order=spec.slam.start_order,
            confirm_fit=float(k.mapping.confirm_fit),
            lost_fit=float(k.mapping.lost_fit),
            save_after_drive=k.save_after_drive.enabled,
            stood_s=float(k.save_after_drive.stood_s),
            periodic_save_s=float(k.periodic_save_s),
        )
