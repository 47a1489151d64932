"""Nav2 humble pieces for the real-ROS tests: static TF, a map_server under a lifecycle manager, params.

nav2_bringup's humble navigation_launch.py rewrites its params file with use_sim_time from its launch
argument (default 'false'; nav2_common RewrittenYaml); :func:`bringup_params` does the same for the
nodes these tests start by hand, so that they run on wall time like the launch file's.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import yaml

from tests.ros.rosutil import PREFIX, Probe, RosEnv, RosProcess, wait_until

NAV2_PARAMS = PREFIX / "share" / "nav2_bringup" / "params" / "nav2_params.yaml"
NAVIGATION_LAUNCH = PREFIX / "share" / "nav2_bringup" / "launch" / "navigation_launch.py"
ACTIVE = 3  # lifecycle_msgs/msg/State PRIMARY_STATE_ACTIVE


def static_tf(ros: RosEnv, parent: str, child: str, x: float = 0.0, y: float = 0.0) -> RosProcess:
    return ros.start(
        [
            "ros2",
            "run",
            "tf2_ros",
            "static_transform_publisher",
            "--x",
            str(x),
            "--y",
            str(y),
            "--frame-id",
            parent,
            "--child-frame-id",
            child,
        ],
        f"tf-{parent}-{child}",
    )


def lifecycle_manager(ros: RosEnv, name: str, nodes: list[str]) -> RosProcess:
    """nav2_lifecycle_manager with autostart: configures and activates ``nodes`` in order."""
    return ros.start(
        [
            "ros2",
            "run",
            "nav2_lifecycle_manager",
            "lifecycle_manager",
            "--ros-args",
            "-r",
            f"__node:={name}",
            "-p",
            "autostart:=true",
            "-p",
            f"node_names:=[{', '.join(repr(n) for n in nodes)}]",
        ],
        name,
    )


def map_server(ros: RosEnv, yaml_filename: Path, *, name: str = "map_server", topic: str = "map") -> RosProcess:
    return ros.start(
        [
            "ros2",
            "run",
            "nav2_map_server",
            "map_server",
            "--ros-args",
            "-r",
            f"__node:={name}",
            "-p",
            f"yaml_filename:={yaml_filename}",
            "-p",
            f"topic_name:={topic}",
        ],
        name,
    )


def bringup_params(tmp: Path, *, extra: dict[str, Any] | None = None) -> Path:
    """nav2_bringup's default nav2_params.yaml with use_sim_time false (as navigation_launch.py does)."""
    data = yaml.safe_load(NAV2_PARAMS.read_text())

    def rewrite(node: Any) -> None:
        if isinstance(node, dict):
            for key, value in node.items():
                if key == "use_sim_time":
                    node[key] = False
                else:
                    rewrite(value)

    rewrite(data)
    for key, value in (extra or {}).items():
        data[key] = value
    out = tmp / "nav2_params.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def is_active(probe: Probe, node: str) -> bool:
    """Whether a lifecycle node reports ACTIVE (False while it is absent or does not answer yet)."""
    from lifecycle_msgs.srv import GetState

    if not probe.offers(node, "get_state"):
        return False
    try:
        state = probe.call(GetState, f"{node}/get_state", GetState.Request(), timeout=10).current_state
    except AssertionError:
        return False
    return int(state.id) == ACTIVE


def wait_active(probe: Probe, nodes: list[str], timeout: float = 60.0) -> None:
    for node in nodes:
        wait_until(functools.partial(is_active, probe, node), timeout, f"{node} active", period=0.5)
