"""A saving process for the crash test: saves in a loop, printing each committed stamp; killed from outside.

Run as ``python -m tests.store.saver STORE_ROOT SEED``. Prints ``ready`` once its imports are done,
then ``committed <stamp> <seq>`` after every commit() that returned.
"""

from __future__ import annotations

import random
import sys
from pathlib import Path

import mapkeeper.maps  # noqa: F401  (imported up front so a kill lands in saving, not in importing)
from mapkeeper.schema.models import GrowthGuard
from tests.store.storekit import make_store, stage_save


def main() -> None:
    """Save forever (until SIGKILL)."""
    root, seed = Path(sys.argv[1]), int(sys.argv[2])
    rng = random.Random(seed)
    store = make_store(root, history=100_000, guard=GrowthGuard(min_ratio=0.0, slack_bytes=10**9))
    print("ready", flush=True)
    n = 0
    while True:
        with store.lock("crash-test saver", wait_s=10):
            with store.begin_save("periodic") as txn:
                # sometimes the same graph again (dedupe path), mostly a new one
                stage_save(txn, graph=rng.choice([20_000, rng.randrange(8_000, 60_000)]), seed=rng.randrange(4))
                v = txn.commit(driven_m=1.0, turned_rad=0.0)
        n += 1
        print(f"committed {v.stamp} {v.seq}", flush=True)


if __name__ == "__main__":
    main()
