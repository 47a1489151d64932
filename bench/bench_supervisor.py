"""Benchmark: `mapkeeper supervise --sim` on a standing robot, CPU and memory of the child process.

The supervisor runs against the simulator in real time (scans at 10 Hz with a pose each, /map every
5 s, the driver state every second) on a first room map, standing and confirmed (mapping mode). After
a warm-up, its CPU time (utime + stime from /proc/<pid>/stat) and resident memory (VmRSS / VmHWM from
/proc/<pid>/status) are read over the measuring window.

Targets: CPU at most 1 % of one core, RSS at most 80 MB. Baseline, measured in the same run for the
same window: a bare Python child that only wakes at 10 Hz (`time.sleep(0.1)` in a loop), the floor
any Python process with the same wake-up rate pays. Ratios are against it.

    python -m bench.bench_supervisor [--seconds 60]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench._verdict import Verdict  # noqa: E402
from tests.components.conftest import make_first_map, write_spec  # noqa: E402
from tests.components.simctl import SimProcess, short_dir  # noqa: E402

CPU_TARGET = 0.01
RSS_TARGET_MB = 80.0
TICK = os.sysconf("SC_CLK_TCK")


@dataclass(frozen=True)
class Sample:
    cpu_s: float
    rss_mb: float
    hwm_mb: float
    wall: float


def sample(pid: int) -> Sample:
    """CPU seconds so far and memory of ``pid`` from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / TICK  # utime, stime (fields 14, 15)
    status = dict(line.split(":", 1) for line in Path(f"/proc/{pid}/status").read_text().splitlines() if ":" in line)
    rss = int(status["VmRSS"].split()[0]) / 1024
    hwm = int(status["VmHWM"].split()[0]) / 1024
    return Sample(cpu, rss, hwm, time.monotonic())


def measure(pid: int, seconds: float) -> tuple[float, Sample]:
    """CPU share of one core over ``seconds`` and the memory at the end."""
    a = sample(pid)
    time.sleep(seconds)
    b = sample(pid)
    return (b.cpu_s - a.cpu_s) / (b.wall - a.wall), b


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="measuring window (default 60)")
    ap.add_argument("--warmup", type=float, default=5.0, help="seconds before measuring (default 5)")
    args = ap.parse_args()

    work = Path(tempfile.mkdtemp(prefix="mk-bench-"))
    maps = work / "maps"
    make_first_map(maps)
    spec = write_spec(work, maps)

    base = subprocess.Popen([sys.executable, "-c", "import time\nwhile True: time.sleep(0.1)"])
    sup = SimProcess("supervise", spec, maps, sock_dir=short_dir(), speed=1.0)
    try:
        sup.wait_status(lambda s: s["mapping"] is True, "mapping (confirmed, standing)")
        time.sleep(args.warmup)
        steps0 = sup.sim()["steps"]
        t0 = time.monotonic()
        base_a = sample(base.pid)
        cpu, end = measure(sup.proc.pid, args.seconds)
        base_b = sample(base.pid)
        steps = sup.sim()["steps"] - steps0
        elapsed = time.monotonic() - t0
        base_cpu = (base_b.cpu_s - base_a.cpu_s) / (base_b.wall - base_a.wall)
        st = sup.status()
        assert st["mapping"] is True and st["last_save"] is None, st
    finally:
        sup.close()
        base.kill()
        base.wait()

    print(f"bench_supervisor: {args.seconds:.0f} s standing, {steps / elapsed:.1f} scans/s (poses per scan)")
    print(f"  supervisor  cpu {cpu * 100:.3f} % of one core   rss {end.rss_mb:.1f} MB (peak {end.hwm_mb:.1f} MB)")
    print(
        f"  baseline    cpu {base_cpu * 100:.3f} % of one core   rss {base_b.rss_mb:.1f} MB  (python, 10 Hz sleep loop)"
    )
    ratio = cpu / base_cpu if base_cpu > 0 else float("inf")
    print(f"  ratio       cpu x{ratio:.1f} of baseline, rss x{end.rss_mb / base_b.rss_mb:.1f} of baseline")
    verdict = Verdict("bench_supervisor")
    print(
        f"  targets     cpu <= {CPU_TARGET * 100:.0f} %: {verdict.at_most('cpu', cpu * 100, CPU_TARGET * 100, ' %')};"
        f" rss <= {RSS_TARGET_MB:.0f} MB: {verdict.at_most('rss', end.hwm_mb, RSS_TARGET_MB, ' MB')}"
    )
    return verdict.finish()


if __name__ == "__main__":
    raise SystemExit(main())
