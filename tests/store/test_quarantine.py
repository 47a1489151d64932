"""The quarantine's records: a refused save names the version kept then and its motion; old records still read."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import pytest

from mapkeeper.store import GuardRefused, MapStore
from mapkeeper.store.quarantine import read_quarantine, write_reason
from tests.store.storekit import ORIGINAL, make_store, save, stage_save, write_first_map


@pytest.fixture
def store(tmp_path: Path) -> MapStore:
    write_first_map(tmp_path)
    s = make_store(tmp_path)
    s.install_first(ORIGINAL)
    return s


def test_a_refused_save_records_the_kept_version_and_its_motion(store: MapStore) -> None:
    kept = save(store, graph=45_000, seed=1, driven_m=1.0)
    with pytest.raises(GuardRefused) as info, store.begin_save("after a drive") as txn:
        stage_save(txn, graph=4_000_000, seed=2)
        txn.commit(driven_m=0.25, turned_rad=3.5)
    lines = (info.value.quarantine / "REASON.txt").read_text(encoding="utf-8").splitlines()  # type: ignore[operator]
    assert lines[0].startswith("graph grew too much: the graph grew by ")
    assert lines[1:] == [f"kept: {kept.stamp}", "why: after a drive", "driven_m: 0.25", "turned_rad: 3.5"]
    [q] = store.quarantined()
    assert (q.reason, q.kept, q.why, q.driven_m, q.turned_rad) == (
        "graph grew too much",
        kept.stamp,
        "after a drive",
        0.25,
        3.5,
    )
    assert q.detail.startswith("the graph grew by 3955000 bytes (51000 -> 4006000)")
    assert sorted(q.files) == ["room.data", "room.posegraph", "room_live.pgm", "room_live.yaml"]
    assert (q.files["room.posegraph"], q.files["room.data"]) == (4_000_000, 6000)
    assert store.kept_version() == kept


def test_records_of_an_older_mapkeeper_and_interrupted_versions_still_read(store: MapStore, tmp_path: Path) -> None:
    old = store.quarantine_dir / "20260101_000000"
    old.mkdir(parents=True)
    (old / "REASON.txt").write_text("nothing written: serialize_map wrote neither\n", encoding="utf-8")
    os.utime(old, (time.time() - 100, time.time() - 100))
    # an interrupted version: complete, with its manifest, never kept (the recovery's quarantine)
    first = store.kept_version()
    assert first is not None
    version = store.history_dir / "20260101_000001"
    version.mkdir()
    (version / "room.posegraph").write_bytes(b"x" * 10)
    dataclasses.replace(first, stamp=version.name, path=version, seq=99).write_manifest(version)
    version.rename(store.quarantine_dir / version.name)
    (store.quarantine_dir / version.name / "REASON.txt").write_text(
        "interrupted: the save was interrupted\n", encoding="utf-8"
    )
    newest, oldest = read_quarantine(store.folder)
    assert (oldest.stamp, oldest.reason, oldest.detail, oldest.kept, oldest.why) == (
        "20260101_000000",
        "nothing written",
        "serialize_map wrote neither",
        None,
        None,
    )
    assert (newest.reason, newest.kept, newest.why, newest.files) == (
        "interrupted",
        first.previous,
        first.why,
        {"room.posegraph": 10},
    )


def test_a_detail_with_line_breaks_stays_one_line(tmp_path: Path) -> None:
    write_reason(tmp_path, "image does not load", "line one\nkept: forged\r\nline two", kept=None, why="periodic")
    text = (tmp_path / "REASON.txt").read_text(encoding="utf-8")
    assert text == "image does not load: line one kept: forged line two\nwhy: periodic\n"
