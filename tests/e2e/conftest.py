"""The robot lab for the end-to-end tests: five real systemd robots, booted once per session.

Every test here is marked ``e2e``. Without root, systemd-nspawn or debootstrap the tests skip with
the reason (they fail instead when CI=true). The lab is torn down at the end of the session and
must leave nothing behind (namespaces, processes, cgroups, mounts, files).
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from scripts.lab import robotlab
from tests.helpers import REPO, need, need_root, need_tool

ROBOTS = 5
LAB_WAIT_S = 3600.0  # the lab is one machine-wide resource: wait for another run to finish
PLAYBOOKS = REPO / "playbooks"


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Mark every test of this folder ``e2e``; its time limit covers waiting for the lab."""
    here = Path(__file__).parent
    for item in items:
        if Path(str(item.fspath)).is_relative_to(here):
            item.add_marker(pytest.mark.e2e)
            item.add_marker(pytest.mark.timeout(LAB_WAIT_S + 900))


@dataclass
class PlayResult:
    """One ansible-playbook run: exit code, output, and the PLAY RECAP counters per host."""

    rc: int
    out: str
    recap: dict[str, dict[str, int]]
    profile: list[dict[str, Any]]

    def changed(self, host: str) -> int:
        """The host's changed= counter."""
        return self.recap[host]["changed"]

    def failed(self, host: str) -> int:
        """The host's failed= counter (plus unreachable=)."""
        return self.recap[host]["failed"] + self.recap[host]["unreachable"]

    def ran_on_robot(self, host: str) -> list[str]:
        """The actions of the tasks that really ran on ``host`` (not skipped, not on the controller)."""
        return [
            r["action"].removeprefix("ansible.builtin.").removeprefix("ansible.legacy.")
            for r in self.profile
            if r["host"] == host
            and r["status"] in {"ok", "changed"}
            and not r["delegated"]
            and r["action"].removeprefix("ansible.builtin.").removeprefix("ansible.legacy.") not in CONTROLLER_ACTIONS
        ]


CONTROLLER_ACTIONS = {
    "set_fact", "assert", "debug", "include_tasks", "include_role", "import_role", "validate_argument_spec", "meta",
}  # fmt: skip
"""Actions that never reach the robot (Ansible runs them on the controller)."""

_RECAP = re.compile(r"^(\S+)\s+:\s+((?:\w+=\d+\s*)+)$", re.MULTILINE)


class LabControl:
    """The booted lab plus helpers to run playbooks and look inside robots (without SSH)."""

    def __init__(self, lab: robotlab.Lab, work: Path) -> None:
        self.lab = lab
        self.work = work
        self.plays = 0

    def play(
        self,
        playbook: str,
        *args: str,
        limit: str | None = None,
        extra: dict[str, str] | None = None,
        check: bool = False,
        inventory: Path | None = None,
    ) -> PlayResult:
        """Run ``playbooks/<playbook>`` against the lab's inventory (or ``inventory``); never raises on failure."""
        argv = [str(Path(sys.executable).parent / "ansible-playbook"), "-i", str(inventory or self.lab.inventory)]
        argv.append(playbook)
        if limit:
            argv += ["-l", limit]
        for k, v in (extra or {}).items():
            argv += ["-e", f"{k}={v}"]
        if check:
            argv += ["--check", "--diff"]
        argv += list(args)
        self.plays += 1
        profile = self.work / f"profile-{self.plays}.json"
        env = dict(os.environ)
        env.update(
            ANSIBLE_CONFIG=str(PLAYBOOKS / "ansible.cfg"),
            ANSIBLE_SSH_CONTROL_PATH_DIR=self.lab.control_path_dir,
            ANSIBLE_NOCOLOR="1",
            ANSIBLE_FORCE_COLOR="0",
            ANSIBLE_CALLBACKS_ENABLED="mapkeeper_profile",
            MAPKEEPER_PROFILE=str(profile),
            PYTHONWARNINGS="ignore::DeprecationWarning",
        )
        proc = subprocess.run(argv, cwd=PLAYBOOKS, env=env, capture_output=True, text=True, timeout=900, check=False)
        out = proc.stdout + proc.stderr
        recap = {
            m.group(1): {k: int(v) for k, v in (kv.split("=") for kv in m.group(2).split())}
            for m in _RECAP.finditer(proc.stdout.split("PLAY RECAP")[-1])
        }
        rows = json.loads(profile.read_text(encoding="utf-8"))["tasks"] if profile.exists() else []
        return PlayResult(proc.returncode, out, recap, rows)

    def sh(self, robot: str, command: str) -> subprocess.CompletedProcess[str]:
        """Run a shell command as root inside a robot (nsenter into its namespaces)."""
        return robotlab.robot_exec(self.lab.robot(robot), ["/bin/sh", "-c", command])

    def out(self, robot: str, command: str) -> str:
        """stdout of :meth:`sh`, which must succeed."""
        r = self.sh(robot, command)
        assert r.returncode == 0, f"{robot}: {command}: {r.returncode} {r.stderr}"
        return r.stdout.strip()

    def sha256(self, robot: str, path: str) -> str:
        """sha256 of a file on a robot."""
        return self.out(robot, f"sha256sum {path}").split()[0]

    def active(self, robot: str, units: Sequence[str]) -> list[str]:
        """``systemctl is-active`` of each unit."""
        r = self.sh(robot, "systemctl is-active " + " ".join(units))
        return r.stdout.split()


@pytest.fixture(scope="session")
def lab(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LabControl]:
    """Five booted robots for the whole session; torn down (and checked clean) at its end."""
    need_root()
    for tool in ("systemd-nspawn", "debootstrap", "nsenter", "ssh", "zstd"):
        need_tool(tool)
    need(Path("/sys/fs/cgroup").is_dir(), "needs cgroups for systemd-nspawn")
    need(shutil.which("ansible-playbook", path=str(Path(sys.executable).parent)) is not None, "needs ansible-core")
    with contextlib.ExitStack() as held:
        try:
            held.enter_context(robotlab.exclusive(wait_s=LAB_WAIT_S))
        except robotlab.LabError as exc:
            pytest.fail(str(exc))
        try:
            lab = robotlab.boot(ROBOTS)
        except robotlab.LabError as exc:
            robotlab.teardown()
            pytest.fail(f"the robot lab did not boot: {exc}")
        try:
            yield LabControl(lab, tmp_path_factory.mktemp("lab"))
        finally:
            robotlab.teardown()
    left = robotlab.leftovers()
    assert not left, f"the lab left things behind: {left}"
