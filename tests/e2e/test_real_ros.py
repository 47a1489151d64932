"""The real ROS 2 stack on a lab robot (issue 11.6): deploy.yml, real slam_toolbox, the rclpy backend, Nav2.

One more robot joins the session's lab (:func:`scripts.lab.robotlab.add_ros_robot`): the lab's tree
plus the prefix's Debian run-time packages (scripts/ros/runtime-debs.txt, from Debian's mirror) and
the prefix scripts/ros/rosbuild.py built, at /opt/ros/humble. That is lab scaffolding: a real robot
has ROS 2 from apt, and the deploy never installs ROS. Its spec says ``supervisor_backend: ros2`` and
rmw_cyclonedds_cpp (the prefix's RMW), so the rendered supervisor unit has no ``--sim`` and every ROS
unit sources /opt/ros/humble/setup.bash (render.py ``paths["ros_setup"]``). Its own package's
base.launch.py, which the rendered base unit runs, starts the synthetic robot of tests/ros/drive.py
(TF odom -> base_link -> laser, /odom, /scan) inside the robot, where every node of the robot runs;
the ROS CLI runs there too (nsenter, the robot's network namespace: DDS never leaves the robot). The
five simulated robots of the session stay on ``--sim``.

deploy.yml runs on it alone (its own inventory, where it is the whole fleet); then the deployed units
are active and real: the slam_toolbox node has every rendered parameter (``ros2 param dump``), the
supervisor runs the rclpy backend and got its first mode call answered (READY, STATUS), and every Nav2
lifecycle node of the rendered nav.launch.py is active.

Needs the built prefix: when its cached tarball is absent the tests skip, except with CI=true, where
``rosbuild.py ensure`` builds it here (CI runs this stage before `dev.sh ros`; the build is cached
and happens once, whichever stage asks first).
"""

from __future__ import annotations

import ast
import json
import shlex
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from scripts.lab import robotlab
from tests.e2e.conftest import LabControl, PlayResult
from tests.helpers import IN_CI, REPO, need_root

RENDER_CACHE = REPO / ".cache" / "playbooks" / "render"
ROSBUILD = REPO / "scripts" / "ros" / "rosbuild.py"
UP_S = 180.0  # the deployed stack coming up on a loaded two-core machine (measured: about 5 s)


@pytest.fixture(scope="session")
def prefix_tarball() -> Path:
    """The built prefix's cached tarball (scripts/ros/rosbuild.py), for the current sources and patches.

    Absent: skipped with the command that builds it; with CI=true ``rosbuild.py ensure`` builds it
    (about 20 minutes cold on two cores), so this stage does not depend on `dev.sh ros` running first.
    """
    need_root()
    try:
        return robotlab.built_prefix_tarball()
    except robotlab.LabError as exc:
        if not IN_CI:
            pytest.skip(str(exc))
    proc = subprocess.run(
        ["/usr/bin/python3", str(ROSBUILD), "ensure"], capture_output=True, text=True, timeout=3600, check=False
    )
    assert proc.returncode == 0, f"rosbuild.py ensure: {proc.stderr[-4000:]}"
    return robotlab.built_prefix_tarball()


@dataclass
class RealRobot:
    """The real-ROS robot after its deploy."""

    lab: LabControl
    robot: robotlab.Robot
    deploy: PlayResult
    deploy_s: float
    up_s: float

    @property
    def name(self) -> str:
        return self.robot.name

    @property
    def render(self) -> Path:
        return RENDER_CACHE / self.name

    def resolved(self) -> dict[str, Any]:
        doc: dict[str, Any] = json.loads((self.render / "spec.resolved.json").read_text(encoding="utf-8"))
        return doc

    def ros2(self, args: str) -> subprocess.CompletedProcess[str]:
        """``ros2 ARGS`` inside the robot with the units' ROS environment (the spec's domain and RMW)."""
        spec = self.resolved()["spec"]["robot"]
        script = (
            f"export ROS_DOMAIN_ID={spec['ros_domain_id']} RMW_IMPLEMENTATION={spec['rmw_implementation']} "
            "ROS_LOG_DIR=/tmp/mklab-ros2-cli && . /opt/ros/humble/setup.sh && "
            f"exec timeout 60 ros2 {args}"
        )
        return self.lab.sh(self.name, f"bash -c {shlex.quote(script)}")

    def journal(self, unit: str) -> str:
        return self.lab.out(self.name, f"journalctl -u {unit} --no-pager -o cat")


