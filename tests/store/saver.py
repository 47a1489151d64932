"""A saving process for the crash test: saves in a loop, reporting each committed stamp, until killed.

:func:`run` is the loop (the test forks a child that runs it and SIGKILLs it at a random
instant); ``python -m tests.store.saver STORE_ROOT SEED`` runs it standalone. It reports
``ready`` once set up, then ``committed <stamp> <seq>`` after every commit() that returned.
"""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import mapkeeper.maps.io  # noqa: F401  (imported up front so a kill lands in saving, not in importing)
from mapkeeper.schema.models import GrowthGuard
from tests.store.storekit import make_store, stage_save


def run(root: Path, seed: int, out_fd: int) -> None:
    """Save forever, writing one line per committed version to ``out_fd``."""
    rng = random.Random(seed)
    store = make_store(root, history=100_000, guard=GrowthGuard(min_ratio=0.0, slack_bytes=10**9))
    os.write(out_fd, b"ready\n")
    while True:
        with store.lock("crash-test saver", wait_s=10), store.begin_save("periodic") as txn:
            # sometimes the same graph again (the dedupe path), mostly a new one
            stage_save(txn, graph=rng.choice([20_000, rng.randrange(8_000, 60_000)]), seed=rng.randrange(4))
            v = txn.commit(driven_m=1.0, turned_rad=0.0)
        os.write(out_fd, f"committed {v.stamp} {v.seq}\n".encode())


if __name__ == "__main__":
    run(Path(sys.argv[1]), int(sys.argv[2]), sys.stdout.fileno())
