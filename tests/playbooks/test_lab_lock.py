"""The robot lab is held by one run at a time: a second run must not tear the first one's robots down."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from scripts.lab import robotlab


def test_a_second_lab_run_is_refused_with_the_holder(tmp_path: Path) -> None:
    lock = tmp_path / "lab.lock"
    with (
        robotlab.exclusive(lock),
        pytest.raises(robotlab.LabError, match=rf"in use by pid {os.getpid()}"),
        robotlab.exclusive(lock),
    ):
        pass
    with robotlab.exclusive(lock):  # released after the first holder is done
        pass


def test_a_second_lab_run_waits_for_the_first_then_gives_up(tmp_path: Path) -> None:
    import time

    lock = tmp_path / "lab.lock"
    with robotlab.exclusive(lock):
        t0 = time.monotonic()
        with pytest.raises(robotlab.LabError, match="in use by"), robotlab.exclusive(lock, wait_s=2.5):
            pass
        assert time.monotonic() - t0 >= 2.5


def test_a_child_given_the_lock_holds_it_and_another_process_does_not(tmp_path: Path) -> None:
    import subprocess
    import sys

    from tests.helpers import REPO

    lock = tmp_path / "lab.lock"
    probe = (
        "import sys; from pathlib import Path; from scripts.lab import robotlab\n"
        "try:\n    with robotlab.exclusive(Path(sys.argv[1])): print('held')\n"
        "except robotlab.LabError as e: print('refused:', e)\n"
    )

    def child(env_fd: int | None) -> str:
        env = dict(os.environ, PYTHONPATH=str(REPO))
        if env_fd is not None:
            env[robotlab.LOCK_FD_ENV] = str(env_fd)
        proc = subprocess.run(
            [sys.executable, "-c", probe, str(lock)],
            env=env,
            pass_fds=() if env_fd is None else (env_fd,),
            capture_output=True,
            text=True,
            timeout=60,
            check=True,
        )
        return proc.stdout.strip()

    with robotlab.exclusive(lock) as fd:
        assert child(fd) == "held"  # `robotlab.py up` run by a test that holds the lab
        assert child(None).startswith(f"refused: the robot lab is in use by pid {os.getpid()}")
        assert lock.read_text().startswith(f"pid {os.getpid()}:"), "the child does not take over the holder line"
    assert child(None) == "held"
