"""Run one fuzz case in a forked child with a deadline and a memory limit; say how many ran (fuzz suites).

A case that hangs is killed at the deadline, one that allocates without bound meets an address-space
limit (a MemoryError in the child, reported as an uncaught exception), and a crash is reported
instead of taking the test run down. The parent imports what the cases need first (``warm_up``), so
each child starts warm: a fork costs milliseconds, a cold import of the CLI's modules does not.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import resource
import select
import signal
import traceback
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import pytest

from tests.helpers import run_cli_here

__all__ = ["ADDRESS_SPACE_EXTRA", "in_child", "print_cases", "run_cli_here"]

ADDRESS_SPACE_EXTRA = 3 << 30
"""A case may map 3 GiB beyond what the test process already has."""

T = TypeVar("T")


def _limit_memory() -> None:
    pages = int(Path("/proc/self/statm").read_text().split()[0])
    limit = pages * resource.getpagesize() + ADDRESS_SPACE_EXTRA
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def in_child(fn: Callable[[], T], *, deadline_s: float, warm_up: Callable[[], None] | None = None) -> T:
    """Run ``fn`` in a forked child under ``deadline_s`` and a memory limit; its (picklable) result.

    Fails the test with the reason when the child raises (its traceback), hangs or dies.
    """
    if warm_up is not None:
        warm_up()
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        os.close(read_fd)
        try:
            _limit_memory()
            payload = pickle.dumps(("ok", fn()))
        except BaseException:
            payload = pickle.dumps(("raised", traceback.format_exc()))
        with os.fdopen(write_fd, "wb") as f:
            f.write(payload)
        os._exit(0)
    os.close(write_fd)
    chunks: list[bytes] = []
    with os.fdopen(read_fd, "rb") as f:
        while True:
            ready, _, _ = select.select([f], [], [], deadline_s)
            if not ready:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                pytest.fail(f"case still running after {deadline_s} s (a hang)")
            chunk = os.read(f.fileno(), 1 << 16)
            if not chunk:
                break
            chunks.append(chunk)
    _, status = os.waitpid(pid, 0)
    if not chunks:
        pytest.fail(f"the case died without a result (wait status {status})")
    kind, value = pickle.loads(b"".join(chunks))
    if kind == "raised":
        pytest.fail(f"uncaught exception (a traceback at the CLI):\n{value}")
    result: T = value
    return result


def print_cases(request: pytest.FixtureRequest, suite: str, tried: Counter[str]) -> None:
    """Print ``suite: N cases tried (kind n, ...)`` past pytest's capture, so that it shows in every run."""
    text = f"{suite}: {sum(tried.values())} cases tried ({', '.join(f'{k} {v}' for k, v in sorted(tried.items()))})"
    capture = request.config.pluginmanager.getplugin("capturemanager")
    with capture.global_and_fixture_disabled() if capture is not None else contextlib.nullcontext():
        print(f"\n{text}")
