"""A real drive for the simulator-vs-real tests: the kept-map node mapping the synthetic room.

:func:`run_drive` starts map_and_localization_slam_toolbox_node with the rendered slam.yaml, drives
the synthetic robot (tests/ros/drive.py) along a path and, at given fractions of it, stands still,
waits for the graph to settle (graph_visualization comes every map_update_interval) and serializes
the graph: the snapshots are real 2.6.10 pairs with known node counts.
"""

from __future__ import annotations

import contextlib
import functools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tests.ros.drive import SyntheticRobot, waypoints_path
from tests.ros.robot import RenderedRobot
from tests.ros.rosutil import Probe, RosEnv, wait_until
from tests.ros.slam import RealSlam

# A loop through the synthetic room (drive.ROOM), clear of its boxes, back to the start.
LOOP = [(0.3, 0.0), (0.3, 3.0), (1.3, 3.3), (1.3, -2.5), (0.3, -2.5), (0.3, 0.0)]
SPEED = 0.4
TURN = 0.8
BEAMS = 360
START = (0.3, 0.0, math.pi / 2)


def measured(name: str, value: object) -> None:
    """A figure for the table in tests/ros/README.md (shown with pytest -s)."""
    print(f"MEASURED {name} {value}")


def standing(at: tuple[float, float, float] = START) -> Any:
    """A path that stays at one pose."""
    return lambda _t: at


@dataclass
class Drive:
    """A real kept-map node that drove a path, with graph snapshots taken on the way."""

    robot: RenderedRobot
    slam: RealSlam
    bot: SyntheticRobot
    snapshots: list[tuple[int, Path]] = field(default_factory=list)
    """(node markers at the time, serialized base path) taken while standing still."""


def _past(bot: SyntheticRobot, t: float) -> bool:
    return bot.elapsed() >= t


def _snapshot(d: Drive, tag: str) -> None:
    d.bot.paused = True
    try:
        d.slam.next_graph()  # nodes added before the pause are in the next message
        count = d.slam.node_count()
        base = d.robot.maps / f"snap-{tag}"
        assert d.slam.serialize(base) == 0
        d.snapshots.append((count, base))
    finally:
        d.bot.paused = False


@contextlib.contextmanager
def run_drive(
    ros: RosEnv, probe: Probe, robot: RenderedRobot, points: Sequence[tuple[float, float]], fractions: Sequence[float]
) -> Iterator[Drive]:
    """Drive ``points`` and snapshot the graph at each fraction of the path (1.0: after the end)."""
    path = waypoints_path(points, SPEED, TURN)
    slam = RealSlam.start(ros, probe, robot.out / "config" / "slam.yaml", cwd=robot.maps)
    bot = SyntheticRobot(probe.node, path, beams=BEAMS, range_max=8.0)
    d = Drive(robot, slam, bot)
    try:
        duration = float(path.duration)  # type: ignore[attr-defined]
        for k, at in enumerate(fractions):
            target = at * duration + (2.0 if at >= 1.0 else 0.0)
            wait_until(functools.partial(_past, bot, target), duration * 3 + 60, f"{at:.0%} of the path")
            _snapshot(d, f"{k}")
        yield d
    finally:
        bot.stop()
        slam.stop()
