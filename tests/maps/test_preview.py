"""`mapkeeper map show`: pixels at known places of the rendered example, and a big map reduced sensibly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from mapkeeper.maps import OccupancyMap, load_map
from mapkeeper.maps.preview import COLORS, KEEPOUT_ALPHA, render_map
from tests.helpers import REPO, run_cli

EXAMPLE = REPO / "maps" / "example_room.yaml"
MASK = REPO / "maps" / "example_room_keepout.yaml"


def _blend(grey: int) -> tuple[int, int, int]:
    red = COLORS["keepout"]
    return tuple(int(np.rint(grey * (1 - KEEPOUT_ALPHA) + c * KEEPOUT_ALPHA)) for c in red)  # type: ignore[return-value]


def test_example_picture_pixels(tmp_path: Path) -> None:
    out = tmp_path / "map.png"
    r = run_cli(
        "map",
        "show",
        EXAMPLE,
        "--keepout",
        MASK,
        "--pose",
        "-0.17",
        "0.07",
        "0",
        "--pose",
        "1.0",
        "1.5",
        "1.5708",
        "--max-size",
        "800",
        "-o",
        out,
    )
    assert r.code == 0, r.err
    img = np.asarray(Image.open(out).convert("RGB"))
    assert img.shape == (700, 450, 3)  # 90 x 140 cells enlarged 5x (800 // 140)

    def at_cell(row_top: int, col: int) -> tuple[int, int, int]:
        return tuple(int(v) for v in img[row_top * 5 + 2, col * 5 + 2])  # type: ignore[return-value]

    assert at_cell(20, 60) == COLORS["free"]  # the floor, allowed: plain white
    assert at_cell(2, 2) == _blend(205)  # unknown outside the room, keepout: grey under red
    assert at_cell(11, 40) == _blend(0)  # the north wall, keepout: black under red
    assert at_cell(30, 40) == _blend(0)  # a table leg
    assert at_cell(107, 60) == _blend(205)  # inside the sofa: never seen
    assert at_cell(76, 23) == COLORS["home"]  # home pose dot, on its seed cell
    px = round((1.0 + 1.358) / 0.05 * 5), round((140 - (1.5 + 3.109) / 0.05) * 5)
    assert tuple(int(v) for v in img[px[1], px[0]]) == COLORS["pose"]  # the robot pose dot
    # a pose arrow points along yaw: for yaw pi/2 (north) the shaft runs up the picture
    shaft = [tuple(int(v) for v in img[px[1] - 25, x]) for x in range(px[0] - 3, px[0] + 2)]
    assert COLORS["pose"] in shaft
    assert all(tuple(int(v) for v in img[px[1] - 25, x]) != COLORS["pose"] for x in (px[0] - 15, px[0] + 15))
    # the 1 m scale bar is 20 cells * 5 px long, black, bottom left
    bar_row = 700 - 6 - 2
    assert (img[bar_row, 8 : 8 + 98] == 0).all()
    assert tuple(int(v) for v in img[bar_row, 8 + 105]) == (255, 255, 255)
    # origin axes: the map frame's (0, 0) is 27 cells right of the left edge, 62 cells up from the bottom
    ox, oy = 1.358 / 0.05 * 5, (140 - 3.109 / 0.05) * 5
    assert tuple(int(v) for v in img[int(oy), int(ox) + 40]) == COLORS["x_axis"]
    assert tuple(int(v) for v in img[int(oy) - 40, int(ox)]) == COLORS["y_axis"]


def test_without_mask_greys_only() -> None:
    rendering = render_map(load_map(EXAMPLE), max_size=140)
    img = np.asarray(rendering.image)
    assert img.shape == (140, 90, 3)
    assert tuple(img[20, 60]) == COLORS["free"] and tuple(img[11, 40]) == COLORS["occupied"]
    assert tuple(img[2, 2]) == COLORS["unknown"]


def test_big_building_reduced_keeps_one_cell_walls() -> None:
    n = 4000
    data = np.zeros((n, n), np.int8)  # all free
    data[3000:, 100:3000] = -1
    data[:, ::200] = 100  # one-cell walls every 10 m
    m = OccupancyMap(data=data, resolution=0.05, origin=(0.0, 0.0, 0.0))
    rendering = render_map(m, max_size=1000)
    img = np.asarray(rendering.image)
    assert img.shape == (1000, 1000, 3) and rendering.pixels_per_cell == 0.25
    # every wall column survives the 4x reduction as a black column
    for col in range(0, n, 200):
        assert (img[10:900, col // 4] == 0).all()
    assert tuple(img[900, 510]) == COLORS["free"]  # grid rows 0..999 are free: image bottom
    assert tuple(img[100, 510]) == COLORS["unknown"]  # grid rows >= 3000 unknown: image top


def test_show_bad_input_exit_2_nothing_written(tmp_path: Path) -> None:
    out = tmp_path / "x.png"
    r = run_cli("map", "show", EXAMPLE, "--max-size", "0", "-o", out)
    assert r.code == 2 and not out.exists()


def test_show_draws_a_mask_of_another_resolution_with_a_warning(tmp_path: Path) -> None:
    coarse = tmp_path / "coarse.yaml"
    coarse.write_text(
        MASK.read_text()
        .replace("resolution: 0.05", "resolution: 0.1")
        .replace("image: example_room_keepout.pgm", f"image: {REPO / 'maps' / 'example_room_keepout.pgm'}")
    )
    out = tmp_path / "x.png"
    r = run_cli("map", "show", EXAMPLE, "--keepout", coarse, "-o", out)
    assert r.code == 0, r.err
    assert out.exists() and "resolution 0.1 differs" in r.err and "recommended" in r.err
