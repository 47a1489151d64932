"""Keepout masks: the seed's flood fill reproduced, checks, fitting onto a grown map, the CLI."""

from __future__ import annotations

import importlib.util
import shutil
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest
from PIL import Image

from mapkeeper.errors import MapFileError
from mapkeeper.maps import load_map
from mapkeeper.maps.io import read_map_yaml
from mapkeeper.maps.keepout import (
    MaskOptions,
    check_mask,
    fit_mask,
    installed_mask_name,
    make_keepout,
    mask_paths,
    seed_cell,
    write_mask,
)
from mapkeeper.maps.maskfilter import check_applied
from tests.helpers import REPO, build_file_tree, run_cli, shared_path
from tests.maps.seed_fill import seed_fill

EXAMPLE = REPO / "maps" / "example_room.yaml"
HOME = (-0.17, 0.07)


def _example_module() -> ModuleType:
    spec = importlib.util.spec_from_file_location("make_example", REPO / "maps" / "make_example.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _write_map(
    folder: Path, name: str, img: np.ndarray, origin: tuple[float, float, float], free: float = 0.196
) -> Path:
    h, w = img.shape
    (folder / f"{name}.pgm").write_bytes(b"P5\n%d %d\n255\n" % (w, h) + img.astype(np.uint8).tobytes())
    y = folder / f"{name}.yaml"
    y.write_text(
        f"image: {name}.pgm\nmode: trinary\nresolution: 0.05\norigin: [{origin[0]!r}, {origin[1]!r}, {origin[2]!r}]\n"
        f"negate: 0\noccupied_thresh: 0.65\nfree_thresh: {free}\n"
    )
    return y


def test_committed_example_files_are_up_to_date() -> None:
    assert _example_module().main(["--check"]) == 0


def test_installed_name_rule() -> None:
    assert installed_mask_name(Path("/home/u/maps/room_live.yaml")) == Path("/home/u/maps/room_live_keepout.yaml")
    y, p = mask_paths(Path("maps/room_live.yaml"))
    assert (y.name, p.name) == ("room_live_keepout.yaml", "room_live_keepout.pgm")
    assert read_map_yaml(REPO / "maps" / "example_room_keepout.yaml").image_text == "example_room_keepout.pgm"


def test_example_fill_equals_seed_code() -> None:
    m = load_map(EXAMPLE)
    result = make_keepout(m, *HOME)
    seen, s = seed_fill((REPO / "maps" / "example_room.pgm").read_bytes(), 0.05, -1.358, -3.109, *HOME)
    assert result.seed == s == (76, 23)
    assert np.array_equal(result.allowed, seen.astype(bool))
    assert result.allowed_cells == int(seen.sum())
    assert result.area_m2 == pytest.approx(seen.sum() * 0.05 * 0.05)
    assert not result.touches_border


def _free_point(pixels: np.ndarray, m_origin: tuple[float, float, float], res: float) -> tuple[float, float]:
    """A free pixel near the middle of the free pixels, as a map-frame point at its cell centre."""
    rows, cols = np.nonzero(pixels >= 250)
    k = len(rows) // 2
    h = pixels.shape[0]
    return m_origin[0] + (cols[k] + 0.5) * res, m_origin[1] + (h - 1 - rows[k] + 0.5) * res


@pytest.mark.parametrize(
    "rel",
    [
        "lidarbot_library_save.yaml",
        "lidarbot_real_map3.yaml",
        "comprobo22/gauntlet.yaml",
        "ir2121_diegomarzaa/slam_toolbox_map.yaml",
        "tourguide_cris_new_area.yaml",
    ],
)
@pytest.mark.parametrize("connectivity", [4, 8])
def test_real_maps_fill_equals_seed_code(rel: str, connectivity: int) -> None:
    y = shared_path(f"data/maps/{rel}")
    m = load_map(y)
    assert m.pixels is not None
    x, yy = _free_point(m.pixels, m.origin, m.resolution)
    result = make_keepout(m, x, yy, MaskOptions(connectivity=4 if connectivity == 4 else 8))
    assert m.image_path is not None
    seen, s = seed_fill(
        m.image_path.read_bytes(), m.resolution, m.origin[0], m.origin[1], x, yy, eight=connectivity == 8
    )
    assert result.seed == s
    assert np.array_equal(result.allowed, seen.astype(bool))
    assert result.allowed_cells > 0


