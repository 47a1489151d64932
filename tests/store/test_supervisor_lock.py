"""One supervisor per maps folder (issue 14.2): a second one is refused, naming the first.

Two real `mapkeeper supervise --sim` processes on one folder: the first holds
``.mapkeeper/supervisor.lock`` for its whole life; the second exits 2 with the first's pid, user,
command and start time, and saves nothing.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mapkeeper.store import SupervisorRunning
from tests.components.conftest import make_first_map, store_of, write_spec
from tests.helpers import REPO, run_cli


def _env() -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    env.pop("MAPKEEPER_SPEC", None)
    return env


def _wait_for_holder(lock: Path, pid: int, timeout_s: float = 60.0) -> dict[str, object]:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            doc: dict[str, object] = json.loads(lock.read_text(encoding="utf-8"))
            if doc.get("pid") == pid:
                return doc
        except (OSError, ValueError):
            pass
        time.sleep(0.1)
    raise AssertionError(f"the first supervisor (pid {pid}) never took {lock}")


def test_a_second_supervisor_on_one_folder_exits_2_naming_the_first(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    make_first_map(maps)
    spec = write_spec(tmp_path, maps)
    (tmp_path / "long.txt").write_text("wait 120\nstop\n", encoding="utf-8")
    before = [v.stamp for v in store_of(maps).versions()]
    first = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "mapkeeper",
            "supervise",
            "--spec",
            str(spec),
            "--sim",
            "--scenario",
            str(tmp_path / "long.txt"),
        ],
        cwd=REPO,
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        holder = _wait_for_holder(maps / ".mapkeeper" / "supervisor.lock", first.pid)
        assert ("supervise" in str(holder["command"]) and holder["user"] == "root") or holder["user"]
        r = run_cli("supervise", "--spec", spec, "--sim", "--scenario", tmp_path / "long.txt")
        assert r.code == 2, r.err
        assert "another supervisor already runs on this maps folder" in r.err, r.err
        assert f"pid {first.pid} (user {holder['user']}, command " in r.err and "since 20" in r.err, r.err
        assert "Traceback" not in r.err and r.out == ""
        assert first.poll() is None, "the first supervisor must keep running"
    finally:
        first.send_signal(signal.SIGTERM)
        _, err = first.communicate(timeout=60)
    assert first.returncode == 0, err
    assert [v.stamp for v in store_of(maps).versions()] == before  # no drive: neither of them saved
    # the first one is gone: the lock is free again
    store_of(maps).claim_supervisor("test").release()


def test_the_lock_is_per_folder_and_dropped_with_the_process(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    make_first_map(maps)
    a = store_of(maps)
    a.claim_supervisor("mapkeeper supervise (a)")
    b = store_of(maps)
    with pytest.raises(SupervisorRunning, match=r"pid \d+ \(user \w+, command 'mapkeeper supervise \(a\)', since "):
        b.claim_supervisor("mapkeeper supervise (b)")
    assert b.supervisor_holder() is not None and b.supervisor_holder().pid == os.getpid()  # type: ignore[union-attr]
    # the writer lock stays free meanwhile: a supervisor takes it only around each save
    assert not b.is_locked()
    a.claim_supervisor().release()
    b.claim_supervisor("mapkeeper supervise (b)").release()
    # a killed holder frees it too (the kernel drops flock with the descriptor)
    code = "import sys, time; from tests.components.conftest import store_of; from pathlib import Path; "
    code += f"store_of(Path({str(maps)!r})).claim_supervisor('child'); print('held', flush=True); time.sleep(60)"
    child = subprocess.Popen([sys.executable, "-c", code], cwd=REPO, env=_env(), stdout=subprocess.PIPE, text=True)
    assert child.stdout is not None and child.stdout.readline().strip() == "held"
    with pytest.raises(SupervisorRunning, match="command 'child'"):
        store_of(maps).claim_supervisor()
    child.kill()
    child.communicate(timeout=30)
    store_of(maps).claim_supervisor("after the kill").release()
