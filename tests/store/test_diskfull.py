"""Disk full: saves into a small real filesystem (tmpfs) that runs out of space or inodes.

The kept map must stay untouched and the error must say what happened.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapkeeper.errors import StoreError
from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store import GuardRefused, MapStore
from tests.helpers import need_root, need_tool
from tests.store.storekit import ORIGINAL, make_store, save, sha256, stage_save, write_first_map, write_image


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    need_root()
    mount = need_tool("mount")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    subprocess.run([mount, "-t", "tmpfs", "-o", "size=9m,nr_inodes=4000", "tmpfs", str(mnt)], check=True)
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def _store(root: Path) -> MapStore:
    write_first_map(root, graph=1_500_000, data=200_000)
    s = make_store(root, guard=GrowthGuard(slack_bytes=10**8))
    assert s.install_first(ORIGINAL)
    return s


def _kept(s: MapStore) -> dict[str, str]:
    return {n: sha256(s.root / n) for n in (*s.graph_names, "room_live.yaml", "room_live.pgm")}


def test_graph_cut_short_by_a_full_disk_is_refused(small_fs: Path) -> None:
    s = _store(small_fs)
    before, kept = _kept(s), s.kept_version()
    with pytest.raises(GuardRefused, match="disk full") as info, s.begin_save("after a drive") as txn:
        write_image(txn.image_base)
        txn.graph_base.with_suffix(".data").write_bytes(b"d" * 1000)
        with contextlib.suppress(OSError), txn.graph_base.with_suffix(".posegraph").open("wb") as fh:
            for _ in range(100):  # slam_toolbox writing a 5 MB graph in place: ENOSPC part way
                fh.write(os.urandom(50_000))
                fh.flush()
        txn.commit(driven_m=100.0, turned_rad=0.0)
    assert "staged files may have been cut short" in str(info.value)
    assert _kept(s) == before and s.kept_version() == kept
    assert s.verify() == []


def test_store_write_failing_with_enospc_leaves_kept_map(small_fs: Path) -> None:
    s = _store(small_fs)
    before, kept = _kept(s), s.kept_version()
    refused = pytest.raises(StoreError, match="save failed, the kept map is untouched: no space left on the device")
    with refused, s.begin_save("after a drive") as txn:
        stage_save(txn, graph=1_400_000, data=200_000, seed=4)
        st = os.statvfs(small_fs)
        used = st.f_files - st.f_ffree
        # no inode left: the store's own folder and manifest cannot be created
        subprocess.run(["mount", "-o", f"remount,nr_inodes={used}", str(small_fs)], check=True)
        txn.commit(driven_m=100.0, turned_rad=0.0)
    assert _kept(s) == before and s.kept_version() == kept
    assert s.verify() == []
    subprocess.run(["mount", "-o", "remount,nr_inodes=4000", str(small_fs)], check=True)
    v = save(s, graph=1_400_000, seed=5)  # once space is back, saving works again
    assert s.kept_version() == v and s.verify() == []
