"""Replay a recorded drive to the real nodes: its messages as they were recorded, with /clock.

``python -m tests.ros.bagreplay BAG [--rate R] [--skip TOPIC]... [--start S] [--duration D]`` (its own
process, so the test process's GIL never delays a scan). The bag is read with rosbags (Humble
typestore: a Foxy bag carries no message definitions) and each message is published as the CDR bytes
it was recorded as (rclpy humble rclpy/publisher.py ``publish`` takes ``bytes``: publish_raw), so
nothing is re-encoded. /clock (rosgraph_msgs/Clock) advances with the bag's time at ``rate`` times
wall time, every 10 ms and before each message, so nodes run with ``use_sim_time:=true`` see the
drive's own time. /tf_static is offered TRANSIENT_LOCAL (a late subscriber still gets it), as
rosbag2 does for it; everything else RELIABLE + VOLATILE.

A bag recorded without /tf (the fuse TurtleBot3 bag: /odom, /scan, /imu only) gets it made from what it
has, as robot_state_publisher and the base driver would on the robot: ``--odom-tf`` publishes each /odom
message's pose as the odom -> base transform on /tf (header and child frame of the message), and
``--static-tf PARENT CHILD X Y Z`` puts fixed transforms (the robot's description) on /tf_static.

The process prints ``REPLAY start`` once its publishers exist, ``REPLAY done`` after the last message,
and then keeps /clock running (a node's timers on sim time go on) until it is stopped.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

CLOCK_PERIOD_S = 0.01


def read_bag(
    bag: Path, skip: set[str], odom_tf: bool = False
) -> tuple[list[tuple[int, str, bytes | Any]], dict[str, str]]:
    """(bag time ns, topic, CDR bytes) in time order, and topic -> message type; with ``odom_tf`` also
    (time, "/tf", the rosbags-decoded Odometry) after each /odom message, to be turned into a transform."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: list[tuple[int, str, bytes | Any]] = []
    types: dict[str, str] = {}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic not in skip]
        for c in conns:
            types[c.topic] = c.msgtype
        for c, t, raw in reader.messages(connections=conns):
            out.append((t, c.topic, bytes(raw)))
            if odom_tf and c.topic == "/odom":
                out.append((t, "/tf", reader.deserialize(raw, c.msgtype)))
    out.sort(key=lambda m: m[0])
    return out, types


def _transform(stamp: Any, parent: str, child: str, xyz: tuple[float, float, float], quat: Any) -> Any:
    """A geometry_msgs TransformStamped (rclpy types)."""
    from geometry_msgs.msg import TransformStamped

    tr = TransformStamped()
    tr.header.stamp = stamp
    tr.header.frame_id = parent
    tr.child_frame_id = child
    tr.transform.translation.x, tr.transform.translation.y, tr.transform.translation.z = xyz
    r = tr.transform.rotation
    r.x, r.y, r.z, r.w = quat
    return tr


def _msg_class(msgtype: str) -> Any:
    import importlib

    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path)
    ap.add_argument("--rate", type=float, default=1.0, help="bag seconds per wall second (default 1)")
    ap.add_argument("--skip", action="append", default=[], help="a topic not to publish (repeatable)")
    ap.add_argument("--start", type=float, default=0.0, help="bag seconds to skip at the start")
    ap.add_argument("--duration", type=float, default=None, help="bag seconds to replay (default: all)")
    ap.add_argument("--odom-tf", action="store_true", help="publish each /odom pose on /tf (see above)")
    ap.add_argument(
        "--static-tf", nargs=5, action="append", default=[], metavar=("PARENT", "CHILD", "X", "Y", "Z"),
        help="a fixed transform on /tf_static (repeatable)",
    )  # fmt: skip
    args = ap.parse_args(argv)

    import rclpy
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    clock_type, time_type = _msg_class("rosgraph_msgs/msg/Clock"), _msg_class("builtin_interfaces/msg/Time")

    messages, types = read_bag(args.bag, set(args.skip), args.odom_tf)
    t0 = messages[0][0] + int(args.start * 1e9)
    t_end = messages[-1][0] if args.duration is None else t0 + int(args.duration * 1e9)
    # /tf_static is recorded once, at the start: a replay from later on still needs it (first)
    messages = [m for m in messages if m[1] == "/tf_static"] + [
        m for m in messages if t0 <= m[0] <= t_end and m[1] != "/tf_static"
    ]

    # SIGINT stays Python's KeyboardInterrupt (rclpy's own handler would invalidate the context under us)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bag_replay")
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    volatile = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
    pubs = {
        topic: node.create_publisher(_msg_class(mt), topic, latched if topic == "/tf_static" else volatile)
        for topic, mt in types.items()
    }
    clock = node.create_publisher(clock_type, "/clock", QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
    tf_type = _msg_class("tf2_msgs/msg/TFMessage")
    if args.odom_tf:
        pubs["/tf"] = node.create_publisher(tf_type, "/tf", volatile)
    if args.static_tf:
        static = node.create_publisher(tf_type, "/tf_static", latched)
        t_start = time_type(sec=t0 // 1_000_000_000, nanosec=t0 % 1_000_000_000)
        fixed = [(p, c, (float(x), float(y), float(z))) for p, c, x, y, z in args.static_tf]
        static.publish(
            tf_type(transforms=[_transform(t_start, p, c, xyz, (0.0, 0.0, 0.0, 1.0)) for p, c, xyz in fixed])
        )

    def odom_transform(odom: Any) -> Any:
        st, pose = odom.header.stamp, odom.pose.pose
        stamp = time_type(sec=st.sec, nanosec=st.nanosec)
        q, v = pose.orientation, pose.position
        tr = _transform(stamp, odom.header.frame_id, odom.child_frame_id, (v.x, v.y, v.z), (q.x, q.y, q.z, q.w))
        return tf_type(transforms=[tr])

    def tick(bag_ns: int) -> None:
        stamp = time_type(sec=bag_ns // 1_000_000_000, nanosec=bag_ns % 1_000_000_000)
        clock.publish(clock_type(clock=stamp))

    def bag_now(wall0: float) -> int:
        return t0 + int((time.monotonic() - wall0) * args.rate * 1e9)

    time.sleep(1.0)  # discovery: let the subscribers match before the first message
    print("REPLAY start", flush=True)
    wall0 = time.monotonic()
    try:
        for recorded, topic, raw in messages:
            t = max(recorded, t0)
            while (now := bag_now(wall0)) < t:
                tick(now)
                time.sleep(min(CLOCK_PERIOD_S, (t - now) / 1e9 / args.rate))
            tick(t)
            pubs[topic].publish(raw if isinstance(raw, bytes) else odom_transform(raw))
        print("REPLAY done", flush=True)
        while True:
            tick(bag_now(wall0))
            time.sleep(CLOCK_PERIOD_S)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
