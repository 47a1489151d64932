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
