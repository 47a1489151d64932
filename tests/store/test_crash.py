"""Crash consistency: SIGKILL the saving process at random instants, again and again.

After every kill the kept pair must be complete and match its manifest, every version the
saver reported as committed must still be there, and the store must verify clean.
"""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from mapkeeper.errors import StoreError
from tests.helpers import REPO
from tests.store.storekit import ORIGINAL, make_store, sha256, write_first_map

KILLS = 200
MIN_SAVES = 200


def _spawn(root: Path, seed: int) -> subprocess.Popen[str]:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-m", "tests.store.saver", str(root), str(seed)],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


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
    assert make_store(tmp_path).install_first(ORIGINAL)
    rng = random.Random(20261006)
    committed: dict[str, int] = {}
    kills = 0
    while kills < KILLS or len(committed) < MIN_SAVES:
        proc = _spawn(tmp_path, kills)
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert first.strip() == "ready", f"saver did not start: {first!r} {proc.stderr.read() if proc.stderr else ''}"
        time.sleep(rng.uniform(0.0, 0.05))
        proc.send_signal(signal.SIGKILL)
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == -signal.SIGKILL, err
        for line in out.splitlines():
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
    assert len(committed) >= MIN_SAVES and kills >= KILLS
