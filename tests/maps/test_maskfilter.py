"""Keepout masks as Nav2's KeepoutFilter applies them: sampled at each map cell's centre (13.13)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mapkeeper.maps import OccupancyMap, load_map
from mapkeeper.maps.maskfilter import OUTSIDE, apply_mask, check_applied
from mapkeeper.maps.preview import COLORS, render_map
from tests.helpers import REPO, run_cli, shared_path
from tests.maps.nav2_keepout_restated import applied_values

TUTORIAL_MASK = "data/maps/tutorials_keepout_mask.yaml"  # 38 x 42 at 0.1 m, scale
TB3_WORLD = "data/maps/nav2bringup_humble_turtlebot3_world.yaml"  # 384 x 384 at 0.05 m


def _restated(mask: OccupancyMap, m: OccupancyMap) -> np.ndarray:
    """The per-cell re-statement as an int8 grid with OUTSIDE where the filter applies nothing."""
    rows = applied_values(
        mask.data.tolist(),
        (mask.origin[0], mask.origin[1]),
        mask.resolution,
        (m.width, m.height),
        (m.origin[0], m.origin[1]),
        m.resolution,
    )
    return np.array([[OUTSIDE if v is None else v for v in row] for row in rows], dtype=np.int8)


def _grid(data: np.ndarray, res: float, origin: tuple[float, float]) -> OccupancyMap:
    return OccupancyMap(data=data.astype(np.int8), resolution=res, origin=(origin[0], origin[1], 0.0))


def test_tutorial_mask_on_turtlebot3_world_is_sampled_as_nav2_does() -> None:
    mask, m = load_map(shared_path(TUTORIAL_MASK)), load_map(shared_path(TB3_WORLD))
    applied = apply_mask(mask, m)
    assert np.array_equal(applied.values, _restated(mask, m))
    report = check_applied(mask, m)
    assert report.facts[0] == "as Nav2 applies it: each mask cell covers 2 x 2 map cells"
    assert report.doc["map_cells_per_mask_cell"] == {"4": 38 * 42}
    # the lattice is a recommendation now, not a refusal
    assert any("resolution 0.1 differs from the map's 0.05" in w and "recommended" in w for w in report.warnings)
    assert not any("resolution" in p for p in report.problems)
    free = m.data == 0
    outside = int(np.count_nonzero(free & (applied.values == OUTSIDE)))
    assert report.doc["unconstrained"]["outside"]["cells"] == outside > 0
    assert report.doc["free_map_cells"]["keepout"] == int(np.count_nonzero(free & (applied.values == 100))) > 0
    assert report.problems == [
        f"{outside} free map cells are outside the mask at x -2.85..2.6 m, y -2.55..2.55 m: Nav2 leaves them "
        "unconstrained; the mask misses 191 columns on the left (west), 117 columns on the right (east), "
        "191 rows at the bottom (south), 109 rows at the top (north) of the map"
    ]


def test_keepout_check_cli_on_the_tutorial_mask() -> None:
    mask, world = shared_path(TUTORIAL_MASK), shared_path(TB3_WORLD)
    r = run_cli("keepout", "check", mask, world)
    assert r.code == 1, r.err
    assert "MISMATCH" not in r.out and "Traceback" not in r.err
    assert "as Nav2 applies it: each mask cell covers 2 x 2 map cells" in r.out
    assert "PROBLEM: " in r.out and "free map cells are outside the mask" in r.out
    assert "warning: resolution 0.1 differs from the map's 0.05" in r.err
    r = run_cli("keepout", "check", mask, world, "--json")
    doc = json.loads(r.out)
    assert r.code == 1 and not doc["ok"] and doc["nav2"]["map_cells_per_mask_cell"] == {"4": 1596}
    assert doc["nav2"]["same_lattice"] is False


def test_map_show_draws_the_tutorial_mask_as_nav2_applies_it(tmp_path: Path) -> None:
    mask_path, world_path = shared_path(TUTORIAL_MASK), shared_path(TB3_WORLD)
    out = tmp_path / "tb3.png"
    r = run_cli("map", "show", world_path, "--keepout", mask_path, "--max-size", "384", "-o", out)
    assert r.code == 0, r.err
    assert "resolution 0.1 differs" in r.err and "outside the mask" in r.err
    with Image.open(out) as img:
        assert img.size == (384, 384)  # one pixel per map cell

    mask, world = load_map(mask_path), load_map(world_path)
    plain = np.asarray(render_map(world, max_size=384).image)
    drawn = np.asarray(render_map(world, mask=mask, max_size=384).image)
    tinted = (plain != drawn).any(axis=2)
    greys = np.select([world.image_order() == 0, world.image_order() == 100], [254, 0], 205)
    overlay = (plain != greys[..., None]).any(axis=2)  # origin axes, scale bar: drawn over any tint
    applied = apply_mask(mask, world)
    lethal = applied.keepout()[::-1] & ~overlay
    loose = (applied.unconstrained() & (world.data == 0))[::-1] & ~overlay
    assert np.array_equal(tinted & (drawn[..., 1] == drawn[..., 2]), lethal)  # red: G == B
    assert np.array_equal(tinted & (drawn[..., 1] != drawn[..., 2]), loose)  # amber: G > B
    r_, c_ = np.argwhere(loose)[0]
    expected = np.rint(np.array(COLORS["free"]) * 0.65 + np.array(COLORS["unconstrained"]) * 0.35)
    assert tuple(drawn[r_, c_]) == tuple(int(v) for v in expected)


def test_a_coarse_mask_on_the_same_origin_leaves_nav2s_window_gap() -> None:
    """keepout_filter.cpp:249-252: the loop starts at the map cell holding the mask's first cell centre."""
    m = _grid(np.zeros((10, 10)), 0.05, (0.0, 0.0))
    mask = _grid(np.full((5, 5), 100), 0.1, (0.0, 0.0))
    applied = apply_mask(mask, m)
    assert np.array_equal(applied.values, _restated(mask, m))
    assert (applied.values[0] == OUTSIDE).all() and (applied.values[:, 0] == OUTSIDE).all()
    assert (applied.values[1:, 1:] == 100).all()
    report = check_applied(mask, m)
    assert len(report.problems) == 1
    assert report.problems[0].startswith("19 free map cells are skipped by KeepoutFilter's window at x 0..0.5 m")