def _until(what: str, check: Callable[[], str | None], timeout_s: float) -> float:
    """Poll ``check`` (None = done, else why not yet) until done; returns the seconds it took."""
    t0 = time.monotonic()
    why: str | None = "not tried"
    while time.monotonic() - t0 < timeout_s:
        why = check()
        if why is None:
            return time.monotonic() - t0
        time.sleep(1.0)
    raise AssertionError(f"{what} within {timeout_s:.0f} s: {why}")


def _units(resolved: dict[str, Any]) -> dict[str, str]:
    """The base, navigation and supervisor units of the robot's spec, by role."""
    return {
        k: f"{v}.service" for k, v in resolved["spec"]["services"].items() if k in ("base", "navigation", "supervisor")
    }


@pytest.fixture(scope="module")
def real(prefix_tarball: Path, lab: LabControl) -> Iterator[RealRobot]:
    """The real-ROS robot added to the session's lab and deployed with deploy.yml; navigation up."""
    t0 = time.monotonic()
    try:
        lab.lab, robot = robotlab.add_ros_robot(lab.lab, prefix_tarball)
    except robotlab.LabError as exc:
        pytest.fail(f"the real-ROS lab robot did not boot: {exc}")
    added_s = time.monotonic() - t0
    t1 = time.monotonic()
    deploy = lab.play("deploy.yml", inventory=robotlab.ros_inventory(lab.lab, robot.name))
    deploy_s = time.monotonic() - t1
    assert deploy.rc == 0, deploy.out[-6000:]
    found = RealRobot(lab, robot, deploy, deploy_s, 0.0)
    manager = _nav2_lifecycle(found)["manager"]

    def nav_active() -> str | None:
        r = found.ros2(f"service call /{manager}/is_active std_srvs/srv/Trigger")
        return None if "success=True" in r.stdout else (r.stdout + r.stderr)[-500:]

    found.up_s = _until("Nav2's lifecycle manager active", nav_active, UP_S)
    # The CLI's graph queries go to a ros2 daemon in the robot: without one each command spins twice for
    # discovery (ros2cli/node/direct.py DirectNode, for NodeStrategy and again for the call), seconds a call.
    # It is stopped after the tests: the container's shutdown would wait for it (it is in none of its units).
    started = found.ros2("daemon start")
    assert started.returncode == 0, started.stdout + started.stderr

    def listed() -> str | None:
        nodes = found.ros2("node list").stdout.split()
        return None if {"/slam_toolbox", f"/{manager}"} <= set(nodes) else f"ros2 node list: {nodes}"

    _until("the ros2 daemon listing slam_toolbox and Nav2", listed, 60.0)
    print(
        f"\nreal-ROS robot: booted in {added_s:.1f} s, deployed in {deploy_s:.1f} s, Nav2 active {found.up_s:.1f} s on"
    )
    try:
        yield found
    finally:
        found.ros2("daemon stop")


def _nav2_lifecycle(real: RealRobot) -> dict[str, Any]:
    """The lifecycle manager and the node names the rendered nav.launch.py gives it (its NAV2_LIFECYCLE)."""
    text = (real.render / "launch" / "nav.launch.py").read_text(encoding="utf-8")
    for node in ast.parse(text).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "NAV2_LIFECYCLE" for t in node.targets
        ):
            names: list[str] = ast.literal_eval(node.value)["node_names"]
            assert "name='lifecycle_manager_navigation'" in text
            return {"manager": "lifecycle_manager_navigation", "node_names": names}
    raise AssertionError("the rendered nav.launch.py has no NAV2_LIFECYCLE")


def test_the_deploy_installs_and_starts_the_real_stack(real: RealRobot) -> None:
    name, lab = real.name, real.lab
    assert real.deploy.failed(name) == 0 and real.deploy.changed(name) > 0
    # the lab's real prefix, not the FAKE ROS of the simulated robots
    lab.out(name, "test -f /opt/ros/humble/MAPKEEPER-LAB-REAL-ROS && test ! -e /opt/ros/humble/MAPKEEPER-LAB-FAKE-ROS")
    units = _units(real.resolved())
    assert lab.active(name, list(units.values())) == ["active"] * 3
    for unit in (units["base"], units["navigation"]):
        start = lab.out(name, f"systemctl show {unit} -p ExecStart --value")
        assert "source /opt/ros/humble/setup.bash" in start, start
    procs = lab.out(name, "ps -e -ww -o args")
    assert "/opt/ros/humble/lib/slam_toolbox/map_and_localization_slam_toolbox_node" in procs, procs
    assert "/opt/ros/humble/lib/nav2_controller/controller_server" in procs, procs
    assert "-m rosorin_base.lab_base" in procs  # the robot's own base.launch.py, built by the deploy's colcon
    # every path the rendered launch files open is there
    resolved = real.resolved()
    opens = resolved["launch_opens"]
    assert opens and all(p.startswith(f"{real.robot.home}/ros2_ws/src/") for p in opens)
    for path in opens:
        lab.out(name, f"test -f {path}")
    # and the running nodes read the deployed files: launch_ros hands a parameter file over as
    # `--params-file PATH` (launch_ros/actions/node.py:437-440); the keepout one only with a mask (none here)
    dest = {e["rel"]: e["dest"] for e in resolved["install"]}
    for rel in ("config/slam.yaml", "config/nav2.yaml"):
        assert f"--params-file {dest[rel]}" in procs, (rel, procs)


