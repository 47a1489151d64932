"""Benchmark: `mapkeeper bag check` against rosbags deserializing every message of the same bag.

    /work/venv/bin/python -m bench.bench_bags [--size-gb 1.0] [--dir /tmp] [--keep]

Generates a rosbag2 (version 8, sqlite3, Humble's default) of at least ``--size-gb`` of LaserScan
(1440 beams with intensities, 10 Hz), Odometry (--odom-hz, default 50) and TF (odom -> BASE, map -> odom,
same rate) from a robot driving laps of a walled room (ray-cast scans, matching odometry), then runs,
each in its own child process, in this order:

1. raw: rosbags streams every message without deserializing (warms the page cache; reference only),
2. baseline: rosbags AnyReader deserializing every message (``reader.deserialize``),
3. check: ``python -m mapkeeper bag check BAG --json``.

It prints the throughput of each (payload MB/s), the ratio check / baseline (target >= 0.6) and the
peak RSS of the check process (os.wait4 rusage of that child; target <= 300 MB). The bag is deleted
afterwards unless ``--keep`` is given (then it is reused by the next run with the same size).
With ``--odom-hz 10`` the bag is scan-heavy (rosbags' best case per byte); its map -> odom then runs
at 10 Hz and the check reports that rate as a failure, as it should.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench._verdict import Verdict

REPO = Path(__file__).resolve().parent.parent

BEAMS = 1440
SCAN_HZ = 10
LAP_S = 28.0  # one lap of the circle; scans repeat exactly every lap
RADIUS = 1.3
BASE = "base_footprint"  # stock slam_toolbox's base_frame, so that `bag check` without --spec passes


def _generate(path: Path, size_bytes: int, odom_hz: int = 50) -> dict[str, int]:
    """Write the bench bag with message templates patched in place (fast: no per-message serializer)."""
    import numpy as np
    from rosbags.rosbag2 import Writer

    from tests.bags.bagwriter import START_NS, Room, latched_qos, scan_ranges, typestore

    ts = typestore()
    t = ts.types
    w = 2 * math.pi / LAP_S

    def stamp(ns: int) -> Any:
        return t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)

    def header(frame: str) -> Any:
        return t["std_msgs/msg/Header"](stamp=stamp(0), frame_id=frame)

    def quat(yaw: float) -> Any:
        return t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))

    def vec() -> Any:
        return t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)

    def tf_msg(parent: str, child: str) -> bytes:
        tr = t["geometry_msgs/msg/TransformStamped"](
            header=header(parent),
            child_frame_id=child,
            transform=t["geometry_msgs/msg/Transform"](translation=vec(), rotation=quat(0.0)),
        )
        return bytes(ts.serialize_cdr(t["tf2_msgs/msg/TFMessage"](transforms=[tr]), "tf2_msgs/msg/TFMessage"))

    angles = np.linspace(-math.pi, math.pi, BEAMS, endpoint=False)
    inc = 2 * math.pi / BEAMS
    room = Room.default()
    lap_scans = int(LAP_S * SCAN_HZ)
    rng = np.random.default_rng(1)
    scans = []
    for k in range(lap_scans):
        a = w * k / SCAN_HZ
        r = scan_ranges(room, RADIUS * math.cos(a), RADIUS * math.sin(a), a + math.pi / 2, angles)
        scans.append((r + rng.normal(0, 0.005, BEAMS)).astype(np.float32))
    scan_tpl = bytearray(
        ts.serialize_cdr(
            t["sensor_msgs/msg/LaserScan"](
                header=header("laser"),
                angle_min=-math.pi,
                angle_max=math.pi - inc,
                angle_increment=inc,
                time_increment=0.0,
                scan_time=0.1,
                range_min=0.12,
                range_max=7.94,
                ranges=scans[0],
                intensities=np.full(BEAMS, 47.0, dtype=np.float32),
            ),
            "sensor_msgs/msg/LaserScan",
        )
    )
    ranges_at = scan_tpl.find(scans[0].tobytes())
    odom_tpl = bytearray(
        ts.serialize_cdr(
            t["nav_msgs/msg/Odometry"](
                header=header("odom"),
                child_frame_id=BASE,
                pose=t["geometry_msgs/msg/PoseWithCovariance"](
                    pose=t["geometry_msgs/msg/Pose"](
                        position=t["geometry_msgs/msg/Point"](x=1.25, y=0.0, z=0.0), orientation=quat(0.0)
                    ),
                    covariance=np.zeros(36),
                ),
                twist=t["geometry_msgs/msg/TwistWithCovariance"](
                    twist=t["geometry_msgs/msg/Twist"](linear=vec(), angular=vec()), covariance=np.zeros(36)
                ),
            ),
            "nav_msgs/msg/Odometry",
        )
    )
    odom_pose_at = odom_tpl.find(struct.pack("<d", 1.25))
    tf_odom = bytearray(tf_msg("odom", BASE))
    tf_map = bytearray(tf_msg("map", "odom"))
    tf_pose_at = len(tf_odom) - 56  # translation + rotation are the last 7 doubles
    pose = struct.Struct("<7d")
    stamp_s = struct.Struct("<iI")

    counts = {"scan": 0, "odom": 0, "tf": 0}
    written = 0
    with Writer(path, version=8) as writer:
        qos = latched_qos()
        c_static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts, offered_qos_profiles=qos)
        c_scan = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        c_odom = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        c_tf = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        static = t["tf2_msgs/msg/TFMessage"](
            transforms=[
                t["geometry_msgs/msg/TransformStamped"](
                    header=t["std_msgs/msg/Header"](stamp=stamp(START_NS), frame_id=BASE),
                    child_frame_id="laser",
                    transform=t["geometry_msgs/msg/Transform"](translation=vec(), rotation=quat(0.0)),
                )
            ]
        )
        writer.write(c_static, START_NS, ts.serialize_cdr(static, "tf2_msgs/msg/TFMessage"))
        tick = 0  # 50 Hz ticks
        while written < size_bytes:
            ns = START_NS + tick * (10**9 // odom_hz)
            sec, nsec = divmod(ns, 10**9)
            a = w * tick / odom_hz
            x, y, yaw = RADIUS * math.cos(a), RADIUS * math.sin(a), a + math.pi / 2
            qz, qw = math.sin(yaw / 2), math.cos(yaw / 2)
            stamp_s.pack_into(odom_tpl, 4, sec, nsec)
            pose.pack_into(odom_tpl, odom_pose_at, x, y, 0.0, 0.0, 0.0, qz, qw)
            writer.write(c_odom, ns, bytes(odom_tpl))
            stamp_s.pack_into(tf_odom, 8, sec, nsec)
            pose.pack_into(tf_odom, tf_pose_at, x, y, 0.0, 0.0, 0.0, qz, qw)
            writer.write(c_tf, ns + 1000, bytes(tf_odom))
            stamp_s.pack_into(tf_map, 8, sec, nsec)
            writer.write(c_tf, ns + 2000, bytes(tf_map))
            written += len(odom_tpl) + len(tf_odom) + len(tf_map)
            counts["odom"] += 1
            counts["tf"] += 2
            if tick % (odom_hz // SCAN_HZ) == 0:
                k = tick // (odom_hz // SCAN_HZ)
                stamp_s.pack_into(scan_tpl, 4, sec, nsec)
                scan_tpl[ranges_at : ranges_at + 4 * BEAMS] = scans[k % lap_scans].tobytes()
                writer.write(c_scan, ns + 3000, bytes(scan_tpl))
                written += len(scan_tpl)
                counts["scan"] += 1
            tick += 1
    counts["payload_bytes"] = written
    return counts


_CHILD_RAW = """
import sys, time
from pathlib import Path
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
t = time.perf_counter(); n = 0; b = 0
with AnyReader([Path(sys.argv[1])], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
    deser = sys.argv[2] == "1"
    for c, ns, raw in r.messages():
        if deser:
            r.deserialize(raw, c.msgtype)
        n += 1; b += len(raw)
print(n, b, time.perf_counter() - t)
"""


def _child_rss(argv: list[str]) -> tuple[str, float, float]:
    """Run a child with os.wait4 so its own peak RSS is known; return (stdout, wall s, peak RSS MB)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = str(REPO) + os.pathsep + env.get("PYTHONPATH", "")
    out_path = Path(os.environ.get("TMPDIR", "/tmp")) / f"bench_bags_{os.getpid()}.out"
    with out_path.open("wb") as out, Path(os.devnull).open("wb") as devnull:
        start = time.perf_counter()
        proc = subprocess.Popen(argv, stdout=out, stderr=devnull, cwd=REPO, env=env)
        _pid, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    text = out_path.read_text()
    out_path.unlink()
    if proc.returncode not in (0, 1):
        raise SystemExit(f"child failed ({proc.returncode}): {' '.join(argv)}")
    return text, wall, usage.ru_maxrss / 1024.0


def main() -> int:
    """Generate (or reuse) the bag, run raw / baseline / check, print figures and ratios."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size-gb", type=float, default=1.0, help="payload size of the generated bag (default 1.0)")
    ap.add_argument("--dir", type=Path, default=Path("/tmp"), help="where the bag is generated (default /tmp)")
    ap.add_argument("--keep", action="store_true", help="keep the bag for the next run (default: delete it)")
    ap.add_argument(
        "--odom-hz",
        type=int,
        choices=[10, 20, 50],
        default=50,
        help="Odometry and TF rate (default 50; 10 makes the bag scan-heavy, rosbags' best case)",
    )
    args = ap.parse_args()
    size = int(args.size_gb * 1e9)
    bag = args.dir / f"mapkeeper-bench-bag-{size}-{args.odom_hz}hz-{BASE}"
    info = bag / "bench.json"
    if bag.exists() and not info.exists():
        shutil.rmtree(bag)
    try:
        if info.exists():
            counts = json.loads(info.read_text())
            print(f"reusing {bag}")
        else:
            t0 = time.perf_counter()
            counts = _generate(bag, size, args.odom_hz)
            info.write_text(json.dumps(counts))
            print(f"generated {bag} in {time.perf_counter() - t0:.1f} s")
        disk = sum(p.stat().st_size for p in bag.iterdir())
        print(
            f"bag: {disk / 1e9:.2f} GB on disk, payload {counts['payload_bytes'] / 1e9:.2f} GB; "
            f"{counts['scan']} LaserScan, {counts['odom']} Odometry, {counts['tf']} TF"
        )
        py = sys.executable
        results: dict[str, tuple[float, float]] = {}
        for name, deser in (("raw", "0"), ("baseline", "1")):
            out, wall, rss = _child_rss([py, "-c", _CHILD_RAW, str(bag), deser])
            n, nbytes, _inner = out.split()
            results[name] = (wall, rss)
            print(
                f"{name:9} rosbags {'deserialize' if deser == '1' else 'raw read   '}: {int(n)} msgs, "
                f"{wall:6.2f} s, {int(nbytes) / 1e6 / wall:7.1f} MB/s, peak RSS {rss:6.1f} MB"
            )
        out, wall, rss = _child_rss([py, "-m", "mapkeeper", "bag", "check", str(bag), "--json"])
        doc = json.loads(out)
        failed = ", ".join(c["name"] for c in doc["checks"] if c["status"] == "fail")
        results["check"] = (wall, rss)
        payload = counts["payload_bytes"]
        print(
            f"check    mapkeeper bag check   : {wall:6.2f} s, {payload / 1e6 / wall:7.1f} MB/s, peak RSS {rss:6.1f} MB"
            f" (failed: {failed or 'none'}; phantom comparisons {doc['phantom_comparisons']})"
        )
        ratio = results["baseline"][0] / wall
        verdict = Verdict("bench_bags")
        print(
            f"ratio check / baseline throughput: {ratio:.2f}x (target >= 0.6) "
            f"{verdict.at_least('throughput', ratio, 0.6)}"
        )
        print(f"check peak RSS: {rss:.0f} MB (target <= 300 MB) {verdict.at_most('peak RSS', rss, 300, ' MB')}")
        return verdict.finish()
    finally:
        if not args.keep and bag.exists():
            shutil.rmtree(bag)


if __name__ == "__main__":
    raise SystemExit(main())
