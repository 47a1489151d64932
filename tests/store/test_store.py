"""The map store's API: install, save transactions, guards, history, dedupe, verify, restore, identity."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from mapkeeper.errors import StoreError
from mapkeeper.schema.models import GrowthGuard
from mapkeeper.store import GuardRefused, IdentityMismatch, MapStore
from tests.store.storekit import ORIGINAL, graph_bytes, make_store, save, sha256, stage_save, write_first_map


@pytest.fixture
def store(tmp_path: Path) -> MapStore:
    write_first_map(tmp_path)
    s = make_store(tmp_path)
    assert s.install_first(ORIGINAL)
    return s


def _kept_consistent(s: MapStore) -> None:
    v = s.kept_version()
    assert v is not None
    for name, entry in v.files.items():
        assert sha256(s.root / name) == entry.sha256, name


def test_install_first_once_and_never_overwrites(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    s = make_store(tmp_path)
    before = {p.name: sha256(p) for p in tmp_path.glob(f"{ORIGINAL}.*")}
    assert s.install_first(ORIGINAL) is True
    v = s.kept_version()
    assert v is not None and v.why == "first map" and v.previous is None
    assert v.identity == f"{ORIGINAL}@{before[ORIGINAL + '.posegraph'][:12]}"
    assert sha256(tmp_path / "room.posegraph") == before[f"{ORIGINAL}.posegraph"]
    assert "image: room_live.pgm" in (tmp_path / "room_live.yaml").read_text()
    # the original stays untouched: same bytes, still a plain writable file of its own
    assert {p.name: sha256(p) for p in tmp_path.glob(f"{ORIGINAL}.*")} == before
    assert (tmp_path / f"{ORIGINAL}.posegraph").stat().st_nlink == 1
    save(s, graph=41_000, seed=5)
    assert s.install_first(ORIGINAL) is False
    assert s.kept_version().seq == 2  # type: ignore[union-attr]


def test_install_first_refuses_existing_plain_files(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    (tmp_path / "room.posegraph").write_bytes(b"grown graph")
    (tmp_path / "room.data").write_bytes(b"grown data")
    assert make_store(tmp_path).install_first(ORIGINAL) is False
    assert (tmp_path / "room.posegraph").read_bytes() == b"grown graph"


def test_install_first_graph_only_and_spec_settings(tmp_path: Path) -> None:
    from mapkeeper.schema import load_spec
    from tests.store.storekit import write_spec

    maps = tmp_path / "maps"
    maps.mkdir()
    write_first_map(maps)
    for ext in ("yaml", "pgm"):
        (maps / f"{ORIGINAL}.{ext}").unlink()
    loaded = load_spec(write_spec(tmp_path / "robot.yaml", maps))
    s = MapStore.from_spec(loaded, navigation_active=None)
    assert s.guard == loaded.spec.keeping.growth_guard and s.navigation_unit == "rosorin-nav"
    assert s.live_formats == ("pgm", "png") and s.spec_hash == loaded.sha256 and s.history == 10
    assert s.install_first(ORIGINAL)
    v = s.kept_version()
    assert v is not None and sorted(v.files) == ["room.data", "room.posegraph"] and v.spec_hash == loaded.sha256


def test_install_first_missing_files(tmp_path: Path) -> None:
    with pytest.raises(StoreError, match=r"no first map: room_20260928.posegraph is missing"):
        make_store(tmp_path).install_first(ORIGINAL)
    assert not (tmp_path / "room.posegraph").exists()


def test_save_makes_links_manifest_and_keeps_identity(store: MapStore) -> None:
    first = store.kept_version()
    assert first is not None
    v = save(store, graph=42_000, seed=7, driven_m=2.0)
    assert v.kept and v.previous == first.stamp and v.identity == first.identity and v.why == "after a drive"
    for name in ("room.posegraph", "room.data", "room_live.yaml", "room_live.pgm"):
        link = store.root / name
        assert link.is_symlink() and str(link.readlink()) == f".mapkeeper/current/{name}"
        # the kept copy is an inode of its own: writing through the name cannot reach history (10.9)
        assert not link.samefile(v.path / name) and link.read_bytes() == (v.path / name).read_bytes()
    assert str(store.current.readlink()) == f"checkout/{v.stamp}"
    assert (store.root / "room.posegraph").read_bytes() == graph_bytes(42_000, 7)
    doc = json.loads((v.path / "manifest.json").read_text())
    assert doc["files"]["room.posegraph"] == {"sha256": sha256(store.root / "room.posegraph"), "size": 42_000}
    assert doc["driven_m"] == 2.0 and doc["previous"] == first.stamp
    assert "image: room_live.pgm" in (store.root / "room_live.yaml").read_text()
    store.tidy_wait()  # the used staging folder is deleted in the background
    assert not any(store.staging.iterdir())
    # stored files are read-only: a serialize_map into the kept base name cannot rewrite history in place
    assert (store.root / "room.posegraph").stat().st_mode & 0o222 == 0


def test_png_live_format_is_written_beside_pgm(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    s = make_store(tmp_path, live_formats=("pgm", "png"))
    s.install_first(ORIGINAL)
    v = save(s, graph=40_500, seed=3)
    assert {"room_live.pgm", "room_live.png", "room_live.yaml"} <= set(v.files)
    from PIL import Image

    with Image.open(tmp_path / "room_live.png") as png, Image.open(tmp_path / "room_live.pgm") as pgm:
        assert png.tobytes() == pgm.tobytes()


def test_unchanged_saves_share_storage(store: MapStore) -> None:
    for _ in range(10):
        save(store, graph=40_000 + 1, seed=11)
    store.tidy_wait()
    objects = list(store.objects.iterdir())
    # first map graph + data, the repeated save's graph + data, the image files of each (identical): 6 objects
    assert len({o.stat().st_ino for o in objects}) == len(objects) == 6
    inodes = {(v.path / "room.posegraph").stat().st_ino for v in store.versions()[:10]}
    assert len(inodes) == 1


def test_history_keeps_newest_n(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    s = make_store(tmp_path, history=3)
    s.install_first(ORIGINAL)
    made = [save(s, graph=40_000 + i, seed=i).stamp for i in range(6)]
    s.tidy_wait()
    assert [v.stamp for v in s.versions()] == made[::-1][:4]  # kept + 3 older
    assert len(list(s.objects.iterdir())) == 4 * 2 + 2  # 4 graph pairs, one shared image pair
    assert s.verify() == []


def _refused(s: MapStore, match: str, *, graph: int = 0, seed: int = 0, driven: float = 0.5) -> GuardRefused:
    kept_before = s.kept_version()
    with pytest.raises(GuardRefused, match=match) as info, s.begin_save("after a drive") as txn:
        if graph:
            stage_save(txn, graph=graph, seed=seed)
        txn.commit(driven_m=driven, turned_rad=0.0)
    assert s.kept_version() == kept_before
    _kept_consistent(s)
    q = info.value.quarantine
    assert q is not None and q.parent == s.quarantine_dir and (q / "REASON.txt").is_file()
    return info.value


def test_guard_serialize_wrote_nothing(store: MapStore) -> None:
    err = _refused(store, "serialize_map wrote neither room.posegraph nor room.data")
    assert err.reason == "nothing written"


def test_guard_empty_and_half_pair(store: MapStore) -> None:
    with pytest.raises(GuardRefused, match=r"room\.posegraph is empty"), store.begin_save("periodic") as txn:
        txn.graph_base.with_suffix(".posegraph").write_bytes(b"")
        txn.graph_base.with_suffix(".data").write_bytes(b"x" * 100)
        txn.commit(driven_m=0, turned_rad=0)
    with pytest.raises(GuardRefused, match=r"room\.data is missing"), store.begin_save("periodic") as txn:
        txn.graph_base.with_suffix(".posegraph").write_bytes(b"x" * 100)
        txn.commit(driven_m=0, turned_rad=0)
    _kept_consistent(store)


def test_guard_file_not_written_by_this_save(store: MapStore, tmp_path: Path) -> None:
    with pytest.raises(GuardRefused, match="not written by this save"), store.begin_save("periodic") as txn:
        stage_save(txn, graph=40_000, seed=1)
        txn.graph_base.with_suffix(".posegraph").unlink()
        os.link(tmp_path / f"{ORIGINAL}.posegraph", txn.graph_base.with_suffix(".posegraph"))
        txn.commit(driven_m=0, turned_rad=0)
    _kept_consistent(store)


def test_guard_scratch_map_shrink(store: MapStore) -> None:
    err = _refused(store, r"shrank from 46000 to 11000 bytes", graph=5_000, seed=3)
    assert sorted(p.name for p in err.quarantine.iterdir()) == [  # type: ignore[union-attr]
        "REASON.txt",
        "room.data",
        "room.posegraph",
        "room_live.pgm",
        "room_live.yaml",
    ]


def test_guard_phantom_growth_and_driven_growth(tmp_path: Path) -> None:
    write_first_map(tmp_path, graph=4_000_000)
    s = make_store(tmp_path, guard=GrowthGuard())
    s.install_first(ORIGINAL)
    # 4.0 -> 8.5 MB while the robot stood on the stand (0.1 m of real motion)
    _refused(s, r"phantom nodes", graph=8_500_000, seed=4, driven=0.1)
    # the same growth is fine after a real 20 m drive (1 MiB + 20 * 256 KiB)
    with s.begin_save("after a drive") as txn:
        stage_save(txn, graph=8_500_000, seed=4)
        v = txn.commit(driven_m=20.0, turned_rad=3.0)
    assert s.kept_version() == v


def test_image_that_does_not_load_is_refused(store: MapStore) -> None:
    with pytest.raises(GuardRefused, match="image does not load"), store.begin_save("periodic") as txn:
        stage_save(txn, graph=40_000, seed=1)
        txn.image_base.with_suffix(".pgm").write_bytes(b"P5\n24 16\n255\n" + b"\x00" * 10)  # cut short
        txn.commit(driven_m=0, turned_rad=0)
    with pytest.raises(GuardRefused, match=r"save_map wrote no room_live\.yaml"), store.begin_save("periodic") as txn:
        stage_save(txn, graph=40_000, seed=1, image=False)
        txn.commit(driven_m=0, turned_rad=0)


def test_exception_in_transaction_aborts(store: MapStore) -> None:
    before = store.kept_version()
    with pytest.raises(RuntimeError), store.begin_save("periodic") as txn:
        stage_save(txn, graph=40_000, seed=9)
        raise RuntimeError("slam_toolbox went away")
    assert store.kept_version() == before and not any(store.staging.iterdir())
    assert not store.is_locked()


def test_corruption_found_by_verify_and_restore_refuses(store: MapStore) -> None:
    first = store.kept_version()
    assert first is not None
    save(store, graph=43_000, seed=8)
    assert store.verify() == []
    victim = first.path / "room.posegraph"
    victim.chmod(0o644)
    raw = bytearray(victim.read_bytes())
    raw[len(raw) // 2] ^= 0x01
    with victim.open("r+b") as fh:  # in place, as bit rot would: same inode, same size
        fh.write(raw)
    problems = store.verify()
    assert [p.kind for p in problems] == ["corrupt"]
    assert problems[0].where == f"history/{first.stamp}/room.posegraph"
    with pytest.raises(StoreError, match=rf"refusing to restore {first.stamp}: it fails verification"):
        store.restore(first.stamp, navigation_active=lambda: False)
    _kept_consistent(store)


def test_verify_reports_missing_and_mismatched(store: MapStore) -> None:
    v = store.kept_version()
    assert v is not None
    (v.path / "room_live.pgm").unlink()
    (v.path / "stray.txt").write_text("x")
    kinds = sorted((p.kind, p.where) for p in store.verify())
    assert kinds == [("mismatched", f"history/{v.stamp}/stray.txt"), ("missing", f"history/{v.stamp}/room_live.pgm")]


def test_restore_makes_old_version_kept_and_drops_stale_format(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    plain = make_store(tmp_path, live_formats=("pgm",))
    plain.install_first(ORIGINAL)
    first = plain.kept_version()
    assert first is not None
    both = make_store(tmp_path, live_formats=("pgm", "png"))
    save(both, graph=44_000, seed=6)
    assert (tmp_path / "room_live.png").exists()
    with pytest.raises(StoreError, match="navigation runs"):
        plain.restore(first.stamp, navigation_active=lambda: True)
    r = plain.restore(first.stamp, navigation_active=lambda: False)
    assert r.removed == ["room_live.png"] and not os.path.lexists(tmp_path / "room_live.png")
    assert r.version.why == "restore" and r.version.restored_from == first.stamp
    assert all(a == b for _, a, b in r.checksums) and len(r.checksums) == 4
    assert sha256(tmp_path / "room.posegraph") == sha256(tmp_path / f"{ORIGINAL}.posegraph")
    assert len(plain.versions()) == 3  # nothing lost: the phantom version stays in history


def test_identity_travels_with_mask_and_home_pose(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    s = make_store(tmp_path)
    s.install_first(ORIGINAL)
    mask, home = tmp_path / "room_live_keepout.yaml", tmp_path / "home_pose.json"
    mask.write_text("image: room_live_keepout.pgm\n")
    home.write_text('{"x": -0.17, "y": 0.07}\n')
    with pytest.raises(IdentityMismatch, match="maps stamp"):
        s.check_identity(mask)
    ident = s.stamp_identity(mask)
    s.stamp_identity(home)
    assert s.check_identity(mask) == ident == s.identity()
    save(s, graph=40_100, seed=2)
    assert s.check_identity(home) == ident  # ordinary saves keep the identity
    remap = tmp_path / "remap"
    remap.mkdir()
    (remap / "explore.posegraph").write_bytes(graph_bytes(30_000, 77))
    (remap / "explore.data").write_bytes(graph_bytes(5_000, 78))
    from tests.store.storekit import write_image

    write_image(remap / "explore")
    with pytest.raises(StoreError, match="navigation runs"):
        s.commit_remap(remap, navigation_active=lambda: True)
    r = s.commit_remap(remap, navigation_active=lambda: False)
    assert r.version.why == "remap" and r.version.identity.startswith("explore@") and r.version.identity != ident
    assert sorted(r.stale) == sorted([mask, home])
    with pytest.raises(IdentityMismatch, match="made for map room_20260928@"):
        s.check_identity(mask)
    assert sha256(tmp_path / "room.posegraph") == sha256(remap / "explore.posegraph")


def test_legacy_kept_files_are_adopted(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    # what install_live_map.sh and the seed's supervisor left: plain files at the kept and live names
    (tmp_path / "room.posegraph").write_bytes((tmp_path / f"{ORIGINAL}.posegraph").read_bytes())
    (tmp_path / "room.data").write_bytes((tmp_path / f"{ORIGINAL}.data").read_bytes())
    from tests.store.storekit import write_image

    write_image(tmp_path / "room_live", fmt="png")
    s = make_store(tmp_path)
    assert s.kept_version() is None and len(s.legacy_files()) == 4
    v = save(s, graph=40_200, seed=12)
    adopted = s.version(v.previous or "")
    assert adopted.why == "adopted" and adopted.identity.startswith(f"{ORIGINAL}@")
    assert "room_live.png" in adopted.files and v.identity == adopted.identity
    assert not os.path.lexists(tmp_path / "room_live.png")  # the new save has a PGM image only
    assert s.verify() == []


def test_root_hands_what_it_made_to_the_folder_owner(tmp_path: Path) -> None:
    from tests.helpers import need_root

    need_root()
    maps = tmp_path / "maps"
    maps.mkdir()
    write_first_map(maps)
    os.chown(maps, 65534, 65534)  # the robot's user owns the maps folder; a playbook runs as root
    s = make_store(maps)
    s.install_first(ORIGINAL)
    save(s, graph=40_300, seed=4)
    s.tidy_wait()
    made = [p for top in (s.meta, s.history_dir) for p in top.rglob("*")] + [maps / "room.posegraph"]
    assert made and all(p.lstat().st_uid == 65534 for p in made), [p for p in made if p.lstat().st_uid != 65534]


def test_import_replace_keeps_the_bundle_map_and_loses_nothing(tmp_path: Path) -> None:
    from mapkeeper.store import export_store, import_bundle

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    write_first_map(a)
    sa = make_store(a)
    sa.install_first(ORIGINAL)
    save(sa, graph=41_000, seed=1)
    bundle = export_store(sa, tmp_path / "a.tar").path
    write_first_map(b, graph=50_000)  # another robot's map: a different identity
    sb = make_store(b)
    sb.install_first(ORIGINAL)
    old = sb.kept_version()
    assert old is not None
    first_a = sa.versions()[-1]
    old.path.rename(old.path.with_name(first_a.stamp))  # the same stamp on both robots, other content
    sb.current.unlink()
    sb.current.symlink_to(f"../history/{first_a.stamp}")
    (old.path.with_name(first_a.stamp) / "manifest.json").chmod(0o644)
    doc = json.loads((old.path.with_name(first_a.stamp) / "manifest.json").read_text())
    doc["stamp"] = first_a.stamp
    (old.path.with_name(first_a.stamp) / "manifest.json").write_text(json.dumps(doc))
    old = sb.kept_version()
    assert old is not None and old.identity != sa.identity()
    with pytest.raises(StoreError, match="navigation runs"):
        import_bundle(sb, bundle, replace=True, navigation_active=lambda: True)
    r = import_bundle(sb, bundle, replace=True, navigation_active=lambda: False)
    assert r.kept.why == "import" and r.kept.identity == sa.identity() and len(r.added) == 2
    assert f"{first_a.stamp}_i1" in r.added
    assert sha256(b / "room.posegraph") == sha256(a / "room.posegraph")
    assert old.stamp in {v.stamp for v in sb.versions()}  # the replaced map stays in history
    assert sb.verify() == []
    # the differing original was kept aside, not lost
    assert (sb.meta / "replaced").is_dir() and any((sb.meta / "replaced").rglob(f"{ORIGINAL}.posegraph"))
