"""The units: `systemd-analyze verify` prints nothing at all, each unit's exposure is at most what was measured.

verify checks that every ExecStart binary exists. It runs with --root on a temporary root that holds
this host's own unit library (for the targets the units name), this host's real /bin/bash and
/bin/systemctl, and an executable stand-in at /opt/mapkeeper/venv/bin/mapkeeper, which on a robot the
playbooks install. Nothing else is faked: the unit files themselves are checked as rendered.
"""

from __future__ import annotations

import configparser
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.render import ON_ROBOT, render
from mapkeeper.schema import LoadedSpec
from tests.helpers import need_tool

UNITS = ("rosorin-base", "rosorin-nav", "rosorin-explore", "rosorin-mapkeeper")
# `systemd-analyze security --offline=yes` (systemd 252) of the rendered seed units, measured: base 2.1,
# nav 1.7, explore 1.8, supervisor 1.6 (base, nav and explore were 9.2 before issue 10.13). The limits allow
# only rounding; a lost hardening line fails.
MAX_EXPOSURE = {"rosorin-base": 2.1, "rosorin-nav": 1.7, "rosorin-explore": 1.8, "rosorin-mapkeeper": 1.6}
ROS_UNITS = ("rosorin-base", "rosorin-nav", "rosorin-explore")


def _unit(text: str) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None, delimiters=("=",))
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read_string(text)
    return cp


def _exec_binaries(files: dict[str, str]) -> set[str]:
    out = set()
    for rel, text in files.items():
        if rel.startswith("systemd/"):
            for line in text.splitlines():
                m = re.match(r"^Exec\w+=[-+@:!]*(/\S+)", line)
                if m:
                    out.add(m.group(1))
    return out


def _verify_root(tmp_path: Path, files: dict[str, str]) -> tuple[Path, list[Path]]:
    root = tmp_path / "root"
    unit_dir = root / "etc/systemd/system"
    unit_dir.mkdir(parents=True)
    lib = Path("/usr/lib/systemd/system")
    if not lib.is_dir():
        lib = Path("/lib/systemd/system")
    shutil.copytree(lib, root / "usr/lib/systemd/system", symlinks=True)
    for binary in sorted(_exec_binaries(files)):
        target = root / binary.lstrip("/")
        target.parent.mkdir(parents=True, exist_ok=True)
        if binary == ON_ROBOT["cli"]:
            target.write_text("#!/bin/sh\n# stand-in for the CLI the playbooks install\nexit 0\n")
            target.chmod(0o755)
        else:
            real = shutil.which(Path(binary).name)
            assert Path(binary).exists() or real, f"{binary} exists neither here nor on PATH"
            shutil.copy2(Path(binary) if Path(binary).exists() else str(real), target)
    paths = []
    for rel, text in files.items():
        if rel.startswith("systemd/"):
            p = unit_dir / Path(rel).name
            p.write_text(text)
            paths.append(p)
    return root, paths


@pytest.fixture
def rendered(spec_with: Callable[[dict[str, Any]], LoadedSpec]) -> Callable[..., dict[str, str]]:
    return lambda patch=None: render(spec_with(patch or {}))


def test_units_are_named_after_the_spec(seed_files: dict[str, str]) -> None:
    assert {Path(p).stem for p in seed_files if p.startswith("systemd/")} == set(UNITS)