def test_nav2_free_rule_equals_bfs_on_nav2_free() -> None:
    y = shared_path("data/maps/lidarbot_library_save.yaml")
    m = load_map(y)
    assert m.pixels is not None and m.image_path is not None
    x, yy = _free_point(m.pixels, m.origin, m.resolution)
    nav2_free = m.data[::-1] == 0  # under free_thresh 0.25 the 205 pixels are free too
    seen, _ = seed_fill(m.image_path.read_bytes(), m.resolution, m.origin[0], m.origin[1], x, yy, free=nav2_free)
    result = make_keepout(m, x, yy, MaskOptions(free_rule="nav2"))
    assert np.array_equal(result.allowed, seen.astype(bool))
    assert result.allowed_cells > make_keepout(m, x, yy).allowed_cells


def test_seed_cell_uses_seed_arithmetic() -> None:
    m = load_map(EXAMPLE)
    # (h-1-int((0.07-oy)/r), int((-0.17-ox)/r)) with the seed's numbers
    assert seed_cell(m, -0.17, 0.07) == (140 - 1 - int((0.07 + 3.109) / 0.05), int((-0.17 + 1.358) / 0.05))
    assert seed_cell(m, -1.358, -3.109) == (139, 0)
    assert seed_cell(m, -1.4, 0.0) is None  # the seed's int() would have wrapped this onto column 0
    assert seed_cell(m, 0.0, -3.2) is None


def test_written_mask_is_what_nav2_and_the_seed_expect(tmp_path: Path) -> None:
    shutil.copy(EXAMPLE, tmp_path / "room_live.yaml")
    shutil.copy(REPO / "maps" / "example_room.pgm", tmp_path / "example_room.pgm")
    r = run_cli("keepout", "make", tmp_path / "room_live.yaml", "--from", "-0.17", "0.07")
    assert r.code == 0, r.err
    assert r.out.splitlines()[0] == "allowed cells 7744 m2 19.36"
    pgm = (tmp_path / "room_live_keepout.pgm").read_bytes()
    assert pgm.startswith(b"P5\n90 140\n255\n") and len(pgm) == 14 + 90 * 140
    assert set(np.frombuffer(pgm[14:], np.uint8).tolist()) == {0, 254}
    meta = read_map_yaml(tmp_path / "room_live_keepout.yaml")
    assert meta.image_text == "room_live_keepout.pgm"
    assert (meta.mode, meta.negate, meta.occupied_thresh, meta.free_thresh) == ("scale", False, 0.65, 0.25)
    assert (meta.resolution, meta.origin) == (0.05, (-1.358, -3.109, 0.0))
    mask = load_map(tmp_path / "room_live_keepout.yaml")
    allowed = make_keepout(load_map(tmp_path / "room_live.yaml"), *HOME).allowed
    assert np.array_equal(mask.data[::-1] == 0, allowed)
    assert np.array_equal(mask.data[::-1] == 100, ~allowed)
    assert check_mask(mask, load_map(tmp_path / "room_live.yaml")) == []


def test_seed_from_spec_and_json(tmp_path: Path) -> None:
    shutil.copy(EXAMPLE, tmp_path / "m.yaml")
    shutil.copy(REPO / "maps" / "example_room.pgm", tmp_path / "example_room.pgm")
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--spec", REPO / "specs" / "rosorin.yaml", "--json")
    assert r.code == 0, r.err
    import json

    doc = json.loads(r.out)
    assert doc["allowed_cells"] == 7744 and doc["seed"] == {"x": -0.17, "y": 0.07, "row": 76, "col": 23}
    assert (tmp_path / "m_keepout.pgm").read_bytes() == (REPO / "maps" / "example_room_keepout.pgm").read_bytes()


@pytest.mark.parametrize(
    ("x", "y", "message"),
    [
        (
            5.0,
            0.07,
            "seed point (5, 0.07) is outside the map; nearest free cell (row 75 from the top, column 79) at x 2.617",
        ),
        (
            -0.17,
            -3.05,
            "falls on cell (row 138 from the top, column 23) at x -0.183 y -3.034, which is not free (pixel >= 250); "
            "nearest free cell (row 127 from the top, column 23)",
        ),
        (
            1.667,
            -1.484,
            "(row 107 from the top, column 60) at x 1.667 y -1.484, which is not free (pixel >= 250); nearest",
        ),
    ],
)
def test_bad_seed_names_nearest_free_cell_and_writes_nothing(tmp_path: Path, x: float, y: float, message: str) -> None:
    shutil.copy(EXAMPLE, tmp_path / "m.yaml")
    shutil.copy(REPO / "maps" / "example_room.pgm", tmp_path / "example_room.pgm")
    before = sorted(p.name for p in tmp_path.iterdir())
    with pytest.raises(MapFileError) as info:
        make_keepout(load_map(tmp_path / "m.yaml"), x, y)
    assert message in str(info.value)
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--from", str(x), str(y))
    assert r.code == 2 and message in r.err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_open_door_leak_is_reported(tmp_path: Path) -> None:
    mod = _example_module()
    y = _write_map(tmp_path, "open", mod.room_image(door_open=True), mod.ORIGIN)
    result = make_keepout(load_map(y), *HOME)
    assert result.touches_border and result.border_cells == 24
    r = run_cli("keepout", "make", y, "--from", "-0.17", "0.07")
    assert r.code == 0
    assert "touches the map border (24 cells)" in r.err


