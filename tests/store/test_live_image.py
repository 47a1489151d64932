"""The live image after every save and restore loads as Nav2 loads it, unknown cells unknown (issue 10.8).

slam_toolbox 2.6.10's save_map runs `ros2 run nav2_map_server map_saver_cli -f <name>` with no
thresholds or format (source/src/map_saver.cpp:70), so map_saver writes a PGM, every unknown cell grey
205 and ``free_thresh: 0.25`` (nav2 humble nav2_map_server/src/map_io.cpp:376-378, :398-399, :500-503,
:567). Loaded again (map_io.cpp:252-258) that grey is occ 0.196 < 0.25: free. Each test stages exactly
what map_saver writes (mapkeeper.maps.save_map with map_saver's defaults), saves or restores, and loads
``room_live.yaml`` through the kept names with mapkeeper.maps.load_map (Nav2-exact), comparing the
unknown cells with the grid that was saved.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mapkeeper.maps import OccupancyMap, load_map, save_map
from mapkeeper.store import MapStore, Version, export_store, import_bundle
from tests.helpers import run_cli
from tests.store.storekit import (
    ORIGINAL,
    fake_systemctl,
    graph_bytes,
    make_store,
    write_first_map,
    write_spec,
)

MAP_SAVER_FREE_THRESH = 0.25  # map_io.cpp:376-378, what save_map's map_saver_cli writes


def grid(seed: int = 5) -> OccupancyMap:
    """A /map as slam_toolbox publishes it: -1 unknown, 0 free, 100 occupied."""
    rng = np.random.default_rng(seed)
    data = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(37, 53), p=[0.3, 0.6, 0.1])
    return OccupancyMap(data=data, resolution=0.05, origin=(-1.25, -0.9, 0.0))


def map_saver(m: OccupancyMap, base: Path) -> None:
    """What `map_saver_cli -f <base>` writes: PGM, free_thresh 0.25, numbers with Precision(3)."""
    save_map(m, base, image_format="pgm", free_thresh=MAP_SAVER_FREE_THRESH, origin_digits=3)


def unknown(m: OccupancyMap) -> int:
    return int(np.count_nonzero(m.data == -1))


def check_live(store: MapStore, m: OccupancyMap, *, names: str) -> None:
    """room_live.yaml through the kept names: loads, names ``names``, the same unknown cells as ``m``."""
    yaml_path = store.root / "room_live.yaml"
    text = yaml_path.read_text(encoding="utf-8")
    assert f"image: {names}" in text and "free_thresh: 0.196" in text, text
    loaded = load_map(yaml_path)
    assert loaded.image_path == store.root / names
    assert loaded.data.shape == m.data.shape
    assert unknown(loaded) == unknown(m) > 0
    assert np.array_equal(loaded.data == -1, m.data == -1)  # the same cells, not only the same count
    assert np.array_equal(loaded.data, m.data)
    for fmt in store.live_formats:
        assert (store.root / f"room_live.{fmt}").is_file()


def _store(tmp_path: Path, formats: tuple[str, ...]) -> MapStore:
    write_first_map(tmp_path)
    s = make_store(tmp_path, live_formats=formats)
    assert s.install_first(ORIGINAL)
    return s


def _save(s: MapStore, m: OccupancyMap, seed: int) -> None:
    with s.begin_save("after a drive") as txn:
        txn.graph_base.with_suffix(".posegraph").write_bytes(graph_bytes(40_100 + seed, seed))
        txn.graph_base.with_suffix(".data").write_bytes(graph_bytes(6_000, seed + 1))
        map_saver(m, txn.image_base)
        txn.commit(driven_m=1.0, turned_rad=0.0)
        assert any("free_thresh 0.25 -> 0.196" in n for n in txn.notes), txn.notes


@pytest.mark.parametrize(
    ("formats", "names"),
    [(("pgm", "png"), "room_live.png"), (("pgm",), "room_live.pgm"), (("png",), "room_live.png")],
)
def test_after_a_save_the_live_image_loads_with_its_unknown_cells(
    tmp_path: Path, formats: tuple[str, ...], names: str
) -> None:
    s = _store(tmp_path, formats)
    m = grid()
    _save(s, m, 1)
    check_live(s, m, names=names)
    kept = s.kept_version()
    assert kept is not None
    assert {n for n in kept.files if n.startswith("room_live.")} == {
        "room_live.yaml",
        *(f"room_live.{f}" for f in formats),
    }
    assert s.verify() == []


def test_after_a_restore_the_live_image_loads_with_its_unknown_cells(tmp_path: Path) -> None:
    """A version made before the fix still carries map_saver's YAML: restore fixes it in the new version."""
    s = _store(tmp_path, ("pgm", "png"))
    m = grid(7)
    old = _trap_version(s, m)
    assert "free_thresh: 0.25" in (old.path / "room_live.yaml").read_text()
    _save(s, grid(8), 2)
    spec = write_spec(tmp_path.parent / f"{tmp_path.name}.yaml", tmp_path)
    env = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(tmp_path.parent, active=False))}
    r = run_cli("maps", "restore", old.stamp, "--spec", spec, "--json", env=env)
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert any("free_thresh 0.25 -> 0.196" in n for n in doc["rewritten"]), doc
    assert all(c["equal"] for c in doc["checksums"]) and {"room.posegraph", "room.data"} <= {
        c["file"] for c in doc["checksums"]
    }
    check_live(make_store(tmp_path, live_formats=("pgm", "png")), m, names="room_live.png")
    assert "free_thresh: 0.25" in (old.path / "room_live.yaml").read_text()  # history itself is never changed
    assert make_store(tmp_path).verify() == []


def test_an_imported_bundle_gets_the_same_live_image(tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    sa = _store(a, ("pgm",))
    m = grid(9)
    _trap_version(sa, m)
    bundle = export_store(sa, tmp_path / "a.tar").path
    sb = make_store(b, live_formats=("pgm", "png"))
    r = import_bundle(sb, bundle, navigation_active=lambda: False)
    assert r.kept.why == "import"  # not the bundle's version as it was: its live image was fixed
    check_live(sb, m, names="room_live.png")
    assert sb.verify() == []


def _trap_version(s: MapStore, m: OccupancyMap) -> Version:
    """Commit a version the way the store did before 10.8 (map_saver's files as they were)."""
    stage = s.root / "old_save"
    stage.mkdir()
    (stage / "room.posegraph").write_bytes(graph_bytes(40_500, 70))
    (stage / "room.data").write_bytes(graph_bytes(6_000, 71))
    map_saver(m, stage / "room_live")
    with s.writer("test: a version from before the fix") as w:
        v, _ = w.commit_version({p.name: (p, None) for p in stage.iterdir()}, why="after a drive", identity=None)
    return v
