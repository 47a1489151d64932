"""The verdict of a benchmark: each target checked as it is measured, one summary line, the exit code.

Every bench script records its targets here and ends with :meth:`Verdict.finish`, so that all of them
print the same last line (``bench_maps: 2 of 6 targets missed: ...`` or ``bench_maps: all 6 targets
met``) and exit 1 when any target is missed (README, "Benchmarks"): `dev.sh bench` and CI see it.
A figure that is not a number (a zero baseline, a NaN) misses its target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["Verdict"]


@dataclass
class Verdict:
    """The targets of one benchmark run: ``(name, met, figure against target)``."""

    bench: str
    results: list[tuple[str, bool, str]] = field(default_factory=list)

    def at_most(self, name: str, value: float, target: float, unit: str = "x") -> str:
        """Record ``value <= target``; returns the word for the figure's own line ("ok" / "MISSED")."""
        return self._record(name, value, f"<= {target:g}{unit}", unit, ok=value <= target)

    def at_least(self, name: str, value: float, target: float, unit: str = "x") -> str:
        """Record ``value >= target``; returns "ok" or "MISSED"."""
        return self._record(name, value, f">= {target:g}{unit}", unit, ok=value >= target)

    def holds(self, name: str, ok: bool, why: str) -> str:
        """Record a condition that is no ratio (the store verifies, the output is identical)."""
        self.results.append((name, ok, why))
        return "ok" if ok else "MISSED"

    def _record(self, name: str, value: float, target: str, unit: str, *, ok: bool) -> str:
        ok = ok and math.isfinite(value)
        self.results.append((name, ok, f"{value:.3g}{unit}, target {target}"))
        return "ok" if ok else "MISSED"

    def summary(self) -> str:
        """The one line that ends the run."""
        missed = [f"{name} ({figure})" for name, ok, figure in self.results if not ok]
        if not self.results:
            return f"{self.bench}: no target was measured"
        if missed:
            return f"{self.bench}: {len(missed)} of {len(self.results)} targets missed: {'; '.join(missed)}"
        return f"{self.bench}: all {len(self.results)} targets met"

    def finish(self) -> int:
        """Print :meth:`summary`; 0 when every target is met, else 1 (none measured counts as missed)."""
        print(self.summary())
        return 0 if self.results and all(ok for _, ok, _ in self.results) else 1
