"""Concurrency: one writer at a time; a second one is refused naming the holder, or waits its turn."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from mapkeeper.errors import StoreLocked
from tests.helpers import REPO
from tests.store.storekit import ORIGINAL, make_store, save, write_first_map


def _holder(root: Path, owner: str, saves: int, *, hold: bool = True) -> subprocess.Popen[str]:
    """hold=True: keep the lock until a line arrives on stdin; False: release right after the saves."""
    return subprocess.Popen(
        [sys.executable, "-m", "tests.store.holder", str(root), owner, str(saves)],
        cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        stdin=subprocess.PIPE if hold else subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture
def root(tmp_path: Path) -> Path:
    write_first_map(tmp_path)
    assert make_store(tmp_path).install_first(ORIGINAL)
    return tmp_path


def test_second_writer_is_refused_with_the_holder(root: Path) -> None:
    proc = _holder(root, "supervisor", 0)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
        s = make_store(root)
        before = s.kept_version()
        assert s.is_locked()
        with pytest.raises(StoreLocked, match=rf"locked by supervisor \(pid {proc.pid}, since "):
            s.begin_save("after a drive")
        with pytest.raises(StoreLocked, match="supervisor"):
            s.restore(before.stamp, navigation_active=lambda: False)  # type: ignore[union-attr]
        assert s.kept_version() == before
    finally:
        proc.communicate("\n", timeout=30)
    assert proc.returncode == 0
    assert not make_store(root).is_locked()


def test_kill_of_the_holder_releases_the_lock(root: Path) -> None:
    proc = _holder(root, "supervisor", 0)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "locked"
    proc.kill()
    proc.communicate(timeout=30)
    save(make_store(root), graph=41_000, seed=3)


def test_two_writers_at_once_are_serialized(root: Path) -> None:
    a = _holder(root, "writer-a", 15, hold=False)
    b = _holder(root, "writer-b", 15, hold=False)
    outs = [p.communicate(timeout=120) for p in (a, b)]
    assert a.returncode == b.returncode == 0, [o[1] for o in outs]
    committed = [ln.split()[1] for out, _ in outs for ln in out.splitlines() if ln.startswith("committed")]
    s = make_store(root, history=1000)
    versions = s.versions()
    assert len(committed) == 30 and set(committed) <= {v.stamp for v in versions}
    seqs = [v.seq for v in versions]
    assert len(seqs) == len(set(seqs)) == 31
    # each writer's saves are consecutive: the lock was held for the whole batch
    order = [v.stamp for v in sorted(versions, key=lambda v: v.seq)][1:]
    first_batch = set(order[:15])
    assert first_batch in ({*committed[:15]}, {*committed[15:]})
    assert s.verify() == []