def test_check_reports_what_nav2_makes_of_each_mask(tmp_path: Path) -> None:
    mod = _example_module()
    img = mod.room_image()
    room = _write_map(tmp_path, "room", img, mod.ORIGIN)
    good = _write_map(tmp_path, "good", img, mod.ORIGIN)
    off = _write_map(tmp_path, "off", img, (-1.36, -3.11, 0.0))  # map_saver's 3-digit origin
    yaw = _write_map(tmp_path, "yaw", img, (-1.358, -3.109, 0.1))
    coarse = tmp_path / "coarse.yaml"
    coarse.write_text((tmp_path / "good.yaml").read_text().replace("resolution: 0.05", "resolution: 0.1"))
    m = load_map(room)
    assert check_mask(load_map(good), m) == []
    # off the lattice by a fraction of a cell: every map cell centre still samples one mask cell,
    # so Nav2 applies it cell for cell; the offset is a recommendation (a warning)
    assert check_mask(load_map(off), m) == []
    w_off = check_applied(load_map(off), m).warnings
    assert "origin x is off the map's cell lattice by -0.0020 m (-0.040 cells)" in w_off[0]
    assert "origin y is off the map's cell lattice by -0.0010 m (-0.020 cells)" in w_off[1]
    assert all("recommended" in w for w in w_off) and len(w_off) == 2
    p_yaw = check_mask(load_map(yaw), m)
    assert len(p_yaw) == 1 and p_yaw[0].startswith("mask origin yaw 0.1 differs from the map's 0: Nav2 reads neither")
    # twice the resolution: Nav2 samples it (2 x 2 map cells per mask cell); the free room cells it
    # leaves are the ones it reaches, so the check says what Nav2 does instead of refusing
    report = check_applied(load_map(coarse), m)
    assert report.facts[0].startswith("as Nav2 applies it: a mask cell covers")
    assert any("resolution 0.1 differs from the map's 0.05" in w for w in report.warnings)
    r = run_cli("keepout", "check", coarse, room)
    assert r.code == 0 and "MISMATCH" not in r.out and "warning: resolution 0.1 differs" in r.err
    # the keepout playbook installs only masks on the map's lattice (what keepout fit can carry)
    r = run_cli("keepout", "check", coarse, room, "--same-lattice")
    assert r.code == 1 and (
        "PROBLEM: resolution 0.1 differs from the map's 0.05: --same-lattice requires the map's own lattice" in r.out
    )
    assert "warning: resolution 0.1 differs" not in r.err
    assert run_cli("keepout", "check", good, room, "--same-lattice").code == 0
    r = run_cli("keepout", "check", yaw, room)
    assert r.code == 1 and "PROBLEM: mask origin yaw 0.1 differs" in r.out
    r = run_cli("keepout", "check", good, room)
    assert r.code == 0 and "mask does its job on the map" in r.out
    assert "navigation looks for room_keepout.yaml" in r.err
    r = run_cli("keepout", "check", tmp_path / "missing.yaml", room)
    assert r.code == 2


