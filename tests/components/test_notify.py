"""systemd integration: READY / WATCHDOG / STATUS on a real NOTIFY_SOCKET, the fallback, the journal."""

from __future__ import annotations

import contextlib
import importlib.util
import itertools
import logging
import os
import signal
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapkeeper.components.notify import Notifier, setup_logging
from tests.components.conftest import store_of, write_spec
from tests.components.simctl import Datagrams, SimProcess, short_dir
from tests.helpers import need


@pytest.fixture
def notify_socket() -> Iterator[tuple[socket.socket, Path]]:
    d = short_dir()
    path = d / "notify"
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(str(path))
    s.settimeout(0.2)
    try:
        yield s, path
    finally:
        s.close()


def read_until(s: socket.socket, want: set[str], timeout: float = 60.0) -> list[str]:
    """Datagrams until every key in ``want`` was seen (polling, generous timeout)."""
    got: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            msg = s.recv(4096).decode()
        except TimeoutError:
            continue
        got.extend(msg.split("\n"))
        if all(any(line.startswith(k) for line in got) for k in want):
            return got
    raise TimeoutError(f"saw {got}, wanted {want}")


def test_supervise_sends_ready_watchdog_status_and_stops_cleanly(
    tmp_path: Path, maps_dir: Path, notify_socket: tuple[socket.socket, Path]
) -> None:
    s, path = notify_socket
    spec = write_spec(tmp_path, maps_dir)
    p = SimProcess(
        "supervise",
        spec,
        maps_dir,
        sock_dir=path.parent,
        env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "400000"},
    )
    try:
        got = read_until(s, {"READY=1", "WATCHDOG=1", "STATUS="})
        ready = got.index("READY=1")
        statuses = [line for line in got if line.startswith("STATUS=")]
        assert statuses, got
        assert got.count("WATCHDOG=1") >= 1
        # the status follows the state: placing/ready, then mapping once the scan confirms the pose
        more = read_until(s, {"STATUS=ready, mapping"}) if "STATUS=ready, mapping" not in got else []
        assert any(x.startswith("STATUS=ready, mapping") for x in got + more)
        assert ready >= 0
        # the watchdog keeps coming at half WATCHDOG_USEC
        n = 0
        deadline = time.monotonic() + 30
        while n < 3 and time.monotonic() < deadline:
            with contextlib.suppress(TimeoutError):
                n += s.recv(4096).decode().split("\n").count("WATCHDOG=1")
        assert n >= 3
        p.proc.send_signal(signal.SIGTERM)
        assert "STOPPING=1" in read_until(s, {"STOPPING=1"})
        assert p.proc.wait(timeout=60) == 0
        [stop] = [ln for ln in p.output().splitlines() if "stopping: no further saves" in ln]
        assert stop.endswith(("switching slam_toolbox to localization", "staying in localization"))
    finally:
        p.close()


def test_no_ready_until_the_first_mode_call_succeeded(
    tmp_path: Path, notify_socket: tuple[socket.socket, Path]
) -> None:
    # no maps directory: the process refuses before talking to slam_toolbox, and never says READY
    s, path = notify_socket
    spec = write_spec(tmp_path, tmp_path / "nope")
    from tests.helpers import run_cli

    r = run_cli("supervise", "--spec", spec, "--sim", env={"NOTIFY_SOCKET": str(path)}, timeout=60)
    assert r.code == 2
    assert "maps directory does not exist" in r.err
    assert "Traceback" not in r.err
    with pytest.raises(TimeoutError):
        s.recv(4096)


