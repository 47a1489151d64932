"""Smoke tests of the built ROS 2 Humble prefix: DDS between processes, services, ros2 launch.

What the later tests rely on, checked first and alone: a TRANSIENT_LOCAL publisher latches its last
message for a subscriber that comes later (rclpy qos.py DurabilityPolicy; the /map contract), a service
in one process answers ``ros2 service call`` in another, and ``ros2 launch`` starts a launch_ros Node.
"""

from __future__ import annotations

import time

import pytest

from tests.ros.rosutil import PREFIX, Probe, RosEnv

pytestmark = pytest.mark.ros


def _latched() -> object:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=1,
        history=HistoryPolicy.KEEP_LAST,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def test_rmw_is_cyclonedds(ros: RosEnv, probe: Probe) -> None:
    """The prefix has rmw_cyclonedds_cpp and the CLI reports it (FIELD_NOTES: it may silently skip itself)."""
    assert (PREFIX / "lib" / "librmw_cyclonedds_cpp.so").is_file()
    import rclpy.utilities

    assert rclpy.utilities.get_rmw_implementation_identifier() == "rmw_cyclonedds_cpp"
    out = ros.run(["ros2", "node", "list", "--no-daemon"])
    assert out.returncode == 0, out.stderr
    assert "/mapkeeper_test_probe" in out.stdout.split()


def test_transient_local_reaches_a_late_subscriber_in_another_process(ros: RosEnv, probe: Probe) -> None:
    """A latched String published by the test process is received by `ros2 topic echo` started 3 s later."""
    from std_msgs.msg import String

    pub = probe.node.create_publisher(String, "/mk_smoke_latched", _latched())
    try:
        pub.publish(String(data="latched-hello"))
        time.sleep(3.0)
        out = ros.run(
            [
                "ros2",
                "topic",
                "echo",
                "--once",
                "--qos-durability",
                "transient_local",
                "--qos-reliability",
                "reliable",
                "/mk_smoke_latched",
                "std_msgs/msg/String",
            ],
            timeout=60,
        )
        assert out.returncode == 0, out.stderr
        assert "data: latched-hello" in out.stdout
    finally:
        probe.node.destroy_publisher(pub)


def test_late_rclpy_subscriber_gets_the_latched_message_of_a_cli_publisher(ros: RosEnv, probe: Probe) -> None:
    from std_msgs.msg import String

    pub = ros.start(
        [
            "ros2",
            "topic",
            "pub",
            "--qos-durability",
            "transient_local",
            "--qos-reliability",
            "reliable",
            "--once",
            "--keep-alive",
            "60",
            "/mk_smoke_cli_latched",
            "std_msgs/msg/String",
            "{data: from-cli}",
        ],
        "topic-pub",
    )
    probe.wait_publisher("/mk_smoke_cli_latched")
    time.sleep(2.0)  # published and gone by the time we subscribe
    inbox = probe.subscribe(String, "/mk_smoke_cli_latched", _latched())
    try:
        (msg,) = inbox.wait(1, timeout=20, what="latched String")
        assert msg.data == "from-cli"
    finally:
        inbox.unsubscribe()
        pub.stop()


def test_service_in_the_test_process_answers_ros2_service_call(ros: RosEnv, probe: Probe) -> None:
    from std_srvs.srv import SetBool

    calls: list[bool] = []

    def handle(req: object, resp: object) -> object:
        calls.append(req.data)  # type: ignore[attr-defined]
        resp.success = True  # type: ignore[attr-defined]
        resp.message = f"got {req.data}"  # type: ignore[attr-defined]
        return resp

    srv = probe.node.create_service(SetBool, "/mk_smoke_setbool", handle)
    try:
        out = ros.run(["ros2", "service", "call", "/mk_smoke_setbool", "std_srvs/srv/SetBool", "{data: true}"])
        assert out.returncode == 0, out.stderr
        assert "success=True" in out.stdout and "got True" in out.stdout
        assert calls == [True]
    finally:
        probe.node.destroy_service(srv)


def test_ros2_launch_starts_a_node_and_tears_its_group_down(ros: RosEnv, probe: Probe) -> None:
    """A launch_ros Node (tf2_ros static_transform_publisher) comes up under `ros2 launch`; SIGINT stops it."""
    from tf2_msgs.msg import TFMessage

    launch = ros.tmp / "trivial.launch.py"
    launch.write_text(
        "from launch import LaunchDescription\n"
        "from launch_ros.actions import Node\n\n\n"
        "def generate_launch_description():\n"
        "    return LaunchDescription([Node(package='tf2_ros', executable='static_transform_publisher',\n"
        "        name='mk_smoke_static', arguments=['--x', '1.5', '--frame-id', 'mk_a',\n"
        "        '--child-frame-id', 'mk_b'])])\n"
    )
    proc = ros.start(["ros2", "launch", str(launch)], "launch")
    inbox = probe.subscribe(TFMessage, "/tf_static", _latched())
    try:
        msg = inbox.wait_for(
            lambda m: any(t.child_frame_id == "mk_b" for t in m.transforms), timeout=30, what="/tf_static mk_a->mk_b"
        )
        (t,) = [t for t in msg.transforms if t.child_frame_id == "mk_b"]
        assert t.header.frame_id == "mk_a"
        assert t.transform.translation.x == pytest.approx(1.5)
        probe.wait_node("/mk_smoke_static")
    finally:
        inbox.unsubscribe()
    code = proc.stop()
    assert not proc.alive()
    assert code == 0, proc.log()