def test_grown_map_is_not_covered_and_fit_carries_the_mask(tmp_path: Path) -> None:
    """The seed's open question: the 90 x 140 mask on the 169 x 297 map of 2026-10-07."""
    mod = _example_module()
    grown = _write_map(tmp_path, "room_live", mod.grown_room(), mod.GROWN_ORIGIN)
    g = load_map(grown)
    assert (g.width, g.height) == (169, 297)
    old_mask = load_map(REPO / "maps" / "example_room_keepout.yaml")
    problems = check_mask(old_mask, g)
    assert len(problems) == 1
    r0, c0 = mod.GROWN_OFFSET
    inside = np.zeros((297, 169), bool)
    inside[r0 : r0 + 140, c0 : c0 + 90] = True
    outside_free = int(np.count_nonzero((g.data[::-1] == 0) & ~inside))
    assert problems[0].startswith(f"{outside_free} free map cells are outside the mask at x ")
    assert (
        "the mask misses 30 columns on the left (west), 49 columns on the right (east), 80 rows at the bottom "
        "(south), 77 rows at the top (north) of the map" in problems[0]
    )

    fit = fit_mask(old_mask, g)
    assert fit.allowed.shape == (297, 169)
    assert fit.kept_allowed == 7744 and fit.beyond_keepout == 169 * 297 - 90 * 140 and fit.refilled == 0
    assert np.array_equal(fit.allowed[r0 : r0 + 140, c0 : c0 + 90], old_mask.data[::-1] == 0)
    assert int(fit.allowed.sum()) == 7744
    # refill is bounded by the old walls: the door, keepout in the old mask, stays shut
    refit = fit_mask(old_mask, g, refill_from=HOME)
    assert refit.refilled == 0
    # while a plain fill of the grown map walks through the open door into the hallway and next room
    assert make_keepout(g, *HOME).allowed_cells > 7744 + 1000

    r = run_cli("keepout", "fit", REPO / "maps" / "example_room_keepout.yaml", grown)
    assert r.code == 0, r.err
    new_mask = load_map(tmp_path / "room_live_keepout.yaml")
    assert check_mask(new_mask, g) == []
    assert int((new_mask.data == 0).sum()) == 7744


def test_refill_extends_a_mask_cut_by_the_old_map_border(tmp_path: Path) -> None:
    mod = _example_module()
    img = mod.room_image()
    full = _write_map(tmp_path, "full", img, mod.ORIGIN)
    # the first map saw only the southern 100 rows of the room: same frame, origin unchanged
    small = _write_map(tmp_path, "small", img[40:], mod.ORIGIN)
    small_mask_res = make_keepout(load_map(small), *HOME)
    assert small_mask_res.touches_border
    ym, _ = write_mask(small_mask_res.allowed, load_map(small), tmp_path / "small_keepout.yaml")
    old = load_map(ym)
    m = load_map(full)
    plain = fit_mask(old, m)
    assert plain.kept_allowed == small_mask_res.allowed_cells and plain.refilled == 0
    refit = fit_mask(old, m, refill_from=HOME)
    assert refit.refilled > 0
    assert np.array_equal(refit.allowed, make_keepout(m, *HOME).allowed)
    r = run_cli("keepout", "fit", ym, full, "--refill", "--from", "-0.17", "0.07", "-o", tmp_path / "out.yaml")
    assert r.code == 0, r.err
    assert f"refilled {refit.refilled}" in r.out
    with pytest.raises(MapFileError, match="refill seed"):
        fit_mask(old, m, refill_from=(5.0, 5.0))


def test_fit_refuses_other_resolution(tmp_path: Path) -> None:
    mod = _example_module()
    room = _write_map(tmp_path, "room", mod.room_image(), mod.ORIGIN)
    coarse = tmp_path / "coarse.yaml"
    coarse.write_text((tmp_path / "room.yaml").read_text().replace("resolution: 0.05", "resolution: 0.1"))
    with pytest.raises(MapFileError, match=r"resolution 0\.1 differs"):
        fit_mask(load_map(coarse), load_map(room))
    r = run_cli("keepout", "fit", coarse, room, "-o", tmp_path / "new.yaml")
    assert r.code == 2 and not (tmp_path / "new.yaml").exists() and not (tmp_path / "new.pgm").exists()


def test_hand_made_masks_checked_the_same_way(tmp_path: Path) -> None:
    mod = _example_module()
    img = mod.room_image()
    room = _write_map(tmp_path, "room", img, mod.ORIGIN)
    allowed = make_keepout(load_map(room), *HOME).allowed
    # a GIMP-drawn RGBA PNG (transparent where the author erased) and a PGM with a GIMP comment line
    rgba = np.zeros((140, 90, 4), np.uint8)
    rgba[..., :3] = np.where(allowed, 254, 0)[..., None]
    rgba[..., 3] = 255
    rgba[:5, :5, 3] = 0
    Image.fromarray(rgba, "RGBA").save(tmp_path / "gimp.png")
    pgm = (
        b"P5\n# Created by GIMP version 2.10.32 PNM plug-in\n90 140\n255\n"
        + np.where(allowed, 254, 0).astype(np.uint8).tobytes()
    )
    build_file_tree(
        tmp_path,
        {
            "gimp.pgm": pgm,
            "gimp_png.yaml": "image: gimp.png\nmode: scale\nresolution: 0.05\norigin: [-1.358, -3.109, 0]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.25\n",
            "gimp_pgm.yaml": "image: gimp.pgm\nresolution: 0.050000\norigin: [-1.358, -3.109, 0.000000]\n"
            "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n",
        },
    )
    for y in ("gimp_png.yaml", "gimp_pgm.yaml"):
        mask = load_map(tmp_path / y)
        assert check_mask(mask, load_map(room)) == []
        r = run_cli("keepout", "check", tmp_path / y, room)
        assert r.code == 0, r.out + r.err
    r = run_cli("keepout", "check", tmp_path / "gimp_png.yaml", room, "--json")
    import json

    doc = json.loads(r.out)
    assert doc["ok"] and doc["mask_cells"]["unknown"] == 25