def test_socket_fallback_without_systemd_python(
    notify_socket: tuple[socket.socket, Path], monkeypatch: pytest.MonkeyPatch
) -> None:
    s, path = notify_socket
    monkeypatch.setenv("NOTIFY_SOCKET", str(path))
    monkeypatch.setenv("WATCHDOG_USEC", "30000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    n = Notifier(use_systemd=False)
    assert n.backend == "socket"
    assert n.watchdog_interval_s == 15.0
    n.ready("placing")
    assert s.recv(4096) == b"READY=1\nSTATUS=placing"
    n.status("placing")  # unchanged: not sent again
    n.status("ready, mapping")
    assert s.recv(4096) == b"STATUS=ready, mapping"
    n.watchdog()
    assert s.recv(4096) == b"WATCHDOG=1"


def test_socket_fallback_reaches_an_abstract_socket(monkeypatch: pytest.MonkeyPatch) -> None:
    name = f"mapkeeper-test-{os.getpid()}"
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        s.bind("\0" + name)
        s.settimeout(5)
        monkeypatch.setenv("NOTIFY_SOCKET", "@" + name)
        Notifier(use_systemd=False).watchdog()
        assert s.recv(4096) == b"WATCHDOG=1"


def test_watchdog_for_another_pid_is_not_ours(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WATCHDOG_USEC", "30000000")
    monkeypatch.setenv("WATCHDOG_PID", "1")
    assert Notifier(use_systemd=False).watchdog_interval_s is None


def test_logs_go_to_the_journal_only_when_journal_stream_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    need(importlib.util.find_spec("systemd") is not None, "needs systemd-python (scripts/dev.sh installs it)")
    root = logging.getLogger()
    saved = (root.level, list(root.handlers))
    try:
        monkeypatch.delenv("JOURNAL_STREAM", raising=False)
        assert setup_logging() == "stderr"
        monkeypatch.setenv("JOURNAL_STREAM", "8:12345")
        assert setup_logging() == "journal"
        handler = type(root.handlers[0])
        assert (handler.__module__, handler.__name__) == ("systemd.journal", "JournalHandler")
        logging.getLogger("mapkeeper.test").info("journal.send silently does nothing without journald")
    finally:
        for h in list(root.handlers):
            root.removeHandler(h)
        root.setLevel(saved[0])
        for h in saved[1]:
            root.addHandler(h)


def test_no_watchdog_gap_longer_than_half_watchdogsec_across_a_slow_load(
    tmp_path: Path, maps_dir: Path, notify_socket: tuple[socket.socket, Path]
) -> None:
    """Issue 10.7: a load is a lock wait, a slow deserialize and the wait for the graph markers (5 + 5 + up to
    5 s here, up to 10 + 5 + 12 s on a robot) against WatchdogSec; the longest gap between two WATCHDOG=1
    must stay at most half of WatchdogSec. The slow load is the reload after slam_toolbox respawned.

    WatchdogSec 8 s here (kicks every 2 s, 4 s allowed) with each stall longer than the 4 s allowed, so a
    path without keepalives fails while a loaded machine's late timer turn (seen: over 1 s late) does not."""
    s, path = notify_socket
    usec = 8_000_000
    limit = usec / 1e6 / 2.0
    spec = write_spec(tmp_path, maps_dir)
    p = SimProcess(
        "supervise", spec, maps_dir, sock_dir=path.parent, env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": str(usec)}
    )
    grams = Datagrams(s)
    try:
        p.wait_status(lambda st: st["mapping"] is True, "mapping after boot")
        p.run("stall-deserialize 5", "kill-slam")
        p.wait_status(lambda st: st["state"] == "slam_toolbox gone", "the node gone")
        other = store_of(maps_dir)  # a restore holding the store lock while the new node comes up
        held = contextlib.ExitStack()
        held.enter_context(other.lock("test: a restore"))
        t0 = time.monotonic()
        threading.Timer(5.0, held.close).start()
        p.cmd("start-slam")
        p.wait_status(lambda st: st["mapping"] is True and st["slam_restarts"] == 1, "mapping on the new node")
        t1 = time.monotonic()
        kicks = grams.kicks(t0 - limit, t1)
    finally:
        grams.close()
        p.close()
    assert t1 - t0 > 10.0, f"the load was not slow ({t1 - t0:.1f} s): the test would prove nothing"
    gaps = [b - a for a, b in itertools.pairwise(kicks)]
    worst = max(gaps)
    print(f"MEASURED watchdog_max_gap_s {worst:.3f} over a {t1 - t0:.1f} s load, WatchdogSec {usec / 1e6:g} s")
    assert kicks[0] <= t0 and kicks[-1] >= t1 - limit, "kicks cover the whole load"
    assert worst <= limit, f"{worst:.2f} s without WATCHDOG=1 (limit {limit:g} s): gaps {[round(g, 2) for g in gaps]}"
