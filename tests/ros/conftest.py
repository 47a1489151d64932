"""Fixtures of the real-ROS 2 stage (marker ``ros``; run with ``bash scripts/dev.sh ros``).

- ``ros_env`` (session): the ROS environment every process and the test process itself use: logs and
  ROS_HOME in a temporary folder, rmw_cyclonedds_cpp on loopback with a ROS_DOMAIN_ID no other session
  holds, CYCLONEDDS_URI allowing 200 participants. Skips with the reason when the prefix is absent or
  not sourced; fails instead under CI=true (the CI stage must have built it).
- ``probe`` (session): an rclpy node in the test process for graph queries, subscriptions and calls.
- ``ros`` (function) and ``module_ros`` (module): the session environment with their own scratch
  folder; every process started through them is torn down (whole process group) at their end.
- ``robot`` (module): the CURRENT render of specs/rosorin.yaml installed as its ament package
  (tests/ros/robot.py), with the example room's keepout mask as the live mask.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.helpers import need
from tests.ros.robot import RenderedRobot, render_robot
from tests.ros.rosutil import Probe, RosEnv, ros_environment, unavailable_reason, unique_domain


@pytest.fixture(scope="session")
def ros_env(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosEnv]:
    reason = unavailable_reason()
    need(reason is None, reason or "")
    tmp = tmp_path_factory.mktemp("ros")
    with unique_domain() as domain, pytest.MonkeyPatch.context() as mp:
        env = ros_environment(os.environ, tmp, domain)
        # rclpy.init() in this process reads the same variables
        for key in ("ROS_LOG_DIR", "ROS_HOME", "RMW_IMPLEMENTATION", "ROS_DOMAIN_ID", "ROS_LOCALHOST_ONLY"):
            mp.setenv(key, env[key])
        mp.setenv("CYCLONEDDS_URI", env["CYCLONEDDS_URI"])
        session = RosEnv(env=env, tmp=tmp, domain=domain)
        try:
            yield session
        finally:
            session.stop_all()
            # a ros2 CLI graph query may have started this domain's ros2 daemon, which detaches itself
            # (ros2cli daemon/daemonize.py) and would outlive the session
            session.run(["ros2", "daemon", "stop"], timeout=30)


@pytest.fixture(scope="session")
def probe(ros_env: RosEnv) -> Iterator[Probe]:
    p = Probe()
    try:
        yield p
    finally:
        p.close()


@pytest.fixture
def ros(ros_env: RosEnv, tmp_path: Path) -> Iterator[RosEnv]:
    """The session's environment with this test's own scratch folder; its processes die with it."""
    env = RosEnv(env=ros_env.env, tmp=tmp_path, domain=ros_env.domain)
    try:
        yield env
    finally:
        env.stop_all()


@pytest.fixture(scope="module")
def module_ros(ros_env: RosEnv, tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosEnv]:
    """As ``ros``, for a module's fixtures (a drive shared by the module's tests)."""
    env = RosEnv(env=ros_env.env, tmp=tmp_path_factory.mktemp("module"), domain=ros_env.domain)
    try:
        yield env
    finally:
        env.stop_all()


@pytest.fixture(scope="module")
def robot(tmp_path_factory: pytest.TempPathFactory) -> RenderedRobot:
    return render_robot(tmp_path_factory.mktemp("robot"))
