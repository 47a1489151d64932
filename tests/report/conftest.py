"""A small store with a history worth reporting, built through the store's own API with real map images."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest

from mapkeeper.store import GuardRefused, MapStore, Version
from tests.store.storekit import ORIGINAL, make_store, save, stage_save, write_first_map, write_spec


@dataclass
class History:
    """The store, its spec, and the versions / refusal made, oldest first."""

    store: MapStore
    spec: Path
    first: Version
    saves: list[Version]
    refused: GuardRefused
    remap: Version


def build_history(root: Path, spec_dir: Path) -> History:
    """First map, a mask and home stamped for it, two drives, a refused phantom growth, a remap, one save."""
    root.mkdir(parents=True, exist_ok=True)
    write_first_map(root)
    store = make_store(root, live_formats=("pgm",))
    store.install_first(ORIGINAL)
    first = store.kept_version()
    assert first is not None
    write_first_map(root, "room_live_keepout")  # any map image serves as a mask here (all free = allowed)
    (root / "room_live_keepout.posegraph").unlink()
    (root / "room_live_keepout.data").unlink()
    (root / "home_pose.json").write_text(json.dumps({"x": 0.0, "y": 0.0, "yaw": 0.0}), encoding="utf-8")
    store.stamp_identity(root / "room_live_keepout.yaml")
    store.stamp_identity(root / "home_pose.json")
    saves = [
        save(store, graph=44_000, seed=11, driven_m=2.0, turned_rad=1.0),
        save(store, graph=47_000, seed=12, driven_m=1.5),
    ]
    with pytest.raises(GuardRefused) as info, store.begin_save("after a drive") as txn:
        stage_save(txn, graph=4_000_000, seed=13)
        txn.commit(driven_m=0.0, turned_rad=2.5)
    remap_dir = root.parent / "remap"
    remap_dir.mkdir()
    write_first_map(remap_dir, "room_new", graph=30_000)
    remap = store.commit_remap(remap_dir).version
    (root / "last_pose.json").write_text(
        json.dumps({"x": 0.1, "y": 0.2, "yaw": 1.0, "map_identity": remap.identity}), encoding="utf-8"
    )
    saves.append(save(store, graph=31_000, seed=14, driven_m=0.5))
    spec = write_spec(spec_dir / "robot.yaml", root)
    store.tidy_wait()  # background freeing done: the folder stays as it is now
    return History(store, spec, first, saves, info.value, remap)


@pytest.fixture
def history(tmp_path: Path) -> History:
    return build_history(tmp_path / "maps", tmp_path)
