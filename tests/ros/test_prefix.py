"""The built prefix itself: complete, built for the current inputs, and its runtime package list current."""

from __future__ import annotations

import json

import pytest

from scripts.ros import rosbuild
from tests.ros.rosutil import PREFIX, RosEnv

pytestmark = pytest.mark.ros


def test_prefix_is_complete_and_built_for_the_current_inputs(ros_env: RosEnv) -> None:
    assert rosbuild.check_prefix(PREFIX) == []
    recorded = json.loads((PREFIX / rosbuild.KEY_FILE).read_text())
    assert recorded["key"] == rosbuild.cache_key(rosbuild.verified_source_sha())
    assert recorded["packages"] >= 170


def test_every_installed_package_is_a_target_or_a_dependency(ros: RosEnv) -> None:
    out = ros.run(["ros2", "pkg", "list"])
    assert out.returncode == 0, out.stderr
    installed = set(out.stdout.split())
    assert set(rosbuild.TARGETS) <= installed
    assert not (installed & set(rosbuild.ignore_list()))


def test_committed_runtime_package_list_is_current(ros_env: RosEnv) -> None:
    """scripts/ros/runtime-debs.txt (for a lab robot's root tree) is what the prefix needs now."""
    assert sorted(rosbuild.runtime_debs(PREFIX)) == sorted(rosbuild.read_runtime_debs()), (
        "stale: run python3 scripts/ros/rosbuild.py runtime-debs"
    )
