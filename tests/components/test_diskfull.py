"""Issue 14.7: the disk is 100 % full. The supervisor keeps running and keeps the kept map, says so in its
STATUS= and its journal, and saves the drive once there is room again. A real full filesystem: a small
tmpfs, filled to the last byte (root only; skipped with the reason otherwise, failed under CI=true)."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.components.conftest import make_first_map, store_of, write_spec
from tests.components.simctl import SimProcess, short_dir
from tests.helpers import need_root, need_tool


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    need_root()
    mount = need_tool("mount")
    where = tmp_path / "fs"
    where.mkdir()
    r = subprocess.run(
        [mount, "-t", "tmpfs", "-o", "size=40m", "tmpfs", str(where)], check=False, capture_output=True, text=True
    )
    if r.returncode != 0:
        pytest.fail(f"cannot mount a tmpfs as root: {r.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def fill(fs: Path) -> Path:
    """Write a file until the filesystem has no byte left; the file's path (delete it to make room)."""
    filler = fs / "filler"
    fd = os.open(filler, os.O_WRONLY | os.O_CREAT, 0o600)
    try:
        for size in (1 << 20, 4096, 1):
            with contextlib.suppress(OSError):
                while True:
                    os.write(fd, b"\0" * size)
    finally:
        os.close(fd)
    assert shutil.disk_usage(fs).free == 0
    return filler


def test_a_full_disk_fails_the_save_keeps_the_map_reports_it_and_retries_later(tmp_path: Path, small_fs: Path) -> None:
    maps = small_fs / "maps"
    make_first_map(maps)
    store = store_of(maps)
    kept = store.kept_version()
    spec = write_spec(tmp_path, maps)
    sock = short_dir()
    notify = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    notify.bind(str(sock / "notify"))
    notify.settimeout(0.1)
    env = {"NOTIFY_SOCKET": str(sock / "notify")}
    p = SimProcess("supervise", spec, maps, sock_dir=sock, world=tmp_path / "world.json", env=env)
    try:
        p.wait_status(lambda s: s["mapping"] is True, "mapping")
        filler = fill(small_fs)
        p.run("speed 0", "enable", "drive 0.2 0 5", "disable", "wait 7")
        st = p.wait_status(lambda s: s["last_save"] is not None, "the failed save")
        assert st["last_save"]["ok"] is False and st["last_save"]["why"] == "after a drive", st
        # whichever write hit the full disk first, slam_toolbox's (answering 255) or the store's, says so
        assert "no space left on the device (disk full)" in st["last_save"]["result"], st
        assert p.proc.poll() is None, "the supervisor keeps running"
        assert st["mapping"] is True and st["state"] == "ready"
        assert store.kept_version() == kept and store.verify() == [], "the kept map is untouched"
        statuses = []
        with contextlib.suppress(TimeoutError):
            while True:
                statuses += [ln for ln in notify.recv(4096).decode().split("\n") if ln.startswith("STATUS=")]
        assert any("last save FAILED (after a drive)" in s for s in statuses), statuses
        [line] = [ln for ln in p.output().splitlines() if "map NOT kept (after a drive)" in ln]
        assert "trying again in 300 s" in line and "Traceback" not in p.output()

        # room again: the next try keeps the drive
        filler.unlink()
        p.run("wait 310")
        st = p.wait_status(lambda s: s["last_save"]["ok"] is True, "the save tried again")
        v = store.kept_version()
        assert v is not None and v != kept and v.why == "after a drive" and 0.9 < v.driven_m < 1.1
        assert store.verify() == []
        assert p.terminate() == 0
    finally:
        p.close()
        notify.close()