@pytest.mark.parametrize(
    ("mask", "map_"),
    [
        ("tourguide_cris_new_area_fixed_keepout_mask", "tourguide_cris_new_area_fixed"),
        ("tourguide_madama3keepout", "tourguide_madama3"),
        ("nav2bringup_warehouse_keepout", "nav2bringup_warehouse"),
        ("nav2bringup_depot_keepout", "nav2bringup_depot"),
        ("nav2systemtests_keepout_mask", "turtlebot3nav2_humble_map"),
    ],
)
def test_real_hand_made_masks_fit_their_maps(mask: str, map_: str) -> None:
    mk = load_map(shared_path(f"data/maps/{mask}.yaml"))
    mp = load_map(shared_path(f"data/maps/{map_}.yaml"))
    assert check_mask(mk, mp) == []


def test_real_mask_on_a_foreign_map_is_checked_as_nav2_applies_it() -> None:
    mk = load_map(shared_path("data/maps/tutorials_keepout_mask.yaml"))  # 38 x 42 at 0.1 m
    mp = load_map(shared_path("data/maps/turtlebot3nav2_humble_map.yaml"))
    report = check_applied(mk, mp)
    assert report.facts[0] == "as Nav2 applies it: each mask cell covers 2 x 2 map cells"
    assert any(w.startswith("resolution 0.1 differs from the map's 0.05: Nav2 samples") for w in report.warnings)
    assert len(report.problems) == 1 and "free map cells are outside the mask" in report.problems[0]
    with pytest.raises(MapFileError, match=r"cell by cell: resolution 0\.1 differs"):
        fit_mask(mk, mp)  # fit carries cells one to one, so it still needs the map's lattice


def test_fill_with_more_components_than_uint16_labels() -> None:
    from mapkeeper.maps.keepout import flood_fill

    free = np.zeros((600, 600), bool)
    free[::2, ::2] = True  # 90000 one-cell components
    free[0, :] = True  # ... and one long row joining the top ones
    allowed = flood_fill(free, (0, 5))
    assert int(allowed.sum()) == 600
    assert int(flood_fill(free, (10, 10)).sum()) == 1


def test_make_never_overwrites_the_map(tmp_path: Path) -> None:
    shutil.copy(EXAMPLE, tmp_path / "m.yaml")
    shutil.copy(REPO / "maps" / "example_room.pgm", tmp_path / "example_room.pgm")
    before = (tmp_path / "m.yaml").read_bytes()
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--from", "-0.17", "0.07", "-o", tmp_path / "m.yaml")
    assert r.code == 2 and "would overwrite the map's own file" in r.err
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--from", "-0.17", "0.07", "-o", tmp_path / "example_room.yaml")
    assert r.code == 2
    assert (tmp_path / "m.yaml").read_bytes() == before
    assert (tmp_path / "example_room.pgm").read_bytes() == (REPO / "maps" / "example_room.pgm").read_bytes()


@pytest.mark.parametrize(("mode", "negate"), [("scale", 0), ("scale", 1), ("trinary", 0), ("trinary", 1), ("raw", 0)])
def test_mask_loads_as_keepout_100_allowed_0_in_every_mode(tmp_path: Path, mode: str, negate: int) -> None:
    m = load_map(EXAMPLE)
    allowed = make_keepout(m, *HOME).allowed
    opts = MaskOptions(mode=mode, negate=negate)  # type: ignore[arg-type]
    y, _ = write_mask(allowed, m, tmp_path / "k.yaml", options=opts)
    mask = load_map(y)
    assert (mask.mode, mask.negate) == (mode, bool(negate))
    assert np.array_equal(mask.data[::-1] == 0, allowed)
    assert np.array_equal(mask.data[::-1] == 100, ~allowed)
