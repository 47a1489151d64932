"""A real slam_toolbox 2.6.10 node under test: started with the rendered slam.yaml, called through rclpy.

Service and topic names and types are those of slam_toolbox 2.6.10: src/slam_toolbox_common.cpp
setROSInterfaces (serialize_map, deserialize_map, /map TRANSIENT_LOCAL, pose), src/map_saver.cpp
(save_map, which runs ``ros2 run nav2_map_server map_saver_cli -f NAME``), src/loop_closure_assistant.cpp
(graph_visualization), src/experimental/slam_toolbox_map_and_localization.cpp (set_localization_mode).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tests.ros.rosutil import Inbox, Probe, RosEnv, RosProcess

NODE = "/slam_toolbox"
DELETEALL = 3  # visualization_msgs/msg/Marker DELETEALL
SPHERE = 2
LINE_LIST = 5


def node_markers(msg: Any) -> list[Any]:
    """The node markers of a graph_visualization MarkerArray (ns slam_toolbox)."""
    return [m for m in msg.markers if m.ns == "slam_toolbox"]


@dataclass
class RealSlam:
    """One slam_toolbox process named /slam_toolbox and the probe subscriptions the tests read."""

    probe: Probe
    proc: RosProcess
    graph: Inbox
    executable: str

    @classmethod
    def start(
        cls,
        ros: RosEnv,
        probe: Probe,
        params_file: Path,
        *,
        executable: str = "map_and_localization_slam_toolbox_node",
        params: dict[str, str] | None = None,
        cwd: Path | None = None,
    ) -> RealSlam:
        from visualization_msgs.msg import MarkerArray

        argv: list[str | os.PathLike[str]] = [
            "ros2",
            "run",
            "slam_toolbox",
            executable,
            "--ros-args",
            "-r",
            "__node:=slam_toolbox",
            "--params-file",
            params_file,
        ]
        for k, v in (params or {}).items():
            argv += ["-p", f"{k}:={v}"]
        graph = probe.subscribe(MarkerArray, f"{NODE}/graph_visualization", 10)
        proc = ros.start(argv, executable, cwd=cwd)
        from slam_toolbox.srv import DeserializePoseGraph

        probe.wait_service(f"{NODE}/deserialize_map", timeout=40, srv_type=DeserializePoseGraph)
        return cls(probe, proc, graph, executable)

    def stop(self) -> None:
        self.graph.unsubscribe()
        self.proc.stop()
        self.probe.wait_gone({NODE})

    # ----------------------------------------------------------------------------------- services

    def set_localization_mode(self, localization: bool) -> Any:
        from std_srvs.srv import SetBool

        return self.probe.call(SetBool, f"{NODE}/set_localization_mode", SetBool.Request(data=localization))

    def serialize(self, filename: Path | str) -> int:
        from slam_toolbox.srv import SerializePoseGraph

        res = self.probe.call(
            SerializePoseGraph, f"{NODE}/serialize_map", SerializePoseGraph.Request(filename=str(filename)), 60
        )
        return int(res.result)

    def deserialize(self, filename: Path | str, match_type: int, pose: tuple[float, float, float]) -> Any:
        from geometry_msgs.msg import Pose2D
        from slam_toolbox.srv import DeserializePoseGraph

        req = DeserializePoseGraph.Request()
        req.filename = str(filename)
        req.match_type = match_type
        req.initial_pose = Pose2D(x=pose[0], y=pose[1], theta=pose[2])
        return self.probe.call(DeserializePoseGraph, f"{NODE}/deserialize_map", req, 60)

    def save_map(self, name: Path | str) -> int:
        from slam_toolbox.srv import SaveMap
        from std_msgs.msg import String

        req = SaveMap.Request()
        req.name = String(data=str(name))
        return int(self.probe.call(SaveMap, f"{NODE}/save_map", req, 60).result)

    # ------------------------------------------------------------------------------------- graph

    def next_graph(self, timeout: float = 20.0) -> Any:
        """The next graph_visualization message published after now."""
        seen = len(self.graph.items)
        msgs = self.graph.wait(seen + 1, timeout=timeout, what="graph_visualization")
        return msgs[-1]

    def node_count(self, timeout: float = 20.0) -> int:
        """Node markers of the next graph_visualization message."""
        return len(node_markers(self.next_graph(timeout)))

    def has_service(self, name: str) -> bool:
        """Whether the node serves /slam_toolbox/NAME now."""
        return self.probe.offers(NODE, name)
