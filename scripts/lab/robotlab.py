"""The robot lab: real systemd robots (systemd-nspawn) in network namespaces, reached over real SSH.

Test scaffolding for the playbooks' end-to-end tests and the deploy benchmark; nothing here is
part of the product. Run as root on Debian 12 (FIELD_NOTES.md, "Test setups that work here"):

    python3 scripts/lab/robotlab.py rootfs            build or restore the cached root tree
    python3 scripts/lab/robotlab.py up --robots 5     boot five robots (up to 20), print where their inventory is
    python3 scripts/lab/robotlab.py up --real-ros     one robot, and one more running the real ROS 2 prefix
    python3 scripts/lab/robotlab.py ssh NAME [CMD]    a shell on a robot (pinned host key)
    python3 scripts/lab/robotlab.py down              tear everything down (safe to rerun after a crash)

Layout of one lab (all names start with ``mklab``, so a crashed lab is found and removed by prefix):

- a hub network namespace ``mklab-hub`` holding the bridge ``mklab0`` (10.200.0.1/24); the
  controller (ansible-playbook, ssh) runs inside it (:func:`controller_argv`), so no address or route
  is ever added to the host's own namespace and the namespaces have no route out;
- per robot a namespace ``mklab-<name>`` with ``eth0`` = 10.200.0.<11+i>/24, the other end of its
  veth pair enslaved to the bridge;
- per robot a booted ``systemd-nspawn --volatile=overlay`` container of one shared, read-only root
  tree (all writes go to a tmpfs: every lab run starts from the same clean robots). A per-robot
  folder is bound read-only at /mklab; the tree's ``mklab-setup.service`` (before sshd) creates the
  robot user with passwordless sudo, installs the lab's authorized key and the robot's host keys,
  which the controller pins in a known_hosts file (StrictHostKeyChecking=yes).

The root tree: debootstrap bookworm (minbase) from the mirror this machine's apt uses, with systemd,
sshd, python3 (+ venv, systemd, numpy, PIL, yaml: the system packages mapkeeper's venv uses
through --system-site-packages, like the robots' distro packages), cached as a zstd tarball under
/var/cache/mapkeeper-lab/ and restored in about a second. It also carries a FAKE ROS 2 install
(/opt/ros/humble: setup.bash and a ``ros2`` that only sleeps) so the navigation units have something
to run; it is clearly marked and lives only in this test tree.

A robot with the REAL ROS 2 (:func:`add_ros_robot`, issue 11.6) joins a booted lab from a tree of its
own: the lab's tree plus the prefix's Debian run-time packages (scripts/ros/runtime-debs.txt) and
Debian's colcon, apt-get installed from the same mirror and cached as /var/cache/mapkeeper-lab/rostree-*,
with the prefix scripts/ros/rosbuild.py built unpacked at /opt/ros/humble. Real robots get ROS 2 from
apt; the deploy never installs ROS on a robot, only this lab scaffolding does. Its spec has the rclpy
backend and CycloneDDS; its package's base.launch.py runs the synthetic robot of tests/ros/drive.py.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import functools
import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

__all__ = [
    "LAB_DIR",
    "PREFIX",
    "Lab",
    "LabError",
    "Robot",
    "add_ros_robot",
    "boot",
    "built_prefix_tarball",
    "controller_argv",
    "ensure_rootfs",
    "ensure_ros_rootfs",
    "load_lab",
    "make_spec",
    "ros_inventory",
    "teardown",
]

PREFIX = "mklab"
MAX_ROBOTS = 20
HUB = f"{PREFIX}-hub"
BRIDGE = f"{PREFIX}0"
SUBNET = "10.200.0"
HUB_ADDR = f"{SUBNET}.1"
SUITE = "bookworm"
CACHE_DIR = Path(os.environ.get("MAPKEEPER_LAB_CACHE", "/var/cache/mapkeeper-lab"))
LAB_DIR = Path(os.environ.get("MAPKEEPER_LAB_DIR", "/dev/shm/mapkeeper-lab"))
LOCK_PATH = Path(os.environ.get("MAPKEEPER_LAB_LOCK", "/run/mapkeeper-lab.lock"))
LOCK_FD_ENV = "MAPKEEPER_LAB_LOCK_FD"  # a parent holding the lab lock hands its descriptor down by this
PROPAGATE = Path("/run/systemd/nspawn/propagate")
REPO = Path(__file__).resolve().parents[2]

# What the robots' distro gives mapkeeper's venv (--system-site-packages: numpy, scipy, PIL, yaml and
# systemd, as Ubuntu 22.04's python3-* packages do on the robots) plus what a booted, SSH-reachable systemd
# host needs. `sudo` and `iproute2` are also held (apt-mark hold) as the lab's stand-ins for the robots'
# held L4T packages, which no playbook may touch. A tree with more packages: ensure_rootfs(packages=...)
# (or `robotlab.py rootfs --package NAME ...`); the package list is part of the cache key.
PACKAGES = (
    "systemd",
    "systemd-sysv",
    "dbus",
    "python3",
    "python3-venv",
    "python3-systemd",
    "python3-numpy",
    "python3-scipy",
    "python3-pil",
    "python3-yaml",
    "openssh-server",
    "iproute2",
    "sudo",
)
HELD = ("sudo", "iproute2")
KEEP_TREES = 3  # cached root trees (one per package list) kept in CACHE_DIR
TREE_VERSION = "5"  # bump when the customisation below changes: it is part of the cache key

SETUP_SCRIPT = r"""#!/bin/sh
# mapkeeper robot lab (TEST SCAFFOLDING): per-robot identity from /mklab, bound read-only by the lab.
set -eu
. /mklab/robot.env
install -m 600 /mklab/ssh_host_ed25519_key /etc/ssh/ssh_host_ed25519_key
install -m 644 /mklab/ssh_host_ed25519_key.pub /etc/ssh/ssh_host_ed25519_key.pub
if ! id "$ROBOT_USER" >/dev/null 2>&1; then
  mkdir -p "$(dirname "$ROBOT_HOME")"
  useradd --create-home --home-dir "$ROBOT_HOME" --shell /bin/bash "$ROBOT_USER"
fi
install -d -m 700 -o "$ROBOT_USER" -g "$ROBOT_USER" "$ROBOT_HOME/.ssh"
install -m 600 -o "$ROBOT_USER" -g "$ROBOT_USER" /mklab/authorized_keys "$ROBOT_HOME/.ssh/authorized_keys"
echo "$ROBOT_USER ALL=(ALL) NOPASSWD:ALL" > /etc/sudoers.d/mklab-robot
grep -q " $(hostname)\$" /etc/hosts || echo "127.0.1.1 $(hostname)" >> /etc/hosts
chmod 440 /etc/sudoers.d/mklab-robot
# The robot's own colcon workspace (hand-written package files, no mapkeeper header), as on a real robot.
if [ -d /mklab/workspace ] && [ ! -e "$ROBOT_HOME/ros2_ws" ]; then
  cp -r /mklab/workspace "$ROBOT_HOME/ros2_ws"
  chown -R "$ROBOT_USER:$ROBOT_USER" "$ROBOT_HOME/ros2_ws"
