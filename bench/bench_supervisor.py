"""Benchmark: `mapkeeper supervise --sim` on a standing robot, CPU and memory of the child process.

The supervisor runs against the simulator in real time (scans at 10 Hz with a pose each, /map every
5 s, the driver state every second) on a first room map, standing and confirmed (mapping mode). After
a warm-up, its CPU time (utime + stime from /proc/<pid>/stat) and resident memory (VmRSS / VmHWM from
/proc/<pid>/status) are read over the measuring window.

Targets: CPU at most 1 % of one core, RSS at most 80 MB. Baseline, measured in the same run for the
same window: a bare Python child that only wakes at 10 Hz (`time.sleep(0.1)` in a loop), the floor
any Python process with the same wake-up rate pays. Ratios are against it.

    python bench/bench_supervisor.py [--seconds 60]

Then (issue 11.7) the supervisor with the rclpy backend against real slam_toolbox 2.6.10, the
comprobo22 TurtleBot4 drive replayed at 1x with /clock (tests/ros/realdrive.py; its first map made by
`mapkeeper mapper` from the same drive first): over the replayed drive, mapping, the CPU share and RSS
of the supervisor process beside map_and_localization_slam_toolbox_node's own (the baseline of this
part) and the same Python baseline. rclpy is built for Debian's python with the prefix sourced, so this
part runs as ``--ros`` in the stage's interpreter, ``.cache/venv-ros`` (made by ``bash scripts/dev.sh
ros``), with /opt/ros/humble/setup.bash sourced; without the prefix or that venv it is skipped with the
reason. ``--no-ros`` leaves it out.

    bash scripts/dev.sh bench supervisor

Figures of one run here (2 cores shared with other work, load about 4.5): standing in the simulator,
the supervisor 0.23 % of one core and 36.8 MB RSS (peak 40.8) against the baseline's 0.05 % and 8.7 MB;
on the replayed drive at 1x (46 s, mapping, fit 0.95 at the end), the supervisor 1.41 % and 71.2 MB,
map_and_localization_slam_toolbox_node 4.28 % and 43.8 MB: x0.33 of slam_toolbox's CPU, x1.62 of its RSS.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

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


def _group_pid(leader: int, name: str) -> int:
    """The pid of the executable ``name`` in the process group ``leader`` leads (``ros2 run`` is a python
    wrapper that starts it as a child)."""
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            argv0 = (proc / "cmdline").read_bytes().split(b"\0", 1)[0].decode(errors="replace")
            if os.getpgid(int(proc.name)) == leader and argv0.endswith("/" + name):
                return int(proc.name)
        except (OSError, ProcessLookupError):
            continue
    raise RuntimeError(f"no {name} in process group {leader}")


def ros_main(args: argparse.Namespace) -> int:
    """The --ros mode (see the module doc)."""
    from tests.ros.realdrive import (
        BAG_SECONDS,
        FakeDriver,
        kept_node,
        map_the_drive,
        mapkeeper,
        real_robot,
        replay,
        replay_done,
        statuses,
        wait_status,
    )
    from tests.ros.rosutil import Probe, RosEnv, ros_environment, unavailable_reason, unique_domain

    reason = unavailable_reason()
    if reason is not None:
        print(f"bench_supervisor --ros: {reason}", file=sys.stderr)
        return 2
    from tests.helpers import SHARED
    from tests.ros.realdrive import BAG

    if not (SHARED / BAG).exists():
        print(f"bench_supervisor --ros: skipped: {SHARED / BAG} is absent (set MAPKEEPER_SHARED to ../shared)")
        return 0
    work = Path(tempfile.mkdtemp(prefix="mk-bench-ros-"))
    with unique_domain() as domain:
        env = ros_environment(os.environ, work, domain)
        os.environ.update({k: env[k] for k in ("ROS_LOG_DIR", "ROS_HOME", "RMW_IMPLEMENTATION", "ROS_DOMAIN_ID")})
        os.environ.update({k: env[k] for k in ("ROS_LOCALHOST_ONLY", "CYCLONEDDS_URI")})
        ros = RosEnv(env=env, tmp=work, domain=domain)
        probe = Probe("bench_probe")
        base = subprocess.Popen([sys.executable, "-c", "import time\nwhile True: time.sleep(0.1)"])
        try:
            robot = real_robot(work)
            map_the_drive(ros, probe, robot)
            ros.stop_all()
            inbox = statuses(probe, str(robot.spec["topics"]["status"]))
            driver = FakeDriver(probe, str(robot.spec["topics"]["driver_state"]))
            node = kept_node(ros, probe, robot)
            probe.wait_service("/slam_toolbox/set_localization_mode", timeout=60)
            sup = mapkeeper(ros, robot, "supervise")
            wait_status(inbox, lambda s: s["state"] == "placing", 90, "the kept graph running")
            slam_pid = _group_pid(node.pid, "map_and_localization_slam_toolbox_node")
            driver.enabled = True
            drive = replay(ros, robot, rate=1.0)
            a = {"sup": sample(sup.pid), "slam": sample(slam_pid), "base": sample(base.pid)}
            replay_done(drive, BAG_SECONDS * 3 + 30)
            b = {"sup": sample(sup.pid), "slam": sample(slam_pid), "base": sample(base.pid)}
            st = wait_status(inbox, lambda s: s["pose"] is not None, 10, "a status with a pose")
            driver.close()
        finally:
            ros.stop_all()
            probe.close()
            base.kill()
            base.wait()
            shutil.rmtree(work, ignore_errors=True)
    cpu = {k: (b[k].cpu_s - a[k].cpu_s) / (b[k].wall - a[k].wall) for k in a}
    window = b["sup"].wall - a["sup"].wall
    print(f"bench_supervisor --ros: the comprobo22 drive replayed at 1x ({window:.0f} s), supervisor rclpy backend")
    for key, label in (("sup", "supervisor"), ("slam", "slam_toolbox")):
        m = b[key]
        print(f"  {label:<13}  cpu {cpu[key] * 100:.2f} % of one core   rss {m.rss_mb:.1f} MB (peak {m.hwm_mb:.1f})")
    print(f"  baseline       cpu {cpu['base'] * 100:.3f} % of one core   rss {b['base'].rss_mb:.1f} MB (python 10 Hz)")
    cpu_ratio, rss_ratio = cpu["sup"] / cpu["slam"], b["sup"].rss_mb / b["slam"].rss_mb
    print(f"  ratios         supervisor/slam_toolbox cpu x{cpu_ratio:.2f}, rss x{rss_ratio:.2f}")
    print(f"  status at the end: state {st['state']}, mapping {st['mapping']}, fit {st['fit']}")
    return 0


def run_ros_part() -> int:
    """This file's ``--ros`` in the real-ROS stage's interpreter with the prefix sourced; 0 when skipped."""
    prefix = Path(os.environ.get("MAPKEEPER_ROS_PREFIX", "/opt/ros/humble"))
    python = Path(os.environ.get("MAPKEEPER_ROS_VENV", str(REPO / ".cache" / "venv-ros"))) / "bin" / "python"
    if not (prefix / "setup.bash").is_file():
        print(f"bench_supervisor --ros: skipped: no ROS 2 prefix at {prefix} (bash scripts/dev.sh ros builds it)")
        return 0
    if not python.exists():
        print(f"bench_supervisor --ros: skipped: no {python} (bash scripts/dev.sh ros makes it)")
        return 0
    script = 'set +u; source "$1/setup.bash"; set -u; exec "$2" -m bench.bench_supervisor --ros'
    return subprocess.run(["bash", "-euc", script, "bench", str(prefix), str(python)], cwd=REPO, check=False).returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="measuring window (default 60)")
    ap.add_argument("--warmup", type=float, default=5.0, help="seconds before measuring (default 5)")
    ap.add_argument("--ros", action="store_true", help="only the part against real slam_toolbox (see above)")
    ap.add_argument("--no-ros", action="store_true", help="leave the part against real slam_toolbox out")
    args = ap.parse_args()
    if args.ros:
        return ros_main(args)
    rc = sim_main(args)
    return rc if args.no_ros else max(rc, run_ros_part())


def sim_main(args: argparse.Namespace) -> int:
    """The simulator part (see the module doc)."""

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
    ok_cpu = cpu <= CPU_TARGET
    ok_rss = end.hwm_mb <= RSS_TARGET_MB
    print(
        f"  targets     cpu <= {CPU_TARGET * 100:.0f} %: {'ok' if ok_cpu else 'MISSED'};"
        f" rss <= {RSS_TARGET_MB:.0f} MB: {'ok' if ok_rss else 'MISSED'}"
    )
    return 0 if ok_cpu and ok_rss else 1


if __name__ == "__main__":
    raise SystemExit(main())
