"""A read-only, not-writable or full maps folder (issue 14.7): exit 2, one line naming the folder and the
cause, no traceback, nothing changed or lost.

Tests run as root here, which writes anywhere a mode says no: the read-only case uses a read-only bind
mount, the not-writable case drops to another uid with setpriv, the full case a small tmpfs.
"""

from __future__ import annotations

import os
import pickle
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapkeeper.errors import StoreError
from mapkeeper.store import MapStore, StoreDiskFull, StoreNotWritable, export_store
from tests.helpers import CliResult, need_root, need_tool, run_cli, run_cli_here
from tests.store.bundlekit import snapshot_tree
from tests.store.storekit import (
    ORIGINAL,
    fake_systemctl,
    make_store,
    save,
    sha256,
    write_first_map,
    write_image,
    write_spec,
)

OTHER_UID = 4243


def _mount(*args: str) -> None:
    subprocess.run([need_tool("mount"), *args], check=True)


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], check=False)


def _prepare(maps: Path) -> MapStore:
    write_first_map(maps)
    s = make_store(maps)
    assert s.install_first(ORIGINAL)
    save(s, graph=41_000, seed=3)
    s.tidy_wait()
    return s


def _kept_sums(maps: Path) -> dict[str, str]:
    return {n: sha256(maps / n) for n in ("room.posegraph", "room.data", "room_live.yaml", "room_live.pgm")}


def _one_clean_line(r: CliResult, *words: str) -> None:
    assert r.code == 2, (r.code, r.out, r.err)
    assert "Traceback" not in r.err and len(r.err.strip().splitlines()) == 1, r.err
    for w in words:
        assert w in r.err, (w, r.err)


class Folder:
    """A prepared store, a spec pointing at ``view`` (the same folder, maybe through a read-only mount)."""

    def __init__(self, tmp: Path, view: Path, maps: Path) -> None:
        self.tmp, self.view, self.maps = tmp, view, maps
        self.spec = write_spec(tmp / "robot.yaml", view)
        self.env = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(tmp, active=False))}
        self.bundle = export_store(make_store(maps), tmp / "backup.tar").path
        self.remap = tmp / "remap"
        self.remap.mkdir()
        (self.remap / "new.posegraph").write_bytes(b"g" * 1000)
        (self.remap / "new.data").write_bytes(b"d" * 100)
        write_image(self.remap / "new")
        self.stamp = make_store(maps).versions()[-1].stamp

    def writers(self) -> list[tuple[str, ...]]:
        """Every writing verb, with arguments that would succeed on a writable folder."""
        return [
            ("install-first",),
            ("restore", self.stamp),
            ("commit-remap", str(self.remap)),
            ("import", str(self.bundle), "--replace"),
            ("stamp", str(self.view / "home_pose.json")),
        ]


@pytest.fixture
def read_only(tmp_path: Path) -> Iterator[Folder]:
    need_root()
    maps, view = tmp_path / "maps", tmp_path / "ro"
    maps.mkdir()
    view.mkdir()
    _prepare(maps)
    (maps / "home_pose.json").write_text('{"x": 0, "y": 0, "yaw": 0}\n')
    _mount("--bind", str(maps), str(view))
    try:
        _mount("-o", "remount,bind,ro", str(view))
        yield Folder(tmp_path, view, maps)
    finally:
        _umount(view)


def test_a_read_only_maps_folder_refuses_every_writer_in_one_line(read_only: Folder) -> None:
    f = read_only
    before, tree = _kept_sums(f.maps), snapshot_tree(f.maps)
    for verb in f.writers():
        r = run_cli("maps", *verb, "--spec", f.spec, env=f.env)
        _one_clean_line(r, str(f.view), "Read-only file system")
    assert _kept_sums(f.maps) == before and snapshot_tree(f.maps) == tree
    # reading still works on a read-only folder
    assert run_cli("maps", "verify", "--spec", f.spec, env=f.env).code == 0
    assert run_cli("maps", "list", "--spec", f.spec, env=f.env).code == 0


def test_the_api_raises_store_not_writable(read_only: Folder) -> None:
    s = make_store(read_only.view)
    with pytest.raises(StoreNotWritable, match="cannot take the store lock, nothing was changed: Read-only"):
        s.begin_save("after a drive")
    with pytest.raises(StoreNotWritable, match="Read-only"):
        s.restore(read_only.stamp, navigation_active=lambda: False)