fi
"""

SETUP_UNIT = """\
# mapkeeper robot lab (TEST SCAFFOLDING): gives this container its robot user and SSH identity.
[Unit]
Description=mapkeeper lab: robot identity from /mklab
Before=ssh.service
ConditionPathExists=/mklab/setup.sh

[Service]
Type=oneshot
ExecStart=/bin/sh /mklab/setup.sh
RemainAfterExit=yes

[Install]
WantedBy=multi-user.target
"""

SSHD_CONF = """\
# mapkeeper robot lab: key-only logins with the one host key the controller pins.
HostKey /etc/ssh/ssh_host_ed25519_key
PasswordAuthentication no
KbdInteractiveAuthentication no
UseDNS no
"""

FAKE_SETUP_BASH = """\
# FAKE ROS 2 Humble install of the mapkeeper robot lab (TEST SCAFFOLDING, not ROS).
# It exists so the navigation units of the test robots have something to run; the product never
# ships or relies on it.
export ROS_DISTRO=humble
export MAPKEEPER_LAB_FAKE_ROS=1
case ":$PATH:" in *:/opt/ros/humble/bin:*) ;; *) export PATH=/opt/ros/humble/bin:$PATH ;; esac
"""

FAKE_ROS2 = """\
#!/bin/sh
# FAKE `ros2` of the mapkeeper robot lab (TEST SCAFFOLDING): logs its arguments, then sleeps until
# stopped, so a unit running `ros2 launch ...` stays active like the real one. The sleep is the main
# process itself, so the unit's KillSignal (SIGINT, as `ros2 launch` wants) ends it at once.
echo "fake ros2 (mapkeeper lab scaffolding): $*"
exec sleep infinity
"""


FAKE_COLCON = r"""#!/usr/bin/python3
# FAKE `colcon` of the mapkeeper robot lab (TEST SCAFFOLDING): `colcon build [--packages-select P...]`
# installs each package of src/ the way colcon's ament_python build places what the units and launch
# files look at: exactly the data_files its setup.py names (setup.py runs with a stand-in setup()), under
# install/P/ (so get_package_share_directory(P) = install/P/share/P), and writes install/setup.bash. A
# file that setup.py does not name never reaches share/, as with the real colcon.
import os, shutil, sys, types

args = sys.argv[1:]
if not args or args[0] != "build":
    sys.exit("fake colcon: only 'build'")
pkgs = []
if "--packages-select" in args:
    for a in args[args.index("--packages-select") + 1:]:
        if a.startswith("-"):
            break
        pkgs.append(a)
pkgs = pkgs or sorted(os.listdir("src"))
ws = os.getcwd()
for p in pkgs:
    src = os.path.join(ws, "src", p)
    if not os.path.isfile(os.path.join(src, "setup.py")):
        sys.exit(f"fake colcon: src/{p} has no setup.py")
    captured = {}
    fake = types.ModuleType("setuptools")
    fake.setup = lambda **kw: captured.update(kw)
    fake.find_packages = lambda *a, **kw: []
    sys.modules["setuptools"] = fake
    os.chdir(src)
    code = compile(open("setup.py").read(), os.path.join(src, "setup.py"), "exec")
    exec(code, {"__name__": "__main__", "__file__": "setup.py"})
    os.chdir(ws)
    for dest, files in captured.get("data_files", []):
        target = os.path.join(ws, "install", p, dest)
        os.makedirs(target, exist_ok=True)
        for f in files:
            shutil.copy2(os.path.join(src, f), target)
    print(f"fake colcon (mapkeeper lab scaffolding): built {p}")
with open(os.path.join(ws, "install", "setup.bash"), "w") as f:
    f.write("# FAKE colcon install of the mapkeeper robot lab (test scaffolding)\n")
