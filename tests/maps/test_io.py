"""mapkeeper.maps.io against nav2_map_server humble: its own test data, real maps, bad input."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from mapkeeper.errors import MapFileError
from mapkeeper.maps import OccupancyMap, load_map, map_stats, save_map
from mapkeeper.maps.io import MapLoadError, read_map_yaml
from tests.helpers import SHARED, build_file_tree, run_cli, shared_path
from tests.maps.nav2_restated import grid_from_pillow, grid_from_values

REF = "reference/nav2_map_server-humble"

# EXPECTED.md: OccupancyGrid data, row 0 = bottom image row.
NAV2_GRID = [
    [0, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 100, 100, 100, 0, 0, 100, 100, 100, 0],
    [100, 100, 100, 100, 0, 0, 100, 100, 100, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 100, 100, 0, 0],
    [100, 0, 0, 0, 0, 0, 0, 0, 0, 0],
]

YAML_TMPL = """image: {image}
resolution: 0.1
origin: [2.0, 3.0, 1.0]
occupied_thresh: 0.65
free_thresh: 0.196
negate: {negate}
mode: {mode}
"""


def _ref_copy(tmp_path: Path, image: str, *, negate: str = "0", mode: str = "trinary") -> Path:
    src = shared_path(f"{REF}/{image}")
    shutil.copy(src, tmp_path / image)
    y = tmp_path / f"m_{Path(image).suffix[1:]}_{mode}_{negate}.yaml"
    y.write_text(YAML_TMPL.format(image=image, negate=negate, mode=mode))
    return y


def test_nav2_testmap_yaml_loads_as_nav2_asserts() -> None:
    m = load_map(shared_path(f"{REF}/testmap.yaml"))
    assert (m.width, m.height) == (10, 10)
    assert m.resolution == pytest.approx(0.1)
    assert m.origin == (2.0, 3.0, 1.0)
    assert (m.free_thresh, m.occupied_thresh, m.mode, m.negate) == (0.196, 0.65, "trinary", False)
    assert m.image_path == shared_path(f"{REF}/testmap.png")
    assert m.data.dtype == np.int8
    assert m.data.tolist() == NAV2_GRID
    s = map_stats(m)
    assert (s.free, s.occupied, s.unknown) == (71, 29, 0)


@pytest.mark.parametrize("image", ["testmap.pgm", "testmap.png", "testmap.bmp"])
def test_every_format_gives_nav2_grid(tmp_path: Path, image: str) -> None:
    assert load_map(_ref_copy(tmp_path, image)).data.tolist() == NAV2_GRID


@pytest.mark.parametrize("image", ["testmap.pgm", "testmap.png", "testmap.bmp"])
def test_negate_swaps_free_and_occupied(tmp_path: Path, image: str) -> None:
    for negate in ("1", "true", "yes"):
        m = load_map(_ref_copy(tmp_path, image, negate=negate))
        expected = [[{0: 100, 100: 0}[c] for c in row] for row in NAV2_GRID]
        assert m.data.tolist() == expected
        assert (map_stats(m).free, map_stats(m).occupied) == (29, 71)


@pytest.mark.parametrize("image", ["testmap.pgm", "testmap.png"])
def test_raw_mode(tmp_path: Path, image: str) -> None:
    m = load_map(_ref_copy(tmp_path, image, mode="raw"))
    expected = [[0 if c == 100 else -1 for c in row] for row in NAV2_GRID]
    assert m.data.tolist() == expected


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("image", ["testmap.pgm", "testmap.png", "testmap.bmp"])
def test_against_plain_restatement(tmp_path: Path, image: str, mode: str) -> None:
    y = _ref_copy(tmp_path, image, mode=mode)
    assert load_map(y).data.tolist() == grid_from_pillow(str(tmp_path / image), mode, False, 0.65, 0.196)


def test_invalid_cases_fail_like_nav2(tmp_path: Path) -> None:
    with pytest.raises(MapLoadError, match="image file does not exist") as info:
        load_map(shared_path(f"{REF}/invalid_image.yaml"))
    assert info.value.status == "INVALID_MAP_DATA"
    with pytest.raises(MapLoadError, match="empty") as info:
        load_map("")
    assert info.value.status == "MAP_DOES_NOT_EXIST"
    with pytest.raises(MapLoadError, match="does not exist") as info:
        load_map(tmp_path / "foo.yaml")
    assert info.value.status == "INVALID_MAP_METADATA"
    with pytest.raises(MapFileError, match="folder"):
        load_map(tmp_path)
    with pytest.raises(MapFileError, match="does not exist"):
        load_map(tmp_path / "foo.yaml")
    (tmp_path / "foo").write_bytes(b"not an image")
    build_file_tree(tmp_path, {"foo.yaml": YAML_TMPL.format(image="foo", negate=0, mode="trinary")})
    with pytest.raises(MapFileError, match="foo"):
        load_map(tmp_path / "foo.yaml")


_GOOD = {
    "image": "a.pgm",
    "resolution": "0.05",
    "origin": "[0, 0, 0]",
    "negate": "0",
    "occupied_thresh": "0.65",
    "free_thresh": "0.196",
}


def _yaml_with(**changes: str | None) -> str:
    keys = {**_GOOD, **changes}
    return "".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None)


BAD_YAMLS = {
    "missing image": (_yaml_with(image=None), "image: missing"),
    "empty image": (_yaml_with(image="''"), "image: the image tag is empty"),
    "missing resolution": (_yaml_with(resolution=None), "resolution: missing"),
    "bad resolution": (_yaml_with(resolution="fast"), "resolution: 'fast' is not a number"),
    "origin 2": (_yaml_with(origin="[0, 0]"), "should have 3 elements, not 2"),
    "origin 4": (_yaml_with(origin="[0, 0, 0, 1]"), "not 4"),
    "origin scalar": (_yaml_with(origin="0"), "origin: must be a list"),
    "no free_thresh for raw": (_yaml_with(mode="raw", free_thresh=None), "free_thresh: missing"),
    "no occupied_thresh": (_yaml_with(occupied_thresh=None), "occupied_thresh: missing"),
    "no negate": (_yaml_with(negate=None), "negate: missing"),
    "negate word": (_yaml_with(negate="maybe"), "negate: 'maybe'"),
    "unknown mode": (_yaml_with(mode="Trinary"), "mode: 'Trinary' is not one of"),
    "out of order": (_yaml_with(occupied_thresh="0.2", free_thresh="0.7"), "out of order"),
    "not a mapping": ("- image: a.pgm", "must be a mapping"),
    "bad yaml": ("image: [a.pgm\n", "not valid YAML"),
}


@pytest.mark.parametrize("case", sorted(BAD_YAMLS))
def test_bad_yaml_names_file_key_reason(tmp_path: Path, case: str) -> None:
    text, message = BAD_YAMLS[case]
    y = tmp_path / "bad.yaml"
    y.write_text(text)
    with pytest.raises(MapFileError) as info:
        read_map_yaml(y)
    assert str(y) in str(info.value)
    assert message in str(info.value)


def test_yaml_rules(tmp_path: Path) -> None:
    base = "resolution: 5e-2\norigin: [-1.358, -3.109, 0]\nnegate: false\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
    build_file_tree(tmp_path, {"sub/a.yaml": "image: ../img/a.pgm\n" + base + "extra_key: 1\n"})
    meta = read_map_yaml(tmp_path / "sub/a.yaml")
    assert meta.image == tmp_path / "sub" / ".." / "img" / "a.pgm"
    assert (meta.resolution, meta.mode, meta.negate) == (0.05, "trinary", False)
    assert meta.unknown_keys == ("extra_key",)
    assert meta.origin_text == ("-1.358", "-3.109", "0")
    build_file_tree(tmp_path, {"b.yaml": "image: ~/a.pgm\n" + base, "c.yaml": "image: /abs/a.pgm\n" + base})
    assert read_map_yaml(tmp_path / "b.yaml").image == tmp_path / "~" / "a.pgm"  # no ~ expansion
    assert read_map_yaml(tmp_path / "c.yaml").image == Path("/abs/a.pgm")


def _pgm(w: int, h: int, pixels: bytes, *, maxval: int = 255, comments: bytes = b"") -> bytes:
    return b"P5\n" + comments + b"%d %d\n%d\n" % (w, h, maxval) + pixels


def _map_yaml(image: str, mode: str = "trinary", free: float = 0.196, negate: int = 0) -> str:
    return (
        f"image: {image}\nmode: {mode}\nresolution: 0.05\norigin: [-1.358, -3.109, 0]\n"
        f"negate: {negate}\noccupied_thresh: 0.65\nfree_thresh: {free}\n"
    )


@pytest.mark.parametrize("mode", ["trinary", "scale", "raw"])
@pytest.mark.parametrize("negate", [0, 1])
def test_every_grey_level_every_format(tmp_path: Path, mode: str, negate: int) -> None:
    """All 256 levels as PGM P5, P2 with comments, 16-bit P5, PNG gray / LA / RGB / RGBA / P, BMP."""
    rng = np.random.default_rng(3)
    gray = np.arange(256, dtype=np.uint8).reshape(16, 16)
    rgb = rng.integers(0, 256, (16, 16, 3), dtype=np.uint8)
    wide = np.minimum(gray.astype(np.int64) * 257 + 3, 65535)
    alpha = rng.choice(np.array([0, 128, 254, 255, 255, 255], dtype=np.uint8), (16, 16))
    files: dict[str, bytes | str] = {
        "p5.pgm": _pgm(16, 16, gray.tobytes(), comments=b"# CREATOR: map_saver.cpp 0.050 m/pix\n"),
        "p2.pgm": b"P2\n# Created by GIMP version 2.10.18 PNM plug-in\n16 16\n255\n"
        + "\n".join(" ".join(str(v) for v in row) for row in gray.tolist()).encode()
        + b"\n",
        "p5_16.pgm": _pgm(
            16, 16, np.minimum(gray.astype(np.int64) * 257 + 3, 65535).astype(">u2").tobytes(), maxval=65535
        ),
        "p5_100.pgm": _pgm(16, 16, (gray % 101).tobytes(), maxval=100),
        "p6.ppm": b"P6\n# GIMP\n16 16\n255\n" + rgb.tobytes(),
        "p3.ppm": b"P3\n16 16\n255\n" + " ".join(str(v) for v in rgb.ravel().tolist()).encode() + b"\n",
    }
    build_file_tree(tmp_path, files)
    Image.fromarray(gray, "L").save(tmp_path / "g.png")
    Image.fromarray(np.dstack([gray, alpha]), "LA").save(tmp_path / "la.png")
    Image.fromarray(rgb, "RGB").save(tmp_path / "rgb.png")
    Image.fromarray(np.dstack([rgb, alpha]), "RGBA").save(tmp_path / "rgba.png")
    Image.fromarray(rgb, "RGB").quantize(64).save(tmp_path / "pal.png")
    Image.fromarray(rgb, "RGB").save(tmp_path / "rgb.bmp")
    Image.fromarray(wide.astype(np.uint16)).save(tmp_path / "g16.png")
    occ_t, free_t = 0.65, 0.196
    # PNG / BMP: the re-statement reads them pixel by pixel with Pillow
    for name in ["g.png", "la.png", "rgb.png", "rgba.png", "pal.png", "rgb.bmp"]:
        (tmp_path / f"{name}.yaml").write_text(_map_yaml(name, mode, free_t, negate))
        got = load_map(tmp_path / f"{name}.yaml").data.tolist()
        assert got == grid_from_pillow(str(tmp_path / name), mode, bool(negate), occ_t, free_t), name
    # PNM and 16-bit: from the samples written (Pillow 9.0 of Ubuntu 22.04 cannot read plain PGM)
    for name, vals, maxval in [
        ("p5_16.pgm", wide, 65535),
        ("p5_100.pgm", gray.astype(np.int64) % 101, 100),
        ("g16.png", wide, 65535),
        ("p5.pgm", gray.astype(np.int64), 255),
        ("p2.pgm", gray.astype(np.int64), 255),
        ("p6.ppm", rgb.astype(np.int64), 255),
        ("p3.ppm", rgb.astype(np.int64), 255),
    ]:
        (tmp_path / f"{name}.yaml").write_text(_map_yaml(name, mode, free_t, negate))
        samples = [[[v] for v in row] for row in vals.tolist()] if vals.ndim == 2 else vals.tolist()
        expected = grid_from_values(samples, maxval, None, mode, bool(negate), occ_t, free_t)
        assert load_map(tmp_path / f"{name}.yaml").data.tolist() == expected, name


BAD_IMAGES: dict[str, tuple[bytes, str]] = {
    "truncated P5": (
        _pgm(10, 10, bytes(50)),
        "truncated P5 image: header says 10x10 (100 bytes of pixels) but only 50",
    ),
    "header lies": (_pgm(100, 100, bytes(100)), "header says 100x100"),
    "truncated P2": (b"P2\n3 3\n255\n1 2 3\n", "header says 3x3 (9 samples) but only 3"),
    "no maxval": (b"P5\n3 3\n", "not a valid PGM/PPM header"),
    "zero size": (b"P5\n0 3\n255\n", "empty image"),
    "maxval 0": (b"P5\n1 1\n0\n\x00", "maxval 0"),
    "garbage": (b"GIF89a nonsense", "not an image format"),
    "sample above maxval": (b"P2\n2 1\n100\n50 101\n", "above its maxval"),
}


@pytest.mark.parametrize("case", sorted(BAD_IMAGES))
def test_bad_image_names_file_and_problem(tmp_path: Path, case: str) -> None:
    content, message = BAD_IMAGES[case]
    build_file_tree(tmp_path, {"m.pgm": content, "m.yaml": _map_yaml("m.pgm")})
    with pytest.raises(MapFileError) as info:
        load_map(tmp_path / "m.yaml")
    assert str(tmp_path / "m.pgm") in str(info.value)
    assert message in str(info.value)


def test_truncated_png(tmp_path: Path) -> None:
    Image.fromarray(np.zeros((50, 50), np.uint8) + 7, "L").save(tmp_path / "t.png")
    data = (tmp_path / "t.png").read_bytes()
    (tmp_path / "t.png").write_bytes(data[: len(data) // 2])
    (tmp_path / "t.yaml").write_text(_map_yaml("t.png"))
    with pytest.raises(MapFileError, match=r"t\.png"):
        load_map(tmp_path / "t.yaml")


def test_cli_bad_input_exit_2_one_line(tmp_path: Path) -> None:
    build_file_tree(tmp_path, {"m.pgm": _pgm(10, 10, bytes(5)), "m.yaml": _map_yaml("m.pgm")})
    r = run_cli("map", "info", tmp_path / "m.yaml")
    assert r.code == 2
    assert r.out == ""
    assert r.err.startswith(f"error: {tmp_path / 'm.pgm'}: truncated")
    assert "Traceback" not in r.err


# --- saving -----------------------------------------------------------------------------------


def test_map_saver_cli_3x3_case(tmp_path: Path) -> None:
    """test_map_saver_cli.cpp: the 20-byte PGM; bytes and YAML derived in EXPECTED.md."""
    data = np.zeros((3, 3), np.int8)
    data.flat[:4] = [0, 101, 100, 50]
    m = OccupancyMap(data=data, resolution=0.05, origin=(0.0, 0.0, 0.0))
    yaml_path, pgm, _ = save_map(m, tmp_path / "test_map", free_thresh=0.25, origin_digits=3)
    assert pgm.read_bytes() == bytes.fromhex("50350a3320330a3235350a") + bytes.fromhex("fefefecdfefefecd00")
    assert len(pgm.read_bytes()) == 20
    assert yaml_path.read_text() == (
        "image: test_map.pgm\nmode: trinary\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.25"
    )


def test_save_refuses_bad_thresholds(tmp_path: Path) -> None:
    m = OccupancyMap(data=np.zeros((3, 3), np.int8), resolution=0.05, origin=(0.0, 0.0, 0.0))
    for free, occ in [(2.0, 2.0), (-2.0, -2.0), (0.7, 0.2), (0.5, 0.5)]:
        with pytest.raises(MapFileError, match="thresholds"):
            save_map(m, tmp_path / "x", free_thresh=free, occupied_thresh=occ)
    assert list(tmp_path.iterdir()) == []


def test_warns_on_025_with_unknown_cells(tmp_path: Path) -> None:
    m = OccupancyMap(data=np.array([[0, -1], [100, 0]], np.int8), resolution=0.05, origin=(0.0, 0.0, 0.0))
    said = save_map(m, tmp_path / "a", free_thresh=0.25).warnings
    assert len(said) == 1 and "reloads the 205" in said[0] and "FREE" in said[0]
    assert save_map(m, tmp_path / "b").warnings == ()
    # and the warning is right: with 0.25 the unknown cell comes back free, with 0.196 unknown
    assert load_map(tmp_path / "a.yaml").data.tolist() == [[0, 0], [100, 0]]
    assert load_map(tmp_path / "b.yaml").data.tolist() == [[0, -1], [100, 0]]


@pytest.mark.parametrize("fmt", ["pgm", "png"])
@pytest.mark.parametrize("image", ["testmap.pgm", "testmap.png", "testmap.bmp"])
def test_nav2_load_save_load(tmp_path: Path, image: str, fmt: str) -> None:
    m = load_map(_ref_copy(tmp_path, image))
    y, _, _ = save_map(m, tmp_path / "saved", image_format=fmt)  # type: ignore[arg-type]
    assert load_map(y).data.tolist() == NAV2_GRID


@pytest.mark.parametrize("mode", ["scale", "raw"])
def test_nav2_save_modes_reload(tmp_path: Path, mode: str) -> None:
    m = load_map(_ref_copy(tmp_path, "testmap.png"))
    y, _, _ = save_map(m, tmp_path / "saved", image_format="png", mode=mode)  # type: ignore[arg-type]
    assert load_map(y).data.tolist() == NAV2_GRID
    assert read_map_yaml(y).mode == mode


def test_scale_unknown_is_transparent_and_exact_levels(tmp_path: Path) -> None:
    data = np.arange(-1, 101, dtype=np.int8).reshape(6, 17)
    m = OccupancyMap(data=data, resolution=0.05, origin=(0.0, 0.0, 0.0))
    y, img, _ = save_map(m, tmp_path / "s", image_format="png", mode="scale")
    back = load_map(y).data
    assert back[0, 0] == -1
    keep = (data == 0) | (data == 100) | (data == -1)
    assert (back[keep] == data[keep]).all()  # scale save + load: identity only for 0, 100, unknown
    rgba = np.asarray(Image.open(img))
    assert rgba.shape == (6, 17, 4) and rgba[-1, 0, 3] == 0 and (rgba[..., 3].ravel()[:-1] >= 0).all()


def test_save_writes_full_precision_origin(tmp_path: Path) -> None:
    m = OccupancyMap(data=np.zeros((2, 2), np.int8), resolution=0.05, origin=(-13.1234567, 25.05, 0.0))
    y, _, _ = save_map(m, tmp_path / "p")
    assert "origin: [-13.1234567, 25.05, 0]" in y.read_text()
    assert read_map_yaml(y).origin == (-13.1234567, 25.05, 0.0)
    y3, _, _ = save_map(m, tmp_path / "q", origin_digits=3)
    assert "origin: [-13.1, 25.1, 0]" in y3.read_text()  # what map_saver writes


def test_map_stats_counts() -> None:
    m = OccupancyMap(data=np.array([[0, -1, 100], [50, 0, 0]], np.int8), resolution=0.05, origin=(-1.36, -3.11, 0.0))
    s = map_stats(m)
    assert (s.free, s.occupied, s.unknown, s.partial, s.cells) == (3, 1, 1, 1, 6)
    assert (s.width, s.height) == (3, 2)
    assert s.width_m == pytest.approx(0.15)


# --- the real maps in ../shared/data/maps -----------------------------------------------------


def _real_map_yamls() -> list[str]:
    root = SHARED / "data" / "maps"
    if not root.is_dir():
        return ["(absent)"]
    return sorted(str(p.relative_to(root)) for p in root.rglob("*.yaml") if "metadata" not in p.name)


def _straight_gray(pixels: np.ndarray, mode: str, negate: bool, occ_t: float, free_t: float) -> np.ndarray:
    """Independent whole-array statement for 8-bit gray images: shade = v / 255."""
    shade = pixels.astype(np.float64) / 255.0
    occ = shade if negate else 1.0 - shade
    if mode == "raw":
        v = pixels.astype(np.int64)
        return np.where(v <= 100, v, -1)[::-1]
    out = np.where(occ_t < occ, 100, np.where(occ < free_t, 0, -1))
    if mode == "scale":
        mid = out == -1
        out = np.where(mid, np.rint((occ - free_t) / (occ_t - free_t) * 100.0), out)
    return out[::-1].astype(np.int64)


@pytest.mark.parametrize("rel", _real_map_yamls())
def test_every_real_map_loads_with_nav2_counts(rel: str) -> None:
    y = shared_path(f"data/maps/{rel}")
    m = load_map(y)
    meta = read_map_yaml(y)
    im = Image.open(meta.image)
    assert im.mode == "L"  # every staged map is 8-bit gray: the independent statement applies
    pixels = np.asarray(im)
    assert (m.width, m.height) == im.size
    expected = _straight_gray(pixels, meta.mode, meta.negate, meta.occupied_thresh, meta.free_thresh)
    assert np.array_equal(m.data.astype(np.int64), expected)
    s = map_stats(m)
    assert s.free + s.occupied + s.unknown + s.partial == m.width * m.height


def test_real_map_saver_maps_round_trip_byte_identical(tmp_path: Path) -> None:
    """map_saver-written maps (3-line header, 0/205/254): load + save is the identity with 0.196."""
    names = [
        "lidarbot_library_save",
        "lidarbot_real_map3",
        "tourguide_cris_new_area",
        "ir2121_diegomarzaa/slam_toolbox_map",
    ]
    checked = 0
    for name in names:
        src_yaml = shared_path(f"data/maps/{name}.yaml")
        meta = read_map_yaml(src_yaml)
        original = meta.image.read_bytes()
        assert original.startswith(b"P5\n") and original.split(b"\n")[1].count(b" ") == 1
        # Under the file's own free_thresh 0.25 Nav2 turns 205 into free (not an identity);
        # with 0.196 the unknown stays unknown and the round trip is the identity.
        y = tmp_path / f"{checked}.yaml"
        y.write_text(
            src_yaml.read_text()
            .replace("free_thresh: 0.25", "free_thresh: 0.196")
            .replace(f"image: {meta.image_text}", f"image: {meta.image}")
        )
        m = load_map(y)
        _, img, _ = save_map(m, tmp_path / f"{checked}_out", free_thresh=0.196)
        assert img.read_bytes() == original, name
        checked += 1
    assert checked == len(names)


def test_real_map_saver_yaml_reproduced(tmp_path: Path) -> None:
    """With map_saver's own settings (0.25, 3 digits) the YAML body is what map_saver wrote."""
    src = shared_path("data/maps/lidarbot_library_save.yaml")
    m = load_map(src)
    y, _, _ = save_map(m, tmp_path / "lidarbot_library_save", free_thresh=0.25, origin_digits=3)
    body = src.read_text().split("\n", 1)[1]  # drop the staging comment line
    assert y.read_text() == body


