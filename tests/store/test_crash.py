"""Crash consistency: SIGKILL the saving process at random instants, again and again.

After every kill the kept pair must be complete and match its manifest, every version the
saver reported as committed must still be there, and the store must verify clean.
"""

from __future__ import annotations

import os
import random
import select
import signal
import time
from pathlib import Path

from mapkeeper.errors import StoreError
from tests.store import saver
from tests.store.storekit import ORIGINAL, make_store, sha256, write_first_map

KILLS = int(os.environ.get("CRASH_KILLS", "200"))
MIN_SAVES = int(os.environ.get("CRASH_SAVES", "200"))


def _fork_saver(root: Path, seed: int) -> tuple[int, int]:
    """Fork a child running the save loop; return its pid and the read end of its report pipe."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: save until killed; never return into pytest
        try:
            os.close(r)
            saver.run(root, seed, w)
        finally:
            os._exit(70)
    os.close(w)
    return pid, r


def _read_all(fd: int) -> str:
    chunks = []
    while chunk := os.read(fd, 65536):
        chunks.append(chunk)
    os.close(fd)
    return b"".join(chunks).decode()


def _check(root: Path, committed: dict[str, int]) -> int:
    store = make_store(root, history=100_000)
    kept = store.kept_version()
    assert kept is not None, "no kept version after a kill"
    for name in store.graph_names:
        p = root / name
        assert p.is_file(), f"{name} does not resolve after a kill"
        assert sha256(p) == kept.files[name].sha256, f"{name} does not match the kept manifest {kept.stamp}"
    stamps = {v.stamp: v.seq for v in store.versions()}
    lost = {s for s in committed if s not in stamps}
    assert not lost, f"committed versions lost: {sorted(lost)}"
    assert kept.seq >= max(committed.values(), default=0), "the kept version is older than a committed one"
    problems = store.verify()
    assert problems == [], [p.format() for p in problems]
    return kept.seq


def test_sigkill_during_saves_never_loses_the_kept_pair(tmp_path: Path) -> None:
    write_first_map(tmp_path, graph=20_000)
    installer = make_store(tmp_path)
    assert installer.install_first(ORIGINAL)
    installer.close()  # no thread of ours may be alive when the test forks
    rng = random.Random(20261006)
    committed: dict[str, int] = {}
    kills = 0
    while kills < KILLS or len(committed) < MIN_SAVES:
        pid, fd = _fork_saver(tmp_path, kills)
        ready, _, _ = select.select([fd], [], [], 30.0)
        first = os.read(fd, 6) if ready else b""
        if first != b"ready\n":
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise AssertionError(f"saver did not start within 30 s: {first!r}")
        time.sleep(rng.uniform(0.0, 0.25))  # a save takes 10-80 ms here: kills land everywhere
        os.kill(pid, signal.SIGKILL)
        _, status = os.waitpid(pid, 0)
        assert os.WIFSIGNALED(status) and os.WTERMSIG(status) == signal.SIGKILL, f"saver ended early: {status}"
        for line in _read_all(fd).splitlines():
            _, stamp, seq = line.split()
            committed[stamp] = int(seq)
        kills += 1
        _check(tmp_path, committed)
    # a last writer recovers whatever the kills left behind, and the store is whole
    store = make_store(tmp_path, history=100_000)
    try:
        with store.lock("checker"), store.begin_save("periodic") as txn:
            txn.abort()
    except StoreError as exc:  # pragma: no cover - would be the bug this test looks for
        raise AssertionError(exc) from exc
    assert not any(store.staging.iterdir())
    assert not [d for d in store.history_dir.iterdir() if d.name.startswith(".")]
    assert _check(tmp_path, committed) >= len(committed)
    print(f"crash test: {kills} kills, {len(committed)} committed saves")
    assert len(committed) >= MIN_SAVES and kills >= KILLS