"""


def robot_package(package: str, *, setup_py: str | None = None, real_ros: bool = False) -> dict[str, str]:
    """The robot's own ament_python package as its owner wrote it (TEST SCAFFOLDING), ``{path: text}``.

    Like the seed robot's (chapter 11): hand-written launch files that start the navigation stack, a
    slam.yaml, and a setup.py that installs launch/*.launch.py and config/*.yaml (``setup_py`` replaces
    it, e.g. one naming only config/slam.yaml). None of it carries mapkeeper's header.

    With ``real_ros`` (a robot of :func:`add_ros_robot`) it also has the robot's base.launch.py, which the
    base unit runs: on a real robot the driver, lidar reader and EKF; here the synthetic robot
    (:data:`LAB_BASE`, with tests/ros/drive.py beside it) that gives slam_toolbox and Nav2 their TF,
    /odom and /scan.
    """
    launch = (
        '"""{what} of this robot, written by hand (mapkeeper robot lab stand-in; the real one starts Nav2)."""\n'
        "from launch import LaunchDescription\n\n\n"
        "def generate_launch_description():\n"
        "    return LaunchDescription([])  # the robot's own nodes: slam_toolbox, Nav2 (autostart: True)\n"
    )
    default_setup = (
        "import os\nfrom glob import glob\n\nfrom setuptools import setup\n\n"
        f"package_name = {package!r}\n\n"
        "setup(\n"
        "    name=package_name,\n"
        "    version='0.0.1',\n"
        "    packages=[package_name],\n"
        "    data_files=[\n"
        "        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),\n"
        "        ('share/' + package_name, ['package.xml']),\n"
        "        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),\n"
        "        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),\n"
        "    ],\n"
        ")\n"
    )
    files = {
        "package.xml": (
            '<?xml version="1.0"?>\n<package format="3">\n'
            f"  <name>{package}</name>\n  <version>0.0.1</version>\n"
            "  <description>The robot's base package (mapkeeper robot lab stand-in)</description>\n"
            '  <maintainer email="owner@example.com">owner</maintainer>\n  <license>Apache-2.0</license>\n'
            "  <export><build_type>ament_python</build_type></export>\n</package>\n"
        ),
        "setup.py": setup_py if setup_py is not None else default_setup,
        f"resource/{package}": "",
        f"{package}/__init__.py": "",
        "launch/nav.launch.py": launch.format(what="Always-on navigation"),
        "launch/nav_slam.launch.py": launch.format(what="Navigation with mapping (exploration)"),
        "config/slam.yaml": (
            "# slam_toolbox parameters of this robot, written by hand (mapkeeper robot lab stand-in)\n"
            "slam_toolbox:\n  ros__parameters:\n    base_frame: base_link\n    max_laser_range: 8.0\n"
        ),
    }
    if real_ros:
        files["launch/base.launch.py"] = LAB_BASE_LAUNCH.format(package=package)
        files[f"{package}/lab_base.py"] = LAB_BASE
        files[f"{package}/drive.py"] = (REPO / "tests" / "ros" / "drive.py").read_text(encoding="utf-8")
    return files


LAB_BASE_LAUNCH = '''"""Base of this lab robot (mapkeeper robot lab TEST SCAFFOLDING): the synthetic robot.

On a real robot this file starts the driver, the lidar reader and the EKF; mapkeeper never writes it.
"""
from launch import LaunchDescription
from launch.actions import ExecuteProcess


def generate_launch_description():
    return LaunchDescription([
        ExecuteProcess(cmd=['python3', '-m', '{package}.lab_base'], name='lab_base', output='screen'),
    ])
'''

LAB_BASE = '''"""The lab robot's base (mapkeeper robot lab TEST SCAFFOLDING): TF, /odom and /scan.

It stands in for a real robot's driver, lidar reader and EKF: the synthetic robot of mapkeeper's
tests/ros/drive.py (copied beside this file), standing at the origin of its room, publishing at 10 Hz
on wall time, which is what slam_toolbox (a scan and odom -> base_link at its stamp) and Nav2's
costmaps (odom -> base_link; map -> odom from slam_toolbox) need to come up.
"""
import rclpy
from rclpy.executors import ExternalShutdownException

from .drive import SyntheticRobot, waypoints_path


def main():
    rclpy.init()
    node = rclpy.create_node('lab_base')
    SyntheticRobot(node, waypoints_path([(0.0, 0.0)], 0.3, 0.5))
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


if __name__ == '__main__':
    main()
'''


# The nspawn processes this process started: kept referenced until teardown reaps them (a Popen
# collected while its child runs warns, and the child would become a zombie of ours).
_STARTED: list[subprocess.Popen[bytes]] = []


class LabError(RuntimeError):
    """The lab could not be built, booted or torn down; the message says which step and why."""


@dataclass(frozen=True)
class Robot:
    """One booted robot as the controller sees it."""

    name: str
    address: str
    user: str
    home: str
    spec: str  # path of its spec on the controller
    nspawn_pid: int
    leader_pid: int
    real_ros: bool = False  # added by add_ros_robot: the real ROS 2 prefix, the rclpy backend


@dataclass(frozen=True)
class Lab:
    """A booted lab: its folder, the controller's SSH material and the robots."""

    dir: str
    inventory: str
    known_hosts: str
    key: str
    control_path_dir: str
    robots: tuple[Robot, ...]
    boot_s: float

    def robot(self, name: str) -> Robot:
        """The robot called ``name``."""
        for r in self.robots:
            if r.name == name:
                return r
        raise KeyError(name)


# ---------------------------------------------------------------------------------------- helpers


def _run(*argv: str, check: bool = True, quiet: bool = False, **kw: Any) -> subprocess.CompletedProcess[str]:
    proc = subprocess.run(list(argv), text=True, capture_output=True, check=False, **kw)
    if check and proc.returncode != 0:
        raise LabError(f"{' '.join(argv)} failed ({proc.returncode}): {(proc.stderr or proc.stdout).strip()[-2000:]}")
    if not quiet and proc.returncode != 0:
        sys.stderr.write(proc.stderr)
    return proc


def _log(msg: str) -> None:
    sys.stderr.write(f"robotlab: {msg}\n")


def debian_mirror() -> str:
    """The Debian mirror this machine's apt uses for the main suite (deb822 or one-line format)."""
    env = os.environ.get("MAPKEEPER_LAB_MIRROR")
    if env:
        return env
    files = [Path("/etc/apt/sources.list"), *sorted(Path("/etc/apt/sources.list.d").glob("*"))]
    for f in files:
        if not f.is_file() or f.suffix not in {"", ".list", ".sources"}:
            continue
        text = f.read_text(encoding="utf-8", errors="replace")
        if f.suffix == ".sources":
            for stanza in re.split(r"\n\s*\n", text):
                fields: dict[str, str] = dict(
                    (m.group(1).lower(), m.group(2).strip())
                    for m in re.finditer(r"^([A-Za-z-]+):\s*(.*)$", stanza, re.MULTILINE)
                )
                suites = fields.get("suites", "").split()
                if SUITE in suites and "deb" in fields.get("types", "").split():
                    return fields["uris"].split()[0]
        else:
            for line in text.splitlines():
                parts = line.split()
                if len(parts) >= 3 and parts[0] == "deb" and SUITE in parts[2:3]:
                    uri = next(p for p in parts[1:] if not p.startswith("["))
                    return uri
    return "http://deb.debian.org/debian"


def _cache_key(mirror: str, packages: Sequence[str]) -> str:
    material = "\n".join([SUITE, mirror, *packages, *HELD, TREE_VERSION, SETUP_UNIT, SSHD_CONF])
    return hashlib.sha256(material.encode()).hexdigest()[:16]


def _write(path: Path, text: str, mode: int = 0o644) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    path.chmod(mode)


def _customise(root: Path) -> None:
    """Turn a fresh debootstrap tree into a lab robot tree (runs once per cache key)."""
    (root / "etc/hostname").unlink(missing_ok=True)  # would override --hostname
    (root / "etc/machine-id").write_text("", encoding="utf-8")  # systemd makes one per boot
    for key in (root / "etc/ssh").glob("ssh_host_*"):
        key.unlink()  # every robot gets its own, pinned by the controller
    _write(root / "etc/ssh/sshd_config.d/mklab.conf", SSHD_CONF)
    _write(root / "etc/systemd/system/mklab-setup.service", SETUP_UNIT)
    wants = root / "etc/systemd/system/multi-user.target.wants"
    wants.mkdir(parents=True, exist_ok=True)
    link = wants / "mklab-setup.service"
    if not link.is_symlink():
        link.symlink_to("/etc/systemd/system/mklab-setup.service")
    # Units that only make sense on hardware or a console; masked so boots are quick and quiet.
    for unit in ("getty@.service", "console-getty.service", "systemd-timesyncd.service", "apt-daily.timer",
                 "apt-daily-upgrade.timer", "e2scrub_all.timer", "fstrim.timer"):  # fmt: skip
        mask = root / "etc/systemd/system" / unit
        if not mask.exists() and not mask.is_symlink():
            mask.symlink_to("/dev/null")
    _run("chroot", str(root), "apt-mark", "hold", *HELD)
    _run("chroot", str(root), "apt-get", "clean")
    for junk in (root / "var/lib/apt/lists").glob("*_*"):
        junk.unlink()
    shutil.rmtree(root / "usr/share/doc", ignore_errors=True)
    shutil.rmtree(root / "usr/share/man", ignore_errors=True)
    shutil.rmtree(root / "usr/share/locale", ignore_errors=True)


def ensure_rootfs(dest: Path, *, cache_dir: Path = CACHE_DIR, packages: Sequence[str] = PACKAGES) -> tuple[Path, bool]:
    """Restore the cached tree into ``dest`` (building the cache first when absent).

    ``packages`` are debootstrap's --include list (PACKAGES plus whatever a test needs); each list has its
    own cached tree. Returns ``(dest, built)``; ``built`` is True when debootstrap ran.
    """
    packages = sorted(set(packages))
    mirror = debian_mirror()
    key = _cache_key(mirror, packages)
    tarball = cache_dir / f"rootfs-{SUITE}-{key}.tar.zst"
    built = False
    if not tarball.exists():
        built = True
        cache_dir.mkdir(parents=True, exist_ok=True)
        work = cache_dir / f"build-{key}"
        shutil.rmtree(work, ignore_errors=True)
        _log(f"building the robot root tree from {mirror} (debootstrap {SUITE} minbase, about a minute)")
        t0 = time.monotonic()
        _run("debootstrap", "--variant=minbase", f"--include={','.join(packages)}", SUITE, str(work), mirror)
        _customise(work)
        _cache_tree(work, tarball)
        shutil.rmtree(work, ignore_errors=True)
        _log(f"root tree cached in {tarball} ({time.monotonic() - t0:.0f} s)")
    _restore_tree(tarball, dest, KEEP_TREES)
    _add_fake_ros(dest)
    return dest, built


def _cache_tree(work: Path, tarball: Path) -> None:
    """Write the tree ``work`` as the zstd tarball ``tarball`` (atomically: a crash leaves no half tarball)."""
    tmp = tarball.with_suffix(".tmp")
    _run("tar", "-C", str(work), "--numeric-owner", "--xattrs", "-I", "zstd -T0 -3", "-cf", str(tmp), ".")
    tmp.rename(tarball)


def _restore_tree(tarball: Path, dest: Path, keep: int) -> None:
    """Unpack a cached tree into a fresh ``dest``; of the trees of its kind, the ``keep`` used last are kept."""
    os.utime(tarball)  # last use: the least recently used trees beyond ``keep`` are removed
    kind = tarball.name.split("-", 1)[0]
    trees = sorted(tarball.parent.glob(f"{kind}-{SUITE}-*.tar.zst"), key=lambda t: t.stat().st_mtime, reverse=True)
    for old in trees[keep:]:
        old.unlink()
    if dest.exists():
        shutil.rmtree(dest)
    dest.mkdir(parents=True)
    _run("tar", "-C", str(dest), "--numeric-owner", "--xattrs", "-I", "zstd -T0", "-xf", str(tarball))


# ------------------------------------------------------------------------------ the real-ROS tree

ROS_TREE_VERSION = "1"  # bump when ensure_ros_rootfs's customisation changes: it is part of the ROS tree's key
KEEP_ROS_TREES = 2
ROS_PREFIX_IN_TREE = "opt/ros/humble"
LAB_PYTHON = "python3.11"  # Debian 12's, which the lab's prefix is built for (scripts/ros/rosbuild.py SYSTEM_PYTHON)
ROBOT_PYTHON = "python3.10"  # Ubuntu 22.04's: the rendered supervisor unit names its paths (render.py _paths)

REAL_ROS_NOTE = """\
REAL ROS 2 Humble of the mapkeeper robot lab (TEST SCAFFOLDING): the prefix scripts/ros/rosbuild.py built
from ../shared/ros-humble, unpacked here by scripts/lab/robotlab.py ensure_ros_rootfs. A real robot gets
ROS 2 from apt (ros-humble-* packages); the deploy never installs ROS on a robot.
lib/{robot} and local/lib/{robot} are links to {lab}: the rendered supervisor unit names Ubuntu 22.04's
Python paths, this Debian 12 robot's interpreter (which the prefix is built for) is {lab}.
"""


def _rosbuild() -> Any:
    """scripts/ros/rosbuild.py (the prefix's build: its runtime debs and its colcon), also when run as a script."""
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    from scripts.ros import rosbuild

    return rosbuild


def ros_packages() -> list[str]:
    """What a real-ROS lab robot has on top of PACKAGES, all from Debian's registry.

    The prefix's run-time packages (scripts/ros/runtime-debs.txt, written from the built prefix) and the
    colcon the deploy's workspace build runs (the colcon packages of scripts/ros/apt-packages.txt, which
    built the prefix; a real robot has ROS's python3-colcon-common-extensions).
    """
    rb = _rosbuild()
    colcon = {name for name in rb.apt_packages() if "colcon" in name}
    return sorted(set(rb.read_runtime_debs()) | colcon)


def built_prefix_tarball() -> Path:
    """The cached tarball of the ROS 2 prefix for the current sources and patches (scripts/ros/rosbuild.py).

    LabError when it cannot be built here (no ../shared/ros-humble) or is not built yet.
    """
    rb = _rosbuild()
    try:
        tarball: Path = rb.cached_tarball(rb.cache_key(rb.verified_source_sha()))
    except rb.BuildError as exc:
        raise LabError(f"no ROS 2 prefix can be built here: {exc}") from None
    if not tarball.is_file():
        raise LabError(f"no built ROS 2 prefix {tarball}: `sudo python3 {rb.__file__} ensure` builds it (about 20 min)")
    return tarball


def _chroot_apt(root: Path, packages: Sequence[str]) -> None:
    """apt-get install ``packages`` into ``root`` (a restored lab tree) from its Debian mirror, no service started."""
    shutil.copyfile("/etc/resolv.conf", root / "etc/resolv.conf")
    no_start = root / "usr/sbin/policy-rc.d"  # invoke-rc.d: no daemon starts inside the chroot
    _write(no_start, "#!/bin/sh\nexit 101\n", 0o755)
    env = {"PATH": "/usr/sbin:/usr/bin:/sbin:/bin", "DEBIAN_FRONTEND": "noninteractive", "LC_ALL": "C"}
    _run("mount", "-t", "proc", "proc", str(root / "proc"))
    try:
        _run("chroot", str(root), "apt-get", "update", "-qq", env=env)
        _run("chroot", str(root), "apt-get", "install", "-y", "-qq", "--no-install-recommends", *packages, env=env)
        _run("chroot", str(root), "apt-get", "clean", env=env)
    finally:
        _run("umount", str(root / "proc"), check=False)
        no_start.unlink()
    for junk in (root / "var/lib/apt/lists").glob("*_*"):
        junk.unlink()
    for folder in ("usr/share/doc", "usr/share/man", "usr/share/locale"):
        shutil.rmtree(root / folder, ignore_errors=True)


def ensure_ros_rootfs(dest: Path, prefix_tarball: Path, *, cache_dir: Path = CACHE_DIR) -> tuple[Path, bool]:
    """A lab robot tree that runs the REAL ROS 2 Humble (TEST SCAFFOLDING) restored into ``dest``.

    The lab's tree (PACKAGES) plus :func:`ros_packages`, installed with apt-get from the tree's Debian
    mirror and cached as its own tarball (built once per package list, about a minute); then the built
    prefix ``prefix_tarball`` (scripts/ros/rosbuild.py's cache) unpacked at /opt/ros/humble, the path it
    is built for, in place of the FAKE ROS. Real robots get ROS 2 from apt: only the lab does this.
    Returns ``(dest, built)``.
    """
    packages = ros_packages()
    base_key = _cache_key(debian_mirror(), sorted(set(PACKAGES)))
    key = hashlib.sha256("\n".join([base_key, ROS_TREE_VERSION, *packages]).encode()).hexdigest()[:16]
    tarball = cache_dir / f"rostree-{SUITE}-{key}.tar.zst"
    built = False
    if not tarball.exists():
        built = True
        work = cache_dir / f"build-ros-{key}"
        _log(f"building the real-ROS robot tree: the lab tree + {len(packages)} Debian packages (apt-get)")
        t0 = time.monotonic()
        ensure_rootfs(work, cache_dir=cache_dir)
        _remove_fake_ros(work)
        try:
            _chroot_apt(work, packages)
            _cache_tree(work, tarball)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        _log(f"real-ROS robot tree cached in {tarball} ({time.monotonic() - t0:.0f} s)")
    _restore_tree(tarball, dest, KEEP_ROS_TREES)
    prefix = dest / ROS_PREFIX_IN_TREE
    prefix.mkdir(parents=True, exist_ok=True)
    _run("tar", "-C", str(prefix), "--numeric-owner", "-I", "zstd -T0", "-xf", str(prefix_tarball))
    for lib in (prefix / "lib", prefix / "local/lib"):
        if (lib / LAB_PYTHON).is_dir() and not (lib / ROBOT_PYTHON).exists():
            (lib / ROBOT_PYTHON).symlink_to(LAB_PYTHON)
    _write(prefix / "MAPKEEPER-LAB-REAL-ROS", REAL_ROS_NOTE.format(robot=ROBOT_PYTHON, lab=LAB_PYTHON))
    return dest, built


def _remove_fake_ros(root: Path) -> None:
    shutil.rmtree(root / ROS_PREFIX_IN_TREE, ignore_errors=True)


def _add_fake_ros(root: Path) -> None:
    """The FAKE ROS 2 install, written into each restored tree (not cached: changing it costs no rebuild)."""
    _write(root / "opt/ros/humble/setup.bash", FAKE_SETUP_BASH)
    _write(root / "opt/ros/humble/bin/ros2", FAKE_ROS2, 0o755)
    _write(root / "opt/ros/humble/bin/colcon", FAKE_COLCON, 0o755)
    _write(root / "opt/ros/humble/MAPKEEPER-LAB-FAKE-ROS", "test scaffolding of the mapkeeper robot lab\n")


LAB_RMW = "rmw_cyclonedds_cpp"  # the one RMW the lab's prefix has (scripts/ros/rosbuild.py TARGETS)


def make_spec(base: Path, out: Path, *, name: str, user: str, real_ros: bool = False) -> Path:
    """A lab robot's spec: the seed spec with its own name, host, user, home and the simulator backend.

    With ``real_ros`` (a robot of :func:`add_ros_robot`): the rclpy backend (``supervisor_backend: ros2``,
    so the rendered supervisor unit has no ``--sim``) and the prefix's RMW, CycloneDDS.
    """
    import yaml

    data = yaml.safe_load(base.read_text(encoding="utf-8"))
    home = f"/home/{user}"
    data["robot"].update(name=name, host=name, user=user, home=home, workspace=f"{home}/ros2_ws")
    data["maps"]["directory"] = f"{home}/maps"
    if real_ros:
        data["robot"]["rmw_implementation"] = LAB_RMW
        data["services"]["supervisor_backend"] = "ros2"
        what = "the real ROS 2 Humble of the lab's prefix and the rclpy backend"
    else:
        data["services"]["supervisor_backend"] = "sim"
        what = "the slam_toolbox simulator (no ROS 2 here)"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        f"# Lab robot {name}: {base.name} with its own identity and {what}.\n" + yaml.safe_dump(data, sort_keys=False),
        encoding="utf-8",
    )
    return out


# ------------------------------------------------------------------------------------- namespaces


def _netns_list() -> list[str]:
    out = _run("ip", "netns", "list", check=False).stdout
    return [line.split()[0] for line in out.splitlines() if line.strip()]


def _setup_network(count: int) -> list[str]:
    """Hub namespace with the bridge, one namespace per robot; returns the robots' addresses."""
    _run("ip", "netns", "add", HUB)
    hub = ("ip", "-n", HUB)
    _run(*hub, "link", "set", "lo", "up")
    _run(*hub, "link", "add", BRIDGE, "type", "bridge")
    _run(*hub, "addr", "add", f"{HUB_ADDR}/24", "dev", BRIDGE)
    _run(*hub, "link", "set", BRIDGE, "up")
    return [_robot_netns(i) for i in range(count)]


def _robot_netns(index: int) -> str:
    """The namespace of robot number ``index`` (0-based) on the hub's bridge; returns its address."""
    hub = ("ip", "-n", HUB)
    ns = f"{PREFIX}-robot{index + 1}"
    addr = f"{SUBNET}.{11 + index}"
    peer = f"{PREFIX}v{index}"
    _run("ip", "netns", "add", ns)
    # Create the pair inside the hub, then move one end: nothing ever appears in the host namespace.
    _run(*hub, "link", "add", peer, "type", "veth", "peer", "name", "eth0", "netns", ns)
    _run(*hub, "link", "set", peer, "master", BRIDGE)
    _run(*hub, "link", "set", peer, "up")
    _run("ip", "-n", ns, "link", "set", "lo", "up")
    _run("ip", "-n", ns, "addr", "add", f"{addr}/24", "dev", "eth0")
    _run("ip", "-n", ns, "link", "set", "eth0", "up")
    return addr


def controller_argv(argv: Sequence[str]) -> list[str]:
    """``argv`` run inside the hub namespace, the only one with a route to the robots."""
    return ["nsenter", f"--net=/run/netns/{HUB}", "--", *argv]


def proxy_command() -> str:
    """ssh ProxyCommand that reaches a robot through the hub namespace.

    The controller (ansible-playbook, pip on the controller) stays in the host's namespace with its
    own network; only this relay enters the hub, so the robots' namespaces still have no route out.
    """
    return f"nsenter --net=/run/netns/{HUB} -- {sys.executable} {Path(__file__).resolve()} proxy %h %p"


def _proxy(host: str, port: int) -> int:
    """Relay stdin/stdout to host:port (what ``ssh -o ProxyCommand`` needs); no extra packages."""
    import selectors
    import socket

    sock = socket.create_connection((host, port), timeout=10)
    sock.settimeout(None)
    sel = selectors.DefaultSelector()
    stdin, stdout = sys.stdin.buffer.fileno(), sys.stdout.buffer.fileno()
    sel.register(stdin, selectors.EVENT_READ)
    sel.register(sock, selectors.EVENT_READ)
    open_in = True
    while True:
        for key, _ in sel.select():
            if key.fileobj == stdin:
                data = os.read(stdin, 65536)
                if not data:
                    sel.unregister(stdin)
                    sock.shutdown(socket.SHUT_WR)
                    open_in = False
                    continue
                sock.sendall(data)
            else:
                data = sock.recv(65536)
                if not data:
                    return 0
                view = memoryview(data)
                while view:
                    n = os.write(stdout, view)
                    view = view[n:]
        if not open_in and not sel.get_map():
            return 0


# ------------------------------------------------------------------------------------------ boot


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text(encoding="utf-8")
    except OSError:
        return []
    return [int(x) for x in text.split()]


def _keygen(path: Path, comment: str) -> str:
    path.unlink(missing_ok=True)
    path.with_suffix(".pub").unlink(missing_ok=True)
    _run("ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-C", comment, "-f", str(path))
    return path.with_suffix(".pub").read_text(encoding="utf-8").strip()


def _ssh_base(lab_dir: Path) -> list[str]:
    return [
        "ssh",
        "-F",
        "/dev/null",
        "-o",
        f"ProxyCommand={proxy_command()}",
        "-i",
        str(lab_dir / "id_ed25519"),
        "-o",
        f"UserKnownHostsFile={lab_dir / 'known_hosts'}",
        "-o",
        "StrictHostKeyChecking=yes",
        "-o",
        "BatchMode=yes",
        "-o",
        "ConnectTimeout=2",
    ]


def _preflight() -> None:
    if os.geteuid() != 0:
        raise LabError("the robot lab needs root (network namespaces, systemd-nspawn)")
    for tool in ("systemd-nspawn", "debootstrap", "ip", "nsenter", "ssh", "ssh-keygen", "zstd", "tar"):
        if shutil.which(tool) is None:
            raise LabError(f"{tool} is not installed (bash scripts/dev.sh test installs the lab's packages)")


@dataclass(frozen=True)
class _Starting:
    """A robot whose container was started and does not answer over SSH yet."""

    name: str
    address: str
    user: str
    proc: subprocess.Popen[bytes]
    real_ros: bool


def _start_robot(
    lab_dir: Path,
    root: Path,
    index: int,
    address: str,
    base_spec: Path,
    *,
    workspace: bool,
    real_ros: bool = False,
) -> _Starting:
    """Give robot number ``index`` (0-based) its identity, spec and workspace, then start its container."""
    import yaml

    name, user = f"robot{index + 1}", f"lab{index + 1}"
    home = f"/home/{user}"
    package = yaml.safe_load(base_spec.read_text(encoding="utf-8"))["robot"]["package"]
    rdir = lab_dir / "robots" / name
    rdir.mkdir(parents=True)
    hostpub = _keygen(rdir / "ssh_host_ed25519_key", f"root@{name}")
    with (lab_dir / "known_hosts").open("a", encoding="utf-8") as known:
        known.write(f"{address} {' '.join(hostpub.split()[:2])}\n")
    authorized = (lab_dir / "id_ed25519.pub").read_text(encoding="utf-8").strip()
    (rdir / "authorized_keys").write_text(authorized + "\n", encoding="utf-8")
    (rdir / "setup.sh").write_text(SETUP_SCRIPT, encoding="utf-8")
    (rdir / "robot.env").write_text(f"ROBOT_USER={user}\nROBOT_HOME={home}\n", encoding="utf-8")
    make_spec(base_spec, lab_dir / "specs" / f"{name}.yaml", name=name, user=user, real_ros=real_ros)
    if workspace:
        for rel, text in robot_package(package, real_ros=real_ros).items():
            _write(rdir / "workspace" / "src" / package / rel, text)
    log = (rdir / "console.log").open("wb")
    proc = subprocess.Popen(
        [
            "systemd-nspawn",
            "-D",
            str(root),
            "--boot",
            "--volatile=overlay",
            "--register=no",
            "--keep-unit",
            f"--network-namespace-path=/run/netns/{PREFIX}-{name}",
            f"--machine={PREFIX}-{name}",
            f"--hostname={name}",
            "--console=read-only",
            f"--bind-ro={rdir}:/mklab",
        ],
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,  # outlives the caller on a crash; teardown finds it by name
        preexec_fn=functools.partial(_enter_cgroups, f"{PREFIX}-{name}"),  # noqa: PLW1509
    )
    log.close()
    _STARTED.append(proc)
    return _Starting(name, address, user, proc, real_ros)


def _await_robots(lab_dir: Path, starting: Sequence[_Starting], deadline: float, timeout_s: float) -> list[Robot]:
    """Wait until each started robot answers ``sudo -n true`` over SSH (LabError naming the first that does not)."""
    robots: list[Robot] = []
    for s in starting:
        while True:
            if s.proc.poll() is not None:
                log_text = (lab_dir / "robots" / s.name / "console.log").read_text(errors="replace")[-3000:]
                raise LabError(f"{s.name}: systemd-nspawn exited with {s.proc.returncode}:\n{log_text}")
            probe = _run(*_ssh_base(lab_dir), f"{s.user}@{s.address}", "sudo", "-n", "true", check=False, quiet=True)
            if probe.returncode == 0:
                break
            if time.monotonic() > deadline:
                raise LabError(f"{s.name} did not answer over SSH within {timeout_s:.0f} s: {probe.stderr.strip()}")
            time.sleep(0.1)
        leaders = _children(s.proc.pid)
        robots.append(
            Robot(
                name=s.name,
                address=s.address,
                user=s.user,
                home=f"/home/{s.user}",
                spec=str(lab_dir / "specs" / f"{s.name}.yaml"),
                nspawn_pid=s.proc.pid,
                leader_pid=leaders[0] if leaders else 0,
                real_ros=s.real_ros,
            )
        )
    return robots


def boot(
    count: int,
    *,
    base_spec: Path = REPO / "specs" / "rosorin.yaml",
    lab_dir: Path = LAB_DIR,
    cache_dir: Path = CACHE_DIR,
    timeout_s: float | None = None,
    packages: Sequence[str] = PACKAGES,
    workspace: bool = True,
) -> Lab:
    """Tear down any leftover lab, then boot ``count`` robots and wait until each answers over SSH.

    ``count`` is 1 to MAX_ROBOTS. Each robot gets its own user, SSH identity and spec (:func:`make_spec`)
    and, with ``workspace``, a colcon workspace holding its own hand-written package (:func:`robot_package`).
    ``timeout_s`` (default 30 s plus 3 s per robot) bounds the wait for all of them to answer. They run
    the FAKE ROS and the supervisor's simulator; :func:`add_ros_robot` adds one with the real ROS 2.
    """
    if not 1 <= count <= MAX_ROBOTS:
        raise LabError(f"the lab boots 1 to {MAX_ROBOTS} robots (asked for {count})")
    _preflight()
    teardown(lab_dir=lab_dir)
    lab_dir.mkdir(parents=True)
    (lab_dir / "cp").mkdir()
    root, _ = ensure_rootfs(lab_dir / "root", cache_dir=cache_dir, packages=packages)
    addresses = _setup_network(count)
    _keygen(lab_dir / "id_ed25519", "mapkeeper-lab-controller")
    (lab_dir / "known_hosts").write_text("", encoding="utf-8")
    t0 = time.monotonic()
    starting = [
        _start_robot(lab_dir, root, i, addr, base_spec, workspace=workspace) for i, addr in enumerate(addresses)
    ]
    timeout_s = timeout_s if timeout_s is not None else 30.0 + 3.0 * count
    robots = _await_robots(lab_dir, starting, t0 + timeout_s, timeout_s)
    boot_s = time.monotonic() - t0
    lab = Lab(
        dir=str(lab_dir),
        inventory=str(lab_dir / "inventory.yml"),
        known_hosts=str(lab_dir / "known_hosts"),
        key=str(lab_dir / "id_ed25519"),
        control_path_dir=str(lab_dir / "cp"),
        robots=tuple(robots),
        boot_s=boot_s,
    )
    _write_inventory(lab, lab.robots, Path(lab.inventory))
    (lab_dir / "lab.json").write_text(json.dumps(asdict(lab), indent=2), encoding="utf-8")
    return lab


def add_ros_robot(
    lab: Lab,
    prefix_tarball: Path,
    *,
    base_spec: Path = REPO / "specs" / "rosorin.yaml",
    cache_dir: Path = CACHE_DIR,
    timeout_s: float = 60.0,
) -> tuple[Lab, Robot]:
    """One more robot in a booted lab that runs the REAL ROS 2 Humble (TEST SCAFFOLDING).

    Booted from :func:`ensure_ros_rootfs` (the lab tree, the prefix's Debian run-time packages and the
    built prefix ``prefix_tarball`` at /opt/ros/humble): what a real robot has from apt, since the deploy
    never installs ROS. Its spec says ``supervisor_backend: ros2`` (no ``--sim``) and the prefix's RMW,
    and its package has a base.launch.py that runs the synthetic robot (:func:`robot_package`). It is
    not in the lab's inventory (the fleet of simulated robots stays as it was) but in its own,
    ``inventory-<name>.yml``, where it is the whole ``fleet``. Returns the lab with it and the robot.
    """
    if len(lab.robots) >= MAX_ROBOTS:
        raise LabError(f"the lab has {MAX_ROBOTS} robots already")
    _preflight()
    lab_dir = Path(lab.dir)
    index = len(lab.robots)
    root, _ = ensure_ros_rootfs(lab_dir / f"root-ros{index + 1}", prefix_tarball, cache_dir=cache_dir)
    address = _robot_netns(index)
    t0 = time.monotonic()
    starting = _start_robot(lab_dir, root, index, address, base_spec, workspace=True, real_ros=True)
    (robot,) = _await_robots(lab_dir, [starting], t0 + timeout_s, timeout_s)
    grown = replace(lab, robots=(*lab.robots, robot))
    _write_inventory(grown, [robot], ros_inventory(grown, robot.name))
    (lab_dir / "lab.json").write_text(json.dumps(asdict(grown), indent=2), encoding="utf-8")
    return grown, robot


def ros_inventory(lab: Lab, name: str) -> Path:
    """The inventory of the real-ROS robot ``name`` added by :func:`add_ros_robot`."""
    return Path(lab.dir) / f"inventory-{name}.yml"


def _write_inventory(lab: Lab, robots: Sequence[Robot], path: Path) -> None:
    """An Ansible inventory at ``path``: group ``fleet`` with ``robots``, pinned host keys, the lab key."""
    hosts = {r.name: {"ansible_host": r.address, "ansible_user": r.user, "mapkeeper_spec": r.spec} for r in robots}
    inventory = {
        "all": {
            "children": {
                "fleet": {
                    "hosts": hosts,
                    "vars": {
                        "ansible_ssh_private_key_file": lab.key,
                        "ansible_ssh_common_args": (
                            f"-F /dev/null -o UserKnownHostsFile={lab.known_hosts} -o StrictHostKeyChecking=yes "
                            f"-o 'ProxyCommand={proxy_command()}'"
                        ),
                    },
                }
            }
        }
    }
    path.write_text(json.dumps(inventory, indent=2) + "\n", encoding="utf-8")


def load_lab(lab_dir: Path = LAB_DIR) -> Lab:
    """The lab booted by an earlier `up` (from its lab.json)."""
    raw = json.loads((lab_dir / "lab.json").read_text(encoding="utf-8"))
    raw["robots"] = tuple(Robot(**r) for r in raw["robots"])
    return Lab(**raw)


def robot_exec(robot: Robot, argv: Sequence[str]) -> subprocess.CompletedProcess[str]:
    """Run ``argv`` inside a robot's namespaces as root, e.g. ``systemctl is-active X`` (no SSH)."""
    return _run("nsenter", "-t", str(robot.leader_pid), "-a", "--", *argv, check=False, quiet=True)


# -------------------------------------------------------------------------------------- teardown


def _pids_with(pattern: str) -> list[int]:
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if pattern in cmd:
            pids.append(int(proc.name))
    return pids


def _kill_and_wait(pids: Sequence[int], sig: int, wait_s: float) -> list[int]:
    for pid in pids:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, sig)
    end = time.monotonic() + wait_s
    alive = list(pids)
    while alive and time.monotonic() < end:
        time.sleep(0.05)
        alive = [p for p in alive if Path(f"/proc/{p}").exists() and not _is_zombie(p)]
    return alive


def _is_zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ", 1)[1].startswith("Z")
    except (OSError, IndexError):
        return True


CGROUP_ROOTS = (Path("/sys/fs/cgroup/systemd"), Path("/sys/fs/cgroup/unified"), Path("/sys/fs/cgroup"))


def _cgroup_homes(machine: str) -> list[Path]:
    """Where a container's own cgroup goes: one per hierarchy systemd uses (v1 name=systemd, unified)."""
    roots = [r for r in CGROUP_ROOTS if (r / "cgroup.procs").exists()]
    if Path("/sys/fs/cgroup/systemd/cgroup.procs").exists():  # hybrid v1: not the v1 tmpfs itself
        roots = [r for r in roots if r != Path("/sys/fs/cgroup")]
    return [r / machine for r in roots]


def _enter_cgroups(machine: str) -> None:
    """Run in the child before exec: nspawn --keep-unit puts payload/ and supervisor/ below its own
    cgroup, so each container needs a cgroup of its own or they would share one tree."""
    for home in _cgroup_homes(machine):
        home.mkdir(exist_ok=True)
        (home / "cgroup.procs").write_text("0\n")


def _remove_empty_cgroups() -> list[str]:
    """Remove the (empty) cgroups of lab containers, deepest first."""
    removed = []
    for root in CGROUP_ROOTS:
        if not root.is_dir():
            continue
        for top in root.glob(f"{PREFIX}-*"):
            for dirpath, _, _ in os.walk(top, topdown=False):
                with contextlib.suppress(OSError):
                    Path(dirpath).rmdir()
                    removed.append(dirpath)
    return removed


def teardown(*, lab_dir: Path = LAB_DIR) -> dict[str, int]:
    """Remove every trace of a lab (this one or a crashed one): idempotent, by the ``mklab`` prefix."""
    counts = {"control_sockets": 0, "containers": 0, "netns_pids": 0, "netns": 0, "propagate": 0, "cgroups": 0}
    cp = lab_dir / "cp"
    if cp.is_dir():
        for sock in cp.iterdir():
            _run("ssh", "-F", "/dev/null", "-o", f"ControlPath={sock}", "-O", "exit", "lab", check=False, quiet=True)
            counts["control_sockets"] += 1
    nspawns = [p for p in _pids_with(f"--machine={PREFIX}-") if _is_nspawn(p)]
    counts["containers"] = len(nspawns)
    alive = _kill_and_wait(nspawns, signal.SIGTERM, 15.0)  # nspawn asks the container's systemd to halt
    _kill_and_wait(alive, signal.SIGKILL, 5.0)
    while _STARTED:
        with contextlib.suppress(subprocess.TimeoutExpired):
            _STARTED.pop().wait(timeout=5)
    for ns in _netns_list():
        if not ns.startswith(f"{PREFIX}-"):
            continue
        pids = [int(p) for p in _run("ip", "netns", "pids", ns, check=False).stdout.split()]
        counts["netns_pids"] += len(pids)
        alive = _kill_and_wait(pids, signal.SIGTERM, 3.0)
        _kill_and_wait(alive, signal.SIGKILL, 3.0)
        _run("ip", "netns", "del", ns, check=False)
        counts["netns"] += 1
    if PROPAGATE.is_dir():
        for d in PROPAGATE.glob(f"{PREFIX}-*"):
            shutil.rmtree(d, ignore_errors=True)
            counts["propagate"] += 1
    counts["cgroups"] = len(_remove_empty_cgroups())
    if lab_dir.exists():
        shutil.rmtree(lab_dir, ignore_errors=True)
    return counts


def _is_nspawn(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip() == "systemd-nspawn"
    except OSError:
        return False


def leftovers() -> list[str]:
    """Everything of a lab still on this machine (empty after a clean teardown)."""
    found = [f"netns {ns}" for ns in _netns_list() if ns.startswith(f"{PREFIX}-")]
    found += [f"process {p}" for p in _pids_with(f"--machine={PREFIX}-") if _is_nspawn(p)]
    if PROPAGATE.is_dir():
        found += [f"propagate {d}" for d in PROPAGATE.glob(f"{PREFIX}-*")]
    for root in CGROUP_ROOTS:
        found += [f"cgroup {d}" for d in root.glob(f"{PREFIX}-*")] if root.is_dir() else []
    mounts = Path("/proc/self/mountinfo").read_text(encoding="utf-8")
    found += [f"mount {line.split()[4]}" for line in mounts.splitlines() if str(LAB_DIR) in line.split()[4]]
    if LAB_DIR.exists():
        found.append(f"folder {LAB_DIR}")
    return found


@contextlib.contextmanager
def running(count: int, *, wait_s: float = 0.0, **kw: Any) -> Iterator[Lab]:
    """A booted lab for the duration of a ``with`` block, held exclusively (waiting up to ``wait_s`` for
    another run to finish); always torn down."""
    with exclusive(wait_s=wait_s):
        try:
            yield boot(count, **kw)
        finally:
            teardown(lab_dir=kw.get("lab_dir", LAB_DIR))


def _handed_down(path: Path) -> int | None:
    """The lock's descriptor a parent handed to this process (LOCK_FD_ENV), if it is that lock file."""
    raw = os.environ.get(LOCK_FD_ENV, "")
    if not raw.isdigit():
        return None
    try:
        held, want = os.fstat(int(raw)), path.stat()
    except OSError:
        return None
    return int(raw) if (held.st_dev, held.st_ino) == (want.st_dev, want.st_ino) else None


@contextlib.contextmanager
def exclusive(lock_path: Path | None = None, *, wait_s: float = 0.0) -> Iterator[int]:
    """Hold the lab for this process: boot() tears down whatever lab it finds (crash recovery), so a
    second run started beside a live one (a benchmark during the e2e tests) would destroy that one's
    robots. A second holder waits up to ``wait_s`` (saying for whom), then is refused with the first
    one's pid. Yields the lock's descriptor: a child given it (``pass_fds`` and LOCK_FD_ENV) holds the
    same lock, so a lab left running between two commands of one test is not taken by another run."""
    path = lock_path or LOCK_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    inherited = _handed_down(path)
    fd = inherited if inherited is not None else os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        deadline = time.monotonic() + wait_s
        told = False
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # the same open file as the parent's: granted
                break
            except BlockingIOError:
                holder = os.pread(fd, 200, 0).decode(errors="replace").strip() or "another process"
                if time.monotonic() >= deadline:
                    raise LabError(f"the robot lab is in use by {holder} ({path}); wait for it to finish") from None
                if not told:
                    _log(f"waiting up to {wait_s:.0f} s for the lab, in use by {holder}")
                    told = True
                time.sleep(2.0)
        if inherited is None:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()}: {' '.join(sys.argv)[:150]}\n".encode(), 0)
        yield fd
    finally:
        if inherited is None:
            os.close(fd)


# ------------------------------------------------------------------------------------------- CLI


def main(argv: Sequence[str] | None = None) -> int:
    """The lab's command line (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="robotlab", description=__doc__.split("\n\n")[0] if __doc__ else None)
    sub = parser.add_subparsers(dest="cmd", required=True)
    rf = sub.add_parser("rootfs", help="build (when absent) and restore the cached root tree; print timings")
    up = sub.add_parser("up", help="boot robots (tears down a leftover lab first)")
    up.add_argument("--robots", type=int, default=1, help=f"how many (1 to {MAX_ROBOTS})")
    up.add_argument(
        "--real-ros",
        action="store_true",
        help="and one more running the real ROS 2 prefix (needs it built)",
    )
    for sp in (rf, up):
        sp.add_argument("--package", action="append", default=[], help="one more Debian package in the root tree")
    sh = sub.add_parser("ssh", help="ssh to a booted robot through the hub namespace")
    sh.add_argument("name")
    sh.add_argument("command", nargs="*")
    down = sub.add_parser("down", help="tear down (idempotent; cleans a crashed lab by the mklab prefix)")
    for sp in (up, down):
        sp.add_argument("--wait", type=float, default=0.0, help="seconds to wait for a lab in use by another run")
    sub.add_parser("leftovers", help="list what a lab left behind; exit 1 if anything")
    px = sub.add_parser("proxy", help="(ssh ProxyCommand) relay stdin/stdout to HOST PORT")
    px.add_argument("host")
    px.add_argument("port", type=int)
    args = parser.parse_args(argv)
    if args.cmd == "proxy":
        return _proxy(args.host, args.port)
    try:
        if args.cmd == "rootfs":
            t0 = time.monotonic()
            dest, built = ensure_rootfs(LAB_DIR / "root-check", packages=[*PACKAGES, *args.package])
            took = time.monotonic() - t0
            size = _run("du", "-sm", str(dest)).stdout.split()[0]
            shutil.rmtree(dest)
            print(f"root tree {'built and ' if built else ''}restored in {took:.1f} s ({size} MB)")
        elif args.cmd == "up":
            with exclusive(wait_s=args.wait):
                tarball = built_prefix_tarball() if args.real_ros else None
                lab = boot(args.robots, packages=[*PACKAGES, *args.package])
                if tarball is not None:
                    lab, real = add_ros_robot(lab, tarball)
            print(f"{len(lab.robots)} robots answered over SSH {lab.boot_s:.2f} s after the first nspawn started")
            for r in lab.robots:
                print(f"  {r.name} {r.user}@{r.address} spec {r.spec}{' (real ROS 2)' if r.real_ros else ''}")
            print(f"inventory: {lab.inventory}")
            if tarball is not None:
                print(f"inventory of {real.name}, the real-ROS robot: {ros_inventory(lab, real.name)}")
        elif args.cmd == "ssh":
            lab = load_lab()
            r = lab.robot(args.name)
            cmd = [*_ssh_base(Path(lab.dir)), f"{r.user}@{r.address}", *args.command]
            return subprocess.call(cmd)
        elif args.cmd == "down":
            with exclusive(wait_s=args.wait):
                print(json.dumps(teardown()))
            rest = leftovers()
            if rest:
                print("left behind: " + ", ".join(rest))
                return 1
        elif args.cmd == "leftovers":
            rest = leftovers()
            print("\n".join(rest) if rest else "nothing left behind")
            return 1 if rest else 0
    except LabError as exc:
        sys.stderr.write(f"robotlab: {exc}\n")
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