def test_a_finer_mask_loses_the_keepout_cells_no_centre_samples() -> None:
    m = _grid(np.zeros((4, 4)), 0.1, (0.0, 0.0))
    mask_data = np.zeros((8, 8))
    mask_data[:, 0::2] = 100  # keepout on the even columns only: centres fall on the odd ones
    mask = _grid(mask_data, 0.05, (0.0, 0.0))
    applied = apply_mask(mask, m)
    assert np.array_equal(applied.values, _restated(mask, m))
    assert not applied.keepout().any()
    report = check_applied(mask, m)
    assert report.problems == []
    assert report.doc["unsampled_keepout_cells"] == 32
    assert any("32 keepout mask cells over the map are sampled by no map cell" in w for w in report.warnings)


@pytest.mark.parametrize("seed", range(40))
def test_sampling_equals_the_per_cell_restatement(seed: int) -> None:
    rng = np.random.default_rng(seed)
    res = float(rng.choice([0.05, 0.025, 0.1, 0.03]))
    mres = float(rng.choice([0.05, 0.1, 0.025, 0.07, res]))
    w, h = (int(v) for v in rng.integers(1, 40, 2))
    mw, mh = (int(v) for v in rng.integers(1, 40, 2))
    ox, oy = (round(float(v), int(rng.integers(1, 6))) for v in rng.uniform(-5, 5, 2))
    # the mask's origin near the map's, often on the lattice, sometimes off it
    mox = ox + float(rng.integers(-10, 10)) * res + float(rng.choice([0.0, 0.0, rng.uniform(-res, res)]))
    moy = oy + float(rng.integers(-10, 10)) * res + float(rng.choice([0.0, 0.0, rng.uniform(-res, res)]))
    m = _grid(rng.choice([-1, 0, 100], (h, w)), res, (ox, oy))
    mask = _grid(rng.choice([-1, 0, 40, 100], (mh, mw)), mres, (mox, moy))
    assert np.array_equal(apply_mask(mask, m).values, _restated(mask, m))


def test_mapkeepers_own_mask_passes_with_nothing_to_say() -> None:
    m, mask = load_map(REPO / "maps" / "example_room.yaml"), load_map(REPO / "maps" / "example_room_keepout.yaml")
    report = check_applied(mask, m)
    assert (report.problems, report.warnings) == ([], [])
    assert report.facts == [
        "as Nav2 applies it: each mask cell covers 1 x 1 map cells",
        "free map cells 7744: keepout 0, cost 0, allowed 7744, unconstrained 0",
    ]
    assert np.array_equal(apply_mask(mask, m).values, mask.data)
