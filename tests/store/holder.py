"""Holds the store lock in another process for the concurrency tests.

``python -m tests.store.holder ROOT OWNER SAVES``: takes the lock (waiting up to 30 s), prints
``locked``, makes SAVES saves, waits for a line on stdin (or EOF), then exits, releasing the lock.
"""

from __future__ import annotations

import sys
from pathlib import Path

from mapkeeper.schema.models import GrowthGuard
from tests.store.storekit import make_store, stage_save


def main() -> None:
    """Lock, save, wait, release."""
    root, owner, saves = Path(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    store = make_store(root, history=1000, guard=GrowthGuard(min_ratio=0.0, slack_bytes=10**9))
    with store.lock(owner, wait_s=30):
        print("locked", flush=True)
        for i in range(saves):
            with store.begin_save("periodic") as txn:
                stage_save(txn, graph=30_000 + i, seed=i)
                v = txn.commit(driven_m=0.0, turned_rad=0.0)
            print(f"committed {v.stamp}", flush=True)
        sys.stdin.readline()


if __name__ == "__main__":
    main()