def test_slam_toolbox_runs_with_the_rendered_parameters(real: RealRobot) -> None:
    resolved = real.resolved()
    slam_yaml = next(e["dest"] for e in resolved["install"] if e["rel"] == "config/slam.yaml")
    rendered = yaml.safe_load(real.lab.out(real.name, f"cat {slam_yaml}"))["slam_toolbox"]["ros__parameters"]
    # nav.launch.py passes the kept-map parameters after slam.yaml (rendered from slam.kept_map_parameters)
    expected = {**rendered, **{k: v["value"] for k, v in resolved["spec"]["slam"]["kept_map_parameters"].items()}}
    dump = real.ros2("param dump /slam_toolbox")
    assert dump.returncode == 0, dump.stdout + dump.stderr
    declared = yaml.safe_load(dump.stdout)["/slam_toolbox"]["ros__parameters"]
    # stack_size_to_use is read by main() on a temporary node and never declared on the running one
    # (slam_toolbox 2.6.10 src/experimental/slam_toolbox_map_and_localization_node.cpp); main() logs it.
    stack = expected.pop("stack_size_to_use")
    assert f"Node using stack size {stack}" in real.journal(_units(resolved)["navigation"])
    wrong = {
        k: (v, declared.get(k, "not declared"))
        for k, v in expected.items()
        if k not in declared or type(declared[k]) is not type(v) or declared[k] != v
    }
    assert wrong == {}, wrong
    # max_laser_range is declared at the first scan (src/laser_utils.cpp:145): the synthetic base's scans arrive
    got = real.ros2("param get /slam_toolbox max_laser_range")
    assert got.stdout.strip() == f"Double value is: {expected['max_laser_range']}", got.stdout + got.stderr


def test_the_supervisor_runs_the_rclpy_backend_against_the_real_node(real: RealRobot) -> None:
    name, lab = real.name, real.lab
    unit = _units(real.resolved())["supervisor"]
    start = lab.out(name, f"systemctl show {unit} -p ExecStart --value")
    assert "supervise" in start and "--sim" not in start, start
    journal = real.journal(unit)
    assert f"robot {name}," in journal and "backend ros2, notify via systemd-python" in journal, journal
    # READY=1 comes only after slam_toolbox answered the first mode call (set_localization_mode)
    assert "slam_toolbox: localization only" in journal, journal
    assert lab.out(name, f"systemctl show {unit} -p StatusText --value") == "no map, localization"
    pid = lab.out(name, f"systemctl show {unit} -p MainPID --value")
    maps = lab.out(name, f"cat /proc/{pid}/maps")
    rclpy = [line.split()[-1] for line in maps.splitlines() if "/rclpy/_rclpy_pybind11" in line]
    assert rclpy and rclpy[0].startswith("/opt/ros/humble/"), "the supervisor did not load the prefix's rclpy"


def test_navigation_comes_up_every_nav2_lifecycle_node_active(real: RealRobot) -> None:
    nav2 = _nav2_lifecycle(real)
    names = real.ros2(f"param get /{nav2['manager']} node_names")
    assert names.stdout.strip() == f"String values are: {nav2['node_names']}", names.stdout + names.stderr
    states = real.ros2("lifecycle get")
    assert states.returncode == 0, states.stdout + states.stderr
    got = dict(line.split(": ", 1) for line in states.stdout.splitlines() if ": " in line)
    # the managed servers, and the costmaps in the controller's and the planner's processes
    want = [f"/{n}" for n in nav2["node_names"]] + ["/global_costmap/global_costmap", "/local_costmap/local_costmap"]
    assert {n: got.get(n) for n in want} == dict.fromkeys(want, "active [3]"), states.stdout