@pytest.fixture
def not_writable() -> Iterator[Folder]:
    """A store owned by root (0755) in a place another user can reach; the CLI runs as that user."""
    need_root()
    top = Path(tempfile.mkdtemp(dir="/var/tmp", prefix="mapkeeper_ro_"))
    try:
        top.chmod(0o755)
        maps = top / "maps"
        maps.mkdir()
        _prepare(maps)
        (maps / "home_pose.json").write_text('{"x": 0, "y": 0, "yaw": 0}\n')
        f = Folder(top, maps, maps)
        for p in (f.spec, f.bundle, f.remap, *f.remap.iterdir(), top / "systemctl"):
            p.chmod(0o755 if p.is_dir() or p.name == "systemctl" else 0o644)
        yield f
    finally:
        shutil.rmtree(top, ignore_errors=True)


def _as_other_user(*args: str | Path, env: dict[str, str]) -> CliResult:
    """`mapkeeper ARGS` as uid OTHER_UID: a forked child drops root and runs the CLI's entry point.

    In-process rather than exec'd: the interpreter may live where another user cannot read it (a
    pyenv build under /root, as in `dev.sh compat`), and what is tested is the store's code, not that.
    """
    read_fd, write_fd = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: never returns into pytest
        code, out, err = 70, "", ""
        try:
            os.close(read_fd)
            os.setgroups([])
            os.setgid(OTHER_UID)
            os.setuid(OTHER_UID)
            os.environ.update(env)
            os.environ.pop("MAPKEEPER_SPEC", None)
            code, out, err = run_cli_here([str(a) for a in args])
        except BaseException:
            import traceback

            err = traceback.format_exc()
        finally:
            with os.fdopen(write_fd, "wb") as fh:
                fh.write(pickle.dumps((code, out, err)))
            os._exit(0)
    os.close(write_fd)
    with os.fdopen(read_fd, "rb") as fh:
        data = fh.read()
    os.waitpid(pid, 0)
    code, out, err = pickle.loads(data)
    return CliResult(code, out, err)


def test_a_folder_the_user_may_not_write_refuses_every_writer_in_one_line(not_writable: Folder) -> None:
    f = not_writable
    before, tree = _kept_sums(f.maps), snapshot_tree(f.maps)
    for verb in f.writers():
        r = _as_other_user("maps", *verb, "--spec", f.spec, env=f.env)
        _one_clean_line(r, "Permission denied")
        if verb[0] != "stamp":
            assert str(f.maps) in r.err and f"running as uid {OTHER_UID}" in r.err, r.err
    assert _kept_sums(f.maps) == before and snapshot_tree(f.maps) == tree
    r = _as_other_user("maps", "verify", "--spec", f.spec, env=f.env)
    assert r.code == 0, r.err


def test_a_folder_the_user_may_not_read_is_one_line_too(not_writable: Folder) -> None:
    f = not_writable
    (f.maps / "history").chmod(0o700)
    for verb in ("list", "verify"):
        r = _as_other_user("maps", verb, "--spec", f.spec, env=f.env)
        _one_clean_line(r, "Permission denied")


@pytest.fixture
def full_disk(tmp_path: Path) -> Iterator[Path]:
    need_root()
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    _mount("-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mnt))
    try:
        yield mnt
    finally:
        _umount(mnt)


def _fill(mnt: Path) -> None:
    with (mnt / "filler").open("wb") as fh:
        try:
            while True:
                fh.write(b"\0" * 65536)
                fh.flush()
        except OSError:
            pass


def test_a_full_disk_is_store_disk_full_and_loses_nothing(full_disk: Path, tmp_path: Path) -> None:
    maps = full_disk
    write_first_map(maps, graph=300_000, data=40_000)
    s = make_store(maps)
    assert s.install_first(ORIGINAL)
    first = s.kept_version()
    assert first is not None
    save(s, graph=300_500, seed=3)
    s.tidy_wait()
    before = _kept_sums(maps)
    spec = write_spec(tmp_path / "robot.yaml", maps)
    env = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(tmp_path, active=False))}
    _fill(maps)
    with pytest.raises(StoreDiskFull, match="no space left on the device"):
        make_store(maps).restore(first.stamp, navigation_active=lambda: False)
    r = run_cli("maps", "restore", first.stamp, "--spec", spec, env=env)
    _one_clean_line(r, str(maps), "no space left on the device (disk full)")
    assert _kept_sums(maps) == before and make_store(maps).verify() == []
    assert issubclass(StoreDiskFull, StoreError)
    (maps / "filler").unlink()  # room again: the same restore works
    assert run_cli("maps", "restore", first.stamp, "--spec", spec, env=env).code == 0
    assert sha256(maps / "room.posegraph") == first.files["room.posegraph"].sha256
