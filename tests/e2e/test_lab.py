"""The lab itself: robots come up answering SSH with pinned keys, and a crashed lab is cleaned up by name.

Runs before test_playbooks.py (file order), while the session's lab is not booted yet.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from scripts.lab import robotlab
from tests.helpers import REPO, need_root, need_tool

LAB = [sys.executable, str(REPO / "scripts" / "lab" / "robotlab.py")]


def _lab(*args: str, lock_fd: int | None = None) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ)
    if lock_fd is not None:  # the test holds the lab; its commands share that hold
        env[robotlab.LOCK_FD_ENV] = str(lock_fd)
    return subprocess.run(
        [*LAB, *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        env=env,
        pass_fds=() if lock_fd is None else (lock_fd,),
    )


@pytest.fixture
def root_and_nspawn() -> None:
    need_root()
    need_tool("systemd-nspawn")
    need_tool("debootstrap")


@pytest.mark.usefixtures("root_and_nspawn")
def test_a_lab_left_running_is_removed_by_down_and_down_is_idempotent() -> None:
    # The test holds the lab from `up` to the last `down`: another run waiting for it cannot boot in between.
    with robotlab.exclusive(wait_s=3600.0) as lock:
        up = _lab("up", "--robots", "2", lock_fd=lock)  # exits with the robots running: what a crash leaves
        assert up.returncode == 0, up.stderr
        lab = robotlab.load_lab()
        for robot in lab.robots:
            who = _lab("ssh", robot.name, "--", "id", "-un", "&&", "sudo", "-n", "systemctl", "is-system-running")
            assert who.stdout.split() == [robot.user, "running"], who.stderr
        # Host keys are pinned: a robot presenting another key is refused (StrictHostKeyChecking=yes).
        known = Path(lab.known_hosts)
        lines = known.read_text(encoding="utf-8").splitlines()
        swapped = lines[1].replace(lab.robots[1].address, lab.robots[0].address)
        known.write_text("\n".join([swapped, *lines[1:]]) + "\n", encoding="utf-8")
        refused = _lab("ssh", lab.robots[0].name, "--", "true")
        assert refused.returncode != 0 and "host key" in refused.stderr.lower()
        assert robotlab.leftovers(), "a running lab shows up in leftovers()"

        down = _lab("down", lock_fd=lock)
        assert down.returncode == 0, down.stdout + down.stderr
        counts = json.loads(down.stdout.splitlines()[0])
        assert counts["containers"] == 2 and counts["netns"] == 3
        assert robotlab.leftovers() == []
        again = _lab("down", lock_fd=lock)
        assert again.returncode == 0 and robotlab.leftovers() == []