@pytest.mark.parametrize("backend", ["ros2", "sim"])
def test_every_unit_passes_verify_with_no_output(
    tmp_path: Path, rendered: Callable[..., dict[str, str]], backend: str
) -> None:
    tool = need_tool("systemd-analyze")
    watchdog = 30.0 if backend == "ros2" else 12.5
    files = rendered({"services": {"supervisor_backend": backend, "watchdog_s": watchdog}})
    root, paths = _verify_root(tmp_path, files)
    proc = subprocess.run(
        [tool, "verify", f"--root={root}", *map(str, paths)], capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr + proc.stdout
    assert proc.stdout == "" and proc.stderr == "", proc.stderr + proc.stdout


def test_verify_is_not_blind(tmp_path: Path, seed_files: dict[str, str]) -> None:
    """The same check fails on a misspelled option (a warning only, exit 0) and on a missing binary."""
    tool = need_tool("systemd-analyze")
    files = dict(seed_files)
    files["systemd/rosorin-nav.service"] = files["systemd/rosorin-nav.service"].replace("Restart=", "Restrat=")
    root, paths = _verify_root(tmp_path, files)
    (root / ON_ROBOT["cli"].lstrip("/")).unlink()
    cmd = [tool, "verify", f"--root={root}", *map(str, paths)]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    out = proc.stdout + proc.stderr
    assert "Unknown key 'Restrat'" in out
    assert "/opt/mapkeeper/venv/bin/mapkeeper" in out


def _exposure(tool: str, tmp_path: Path, name: str, text: str) -> float:
    unit = tmp_path / f"{name}.service"
    unit.write_text(text)
    proc = subprocess.run([tool, "security", "--offline=yes", str(unit)], capture_output=True, text=True, check=False)
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", proc.stdout + proc.stderr)
    assert m, proc.stdout + proc.stderr
    return float(m.group(1))


@pytest.mark.parametrize("name", UNITS)
def test_each_units_exposure_is_at_most_the_measured_one(tmp_path: Path, seed_files: dict[str, str], name: str) -> None:
    tool = need_tool("systemd-analyze")
    assert _exposure(tool, tmp_path, name, seed_files[f"systemd/{name}.service"]) <= MAX_EXPOSURE[name]


def test_the_exposure_check_is_not_blind(tmp_path: Path, seed_files: dict[str, str]) -> None:
    """The same measurement of the unit as it was before the hardening (no sandboxing lines) gives 9.2."""
    tool = need_tool("systemd-analyze")
    text = seed_files["systemd/rosorin-nav.service"]
    bare = text.split("# Hardening as far as ROS 2 allows.")[0] + "\n[Install]\nWantedBy=multi-user.target\n"
    assert _exposure(tool, tmp_path, "rosorin-nav", bare) == 9.2


@pytest.mark.parametrize("name", ROS_UNITS)
def test_ros_units_are_hardened_as_ros_2_allows(seed_files: dict[str, str], name: str) -> None:
    """DDS needs the network (multicast discovery, AF_NETLINK to list interfaces) and /dev/shm shared with the
    other units' nodes: no PrivateNetwork, no RemoveIPC; everything else that costs ROS nothing is on."""
    s = _unit(seed_files[f"systemd/{name}.service"])["Service"]
    for key, value in {
        "ProtectSystem": "strict",
        "ProtectHome": "read-only",
        "PrivateTmp": "yes",
        "NoNewPrivileges": "yes",
        "CapabilityBoundingSet": "",
        "RestrictAddressFamilies": "AF_UNIX AF_INET AF_INET6 AF_NETLINK",
        "RestrictNamespaces": "yes",
        "LockPersonality": "yes",
        "SystemCallArchitectures": "native",
        "ProtectKernelTunables": "yes",
        "ProtectControlGroups": "yes",
    }.items():
        assert s[key] == value, (name, key)
    for forbidden in ("PrivateNetwork", "RemoveIPC", "IPAddressDeny", "PrivateIPC"):
        assert forbidden not in s, (name, forbidden)
    assert s["ReadWritePaths"] == ("/home/burgerbarn" if name == "rosorin-base" else "/home/burgerbarn/maps")
    # the robot's own nodes (base, the explorer) may use devices / W+X memory / realtime; navigation's may not
    assert ("PrivateDevices" in s) == (name != "rosorin-base")
    assert ("MemoryDenyWriteExecute" in s) == (name == "rosorin-nav")


@pytest.mark.parametrize("backend", ["ros2", "sim"])
def test_every_unit_that_runs_ros_carries_the_domain_and_the_rmw(
    rendered: Callable[..., dict[str, str]], backend: str
) -> None:
    watchdog = 30.0 if backend == "ros2" else 12.5
    files = rendered(
        {
            "robot": {"ros_domain_id": 42, "rmw_implementation": "rmw_cyclonedds_cpp"},
            "services": {"supervisor_backend": backend, "watchdog_s": watchdog},
        }
    )
    running_ros = [*ROS_UNITS, *(["rosorin-mapkeeper"] if backend == "ros2" else [])]
    for name in UNITS:
        text = files[f"systemd/{name}.service"]
        env = [line for line in text.splitlines() if line.startswith("Environment=")]
        if name in running_ros:
            assert "Environment=ROS_DOMAIN_ID=42" in env, name
            assert "Environment=RMW_IMPLEMENTATION=rmw_cyclonedds_cpp" in env, name
            assert f"Environment=ROS_LOG_DIR=/var/log/{name}" in env, "the home folder is read-only to it"
        else:
            assert not [e for e in env if "ROS_DOMAIN_ID" in e or "RMW_IMPLEMENTATION" in e], name


@pytest.mark.parametrize(("value", "why"), [(102, "less than or equal to 101"), (True, "valid integer")])
def test_a_domain_id_outside_what_linux_allows_is_refused(
    spec_with: Callable[[dict[str, Any]], LoadedSpec], value: Any, why: str
) -> None:
    from mapkeeper.errors import SpecError

    with pytest.raises(SpecError, match=f"robot.ros_domain_id: .*{why}"):
        spec_with({"robot": {"ros_domain_id": value}})


@pytest.mark.parametrize("name", ROS_UNITS)
def test_ros_launch_units_signal_only_ros2_launch(seed_files: dict[str, str], name: str) -> None:
    """KillMode=mixed: the stop signal reaches ros2 launch alone, which stops its nodes in order
    (launch/actions/execute_local.py: SIGINT, SIGTERM after sigterm_timeout, SIGKILL after sigkill_timeout)."""
    s = _unit(seed_files[f"systemd/{name}.service"])["Service"]
    assert s["KillMode"] == "mixed"
    if name != "rosorin-explore":
        assert s["KillSignal"] == "SIGINT"
        assert s["Restart"] == "always", "ros2 launch exits 0 too; navigation must always come back"


def test_supervisor_unit_contract(seed_files: dict[str, str]) -> None:
    s = _unit(seed_files["systemd/rosorin-mapkeeper.service"])["Service"]
    assert s["Type"] == "notify"
    assert s["NotifyAccess"] == "main"
    assert s["WatchdogSec"] == "30"
    assert s["Restart"] == "on-failure"
    assert s["User"] == "burgerbarn"
    assert s["ExecStart"] == "/opt/mapkeeper/venv/bin/mapkeeper supervise --spec /etc/mapkeeper/rosorin.yaml"
    assert s["ReadWritePaths"] == "/home/burgerbarn/maps"
    assert s["ProtectSystem"] == "strict"
    assert s["ProtectHome"] == "read-only"
    assert s["CapabilityBoundingSet"] == ""
    assert s["RestrictAddressFamilies"] == "AF_UNIX AF_INET AF_INET6 AF_NETLINK"
    text = seed_files["systemd/rosorin-mapkeeper.service"]
    assert "Environment=PYTHONPATH=/opt/ros/humble/lib/python3.10/site-packages:" in text
    assert "Environment=ROS_LOG_DIR=/var/log/rosorin-mapkeeper" in text
    u = _unit(text)["Unit"]
    assert u["BindsTo"] == u["After"] == "rosorin-nav.service"
    assert _unit(text)["Install"]["WantedBy"] == "rosorin-nav.service"


def test_sim_backend_adds_sim_and_needs_no_ros(rendered: Callable[..., dict[str, str]]) -> None:
    files = rendered({"services": {"supervisor_backend": "sim", "watchdog_s": 12.5}})
    s = _unit(files["systemd/rosorin-mapkeeper.service"])["Service"]
    assert s["ExecStart"].endswith(" supervise --spec /etc/mapkeeper/rosorin.yaml --sim")
    assert "PYTHONPATH" not in files["systemd/rosorin-mapkeeper.service"]
    assert s["WatchdogSec"] == "12500ms"


def test_ros_services_run_ros2_launch_through_bash(seed_files: dict[str, str]) -> None:
    nav = _unit(seed_files["systemd/rosorin-nav.service"])
    assert nav["Service"]["ExecStart"] == (
        "/bin/bash -c 'source /opt/ros/humble/setup.bash && source /home/burgerbarn/ros2_ws/install/setup.bash"
        " && exec ros2 launch /home/burgerbarn/ros2_ws/src/rosorin_base/launch/nav.launch.py'"
    )
    assert nav["Unit"]["Requires"] == "rosorin-base.service"
    assert "Conflicts" not in nav["Unit"]


def test_exploration_stops_navigation_before_it_maps_and_starts_it_again(seed_files: dict[str, str]) -> None:
    """No Conflicts=: exploring on the running navigation needs it. A mapping run stops navigation in its
    privileged prepare step, which waits until navigation has stopped (issue 10.12)."""
    explore = _unit(seed_files["systemd/rosorin-explore.service"])
    s = explore["Service"]
    assert s["ExecStartPre"] == "+/bin/bash /home/burgerbarn/setup/explore_run.sh --prepare"
    assert s["ExecStart"] == "/bin/bash /home/burgerbarn/setup/explore_run.sh"
    assert s["ExecStopPost"] == "+/bin/systemctl --no-block start rosorin-nav.service rosorin-mapkeeper.service"
    assert "Conflicts" not in explore["Unit"]
    assert explore["Unit"]["After"] == "rosorin-base.service rosorin-nav.service"
    # the prepare step may wait for both stops (supervisor 60 s + navigation 30 s) within its own 120 s
    assert int(s["TimeoutStartSec"]) > 120
    assert "STOP_TIMEOUT=${STOP_TIMEOUT:-120}" in seed_files["scripts/explore_run.sh"]