@pytest.mark.parametrize(("free", "occ"), [(0.196, 0.65), (0.25, 0.65), (0.1, 0.9)])
def test_trinary_save_load_of_every_cell_value(tmp_path: Path, free: float, occ: float) -> None:
    """Every int8 cell through map_saver's trinary save and map_server's load with the same YAML."""
    data = np.arange(-128, 128, dtype=np.int8).reshape(16, 16)
    m = OccupancyMap(data=data, resolution=0.05, origin=(0.0, 0.0, 0.0))
    y, _, _ = save_map(m, tmp_path / "all", free_thresh=free, occupied_thresh=occ)
    back = load_map(y).data
    c = data.astype(int)
    unknown_back = 0 if free > 1 - 205 / 255 else -1  # the trap: 205 reloads as free under 0.25
    expected = np.where(
        (c < 0) | (c > 100),
        unknown_back,
        np.where(c <= round(free * 100), 0, np.where(c >= round(occ * 100), 100, unknown_back)),
    )
    assert np.array_equal(back, expected)


def test_apply_table8_equals_plain_indexing() -> None:
    from mapkeeper.maps.io import apply_table8

    rng = np.random.default_rng(11)
    v = rng.integers(0, 256, (64, 64), dtype=np.uint8)
    v.flat[:256] = np.arange(256)
    tables = [
        np.full(256, 7, np.int8),  # one run
        np.where(np.arange(256) < 90, 100, 0).astype(np.int8),  # two runs
        np.where(np.arange(256) < 90, 100, np.where(np.arange(256) < 206, -1, 0)).astype(np.int8),  # trinary
        np.where(np.arange(256) < 40, 0, np.where(np.arange(256) < 210, -1, 100)).astype(np.int8),  # negate
        np.where(np.arange(256) < 1, -128, np.where(np.arange(256) < 255, 127, -1)).astype(np.int8),  # extremes
        (np.arange(256) % 101).astype(np.int8),  # many runs: translate
    ]
    for lut in tables:
        assert np.array_equal(apply_table8(v, lut), lut[v])
        assert np.array_equal(apply_table8(v, lut, v.tobytes()), lut[v])
