"""The units: `systemd-analyze verify` prints nothing at all, the supervisor's exposure is at most 4.0.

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
MAX_EXPOSURE = 4.0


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


def test_supervisor_exposure_is_at_most_4(tmp_path: Path, seed_files: dict[str, str]) -> None:
    tool = need_tool("systemd-analyze")
    unit = tmp_path / "rosorin-mapkeeper.service"
    unit.write_text(seed_files["systemd/rosorin-mapkeeper.service"])
    proc = subprocess.run([tool, "security", "--offline=yes", str(unit)], capture_output=True, text=True, check=False)
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", proc.stdout + proc.stderr)
    assert m, proc.stdout + proc.stderr
    assert float(m.group(1)) <= MAX_EXPOSURE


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
        " && exec ros2 launch rosorin_base nav.launch.py'"
    )
    assert nav["Unit"]["Requires"] == "rosorin-base.service"
    assert nav["Unit"]["Conflicts"] == "rosorin-explore.service"
    explore = _unit(seed_files["systemd/rosorin-explore.service"])
    assert explore["Service"]["ExecStart"] == "/bin/bash /home/burgerbarn/setup/explore_run.sh"
    assert explore["Unit"]["Conflicts"] == "rosorin-nav.service rosorin-mapkeeper.service"
