"""What `bag check` reports: the summaries of a recorded drive and the outcome of each check."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from mapkeeper.bags.settings import CheckSettings

__all__ = ["BagReport", "Check", "LinkSummary", "ScanSummary", "Status", "TopicSummary", "Window"]

Status = Literal["ok", "warn", "fail", "skip"]


@dataclass(frozen=True)
class Check:
    """The outcome of one check: ok, warn (worth knowing, not a failure), fail, or skip (nothing to check)."""

    name: str
    status: Status
    detail: str
    items: list[str] = field(default_factory=list)  # the separate findings when there are several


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

    def describe(self) -> str:
        """``10.0-18.0 s (2.40 m, 0.00 rad claimed)``."""
        return f"{self.start_s:.1f}-{self.end_s:.1f} s ({self.claimed_m:.2f} m, {self.claimed_rad:.2f} rad claimed)"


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
