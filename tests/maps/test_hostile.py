"""Hostile and broken map files (issue 14, points 9-11): exit 2, one line naming file, field and reason.

Each test is exactly the input the issue describes, run as a real `mapkeeper` process: no traceback,
no hang (a short timeout), nothing written.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from mapkeeper.maps import load_map, map_warnings
from tests.helpers import REPO, CliResult, build_file_tree, run_cli

EXAMPLE = REPO / "maps" / "example_room.yaml"
GOOD_YAML = (
    "image: {image}\nresolution: 0.05\norigin: [0, 0, 0]\nnegate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n"
)


def _refused(r: CliResult, *needles: str) -> None:
    """Exit 2, exactly one stderr line holding every needle, no traceback, nothing on stdout."""
    assert r.code == 2, (r.code, r.out, r.err)
    assert "Traceback" not in r.err
    lines = r.err.strip().splitlines()
    assert len(lines) == 1, r.err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    assert r.out == ""


def _map_with_image(tmp_path: Path, image: bytes, name: str = "m.pgm") -> Path:
    build_file_tree(tmp_path, {name: image, "m.yaml": GOOD_YAML.format(image=name)})
    return tmp_path / "m.yaml"


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


def _png(width: int, height: int, body: bytes = b"\0") -> bytes:
    """A PNG whose IHDR claims width x height 8-bit gray, with a tiny (incomplete) IDAT."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(body)) + chunk(b"IEND", b"")


# --- 14.9: what is not a regular file is refused at once ----------------------------------------


def test_map_yaml_whose_image_is_a_fifo(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text(GOOD_YAML.format(image="m.pgm"))
    r = run_cli("map", "info", tmp_path / "m.yaml", timeout=20)
    _refused(r, str(tmp_path / "m.pgm"), "image is a FIFO (named pipe), not a regular file")
    r = run_cli("map", "convert", tmp_path / "m.yaml", "-o", tmp_path / "out", timeout=20)
    _refused(r, "FIFO")
    assert _listing(tmp_path) == ["m.pgm", "m.yaml"]


def test_map_yaml_that_is_a_fifo(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "m.yaml")
    r = run_cli("map", "info", tmp_path / "m.yaml", timeout=20)
    _refused(r, str(tmp_path / "m.yaml"), "map YAML is a FIFO (named pipe), not a regular file")


# --- 14.10: images whose header lies --------------------------------------------------------------


def test_p5_header_of_10000000_squared_with_a_tiny_body(tmp_path: Path) -> None:
    y = _map_with_image(tmp_path, b"P5\n10000000 10000000\n255\n" + b"\xfe" * 16)
    r = run_cli("map", "info", y, timeout=20)
    _refused(r, "m.pgm", "truncated P5 image: header says 10000000x10000000", "only 16 bytes follow the header")


def test_p5_header_with_a_5000_digit_dimension(tmp_path: Path) -> None:
    y = _map_with_image(tmp_path, b"P5\n" + b"9" * 5000 + b" 3\n255\n" + b"\xfe" * 9)
    _refused(run_cli("map", "info", y, timeout=20), "m.pgm", "the width has 5000 digits")


def test_p2_sample_beyond_int64(tmp_path: Path) -> None:
    y = _map_with_image(tmp_path, b"P2\n2 1\n255\n254 99999999999999999999999999\n")
    _refused(run_cli("map", "info", y, timeout=20), "m.pgm", "P2 image has a sample above its maxval 255")


def test_header_of_hashes_does_not_hang(tmp_path: Path) -> None:
    """A run of '#' once made the header regex backtrack exponentially (2^n ways to split it)."""
    y = _map_with_image(tmp_path, b"P5 " + b"#" * 60000 + b"x")
    _refused(run_cli("map", "info", y, timeout=20), "m.pgm", "PGM/PPM header")


@pytest.mark.parametrize(("width", "height"), [(20000, 20000), (10000, 10000)])
def test_png_over_pillows_decompression_bomb_limit(tmp_path: Path, width: int, height: int) -> None:
    """Pillow raises above 2x MAX_IMAGE_PIXELS (89.5 M) and only warns between 1x and 2x: both refused."""
    y = _map_with_image(tmp_path, _png(width, height), "m.png")
    r = run_cli("map", "info", y, timeout=20)
    _refused(r, "m.png", "over Pillow's decompression-bomb limit of 89478485 pixels", f"({width * height} pixels)")


# --- 14.10: map YAML values ---------------------------------------------------------------------


def test_image_name_with_a_nul_character(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text(GOOD_YAML.format(image='"room\\0.pgm"'))
    _refused(run_cli("map", "info", tmp_path / "m.yaml"), "m.yaml", "image:", "contains a NUL character")


def test_negate_of_5000_digits(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text(GOOD_YAML.format(image="m.pgm").replace("negate: 0", "negate: " + "1" * 5000))
    r = run_cli("map", "info", tmp_path / "m.yaml")
    _refused(r, "m.yaml", "negate:", "(5000 characters) is neither a 32-bit integer nor a boolean")
    assert len(r.err) < 300


@pytest.mark.parametrize(
    ("text", "negate"),
    [("0", False), ("1", True), ("010", True), ("0x0", False), ("0X1f", True), ("-0x1", True), ("00", False),
     ("2147483647", True), ("-2147483648", True), ("yes", True), ("Off", False), ("N", False)],
)  # fmt: skip
def test_negate_read_as_yaml_cpp_reads_it(tmp_path: Path, text: str, negate: bool) -> None:
    """Checked against libyaml-cpp 0.7.0 (as<int>, then as<bool>, map_io.cpp:182-186)."""
    shutil_copy_example(tmp_path)
    (tmp_path / "m.yaml").write_text(GOOD_YAML.format(image="example_room.pgm").replace("negate: 0", f"negate: {text}"))
    assert load_map(tmp_path / "m.yaml").negate is negate


@pytest.mark.parametrize("text", ["08", "2147483648", "-2147483649", "1.0", "yEs", "0x", "~", "0b1"])
def test_negate_yaml_cpp_refuses(tmp_path: Path, text: str) -> None:
    (tmp_path / "m.yaml").write_text(GOOD_YAML.format(image="m.pgm").replace("negate: 0", f"negate: {text}"))
    _refused(run_cli("map", "info", tmp_path / "m.yaml"), "m.yaml", "negate:")


def shutil_copy_example(tmp_path: Path) -> None:
    (tmp_path / "example_room.pgm").write_bytes((REPO / "maps" / "example_room.pgm").read_bytes())


@pytest.mark.parametrize("key", ["image", "mode"])
def test_a_null_value_is_refused_like_yaml_cpp(tmp_path: Path, key: str) -> None:
    """yaml-cpp reads `~` and an empty value as Null (src/singledocparser.cpp:97-101); as<T> of it fails."""
    text = GOOD_YAML.format(image="m.pgm") + ("mode: ~\n" if key == "mode" else "")
    if key == "image":
        text = text.replace("image: m.pgm", "image:")
    (tmp_path / "m.yaml").write_text(text)
    _refused(run_cli("map", "info", tmp_path / "m.yaml"), f"{key}: must be a scalar, not a null")


def test_map_yaml_with_a_key_twice_takes_the_first_value_like_nav2(tmp_path: Path) -> None:
    """yaml-cpp 0.7 keeps both pairs and node[key] finds the first (impl.h:118-170); checked with libyaml-cpp."""
    shutil_copy_example(tmp_path)
    text = (
        "image: example_room.pgm\nresolution: 0.05\norigin: [-1.358, -3.109, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\nresolution: 0.1\nfree_thresh: 0.25\n"
    )
    (tmp_path / "m.yaml").write_text(text)
    m = load_map(tmp_path / "m.yaml")
    assert (m.resolution, m.free_thresh) == (0.05, 0.196)
    assert m.repeated_keys == (("resolution", (2, 7)), ("free_thresh", (6, 8)))
    assert np.array_equal(m.data, load_map(EXAMPLE).data)
    warnings = map_warnings(m)
    assert any(
        "key 'resolution' appears 2 times (lines 2, 7): map_server's yaml-cpp uses the first (line 2)" in w
        for w in warnings
    )
    r = run_cli("map", "info", tmp_path / "m.yaml")
    assert r.code == 0 and r.out.startswith("map 90x140 cells = 4.5 x 7.0 m, res 0.05")
    assert r.err.count("appears 2 times") == 2


def test_alias_bomb_in_a_map_yaml_is_not_expanded(tmp_path: Path) -> None:
    lines = ['a: &a ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    lines += [
        f"{chr(98 + i)}: &{chr(98 + i)} [*{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}, *{chr(97 + i)}]"
        for i in range(9)
    ]
    shutil_copy_example(tmp_path)
    text = "\n".join(lines) + "\n" + GOOD_YAML.format(image="example_room.pgm") + "origin2: *j\n"
    (tmp_path / "m.yaml").write_text(text)
    r = run_cli("map", "info", tmp_path / "m.yaml", timeout=20)
    assert r.code == 0 and "unknown YAML keys" in r.err


# --- 14.10: command-line values -------------------------------------------------------------------


@pytest.mark.parametrize(("x", "y"), [("nan", "0"), ("inf", "0"), ("-inf", "0"), ("0", "-nan"), ("-Infinity", "1")])
def test_keepout_make_from_a_non_finite_point(tmp_path: Path, x: str, y: str) -> None:
    """`--from -inf 0` was read as an option and ended in argparse's multi-line usage error."""
    shutil_copy_example(tmp_path)
    (tmp_path / "m.yaml").write_text(EXAMPLE.read_text())
    before = _listing(tmp_path)
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--from", x, y)
    _refused(r, "seed point", "must be finite numbers")
    assert _listing(tmp_path) == before


def test_negative_numbers_in_any_notation_are_values(tmp_path: Path) -> None:
    """argparse knew only `-1` and `-.5` as negative numbers; `-1.7e-1`, `-1.` and `-inf` were options."""
    shutil_copy_example(tmp_path)
    (tmp_path / "m.yaml").write_text(EXAMPLE.read_text())
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--from", "-1.7e-1", "7E-2", "-o", tmp_path / "k.yaml")
    assert r.code == 0, r.err
    assert r.out.splitlines()[0] == "allowed cells 7744 m2 19.36"  # the seed's home (-0.17, 0.07)
    r = run_cli("keepout", "fit", tmp_path / "k.yaml", tmp_path / "m.yaml", "--from", "-1.7e-1", "7e-2", "--refill")
    assert r.code == 0, r.err
    r = run_cli("map", "show", EXAMPLE, "--pose", "-1.", "-2.5e-1", "-1.5e0", "-o", tmp_path / "x.png")
    assert r.code == 0 and (tmp_path / "x.png").is_file(), r.err
    r = run_cli("keepout", "make", tmp_path / "m.yaml", "--from", "-x", "0")
    assert r.code == 2 and "argument --from: expected 2 arguments" in r.err  # a word that is no number stays one


def test_map_show_output_onto_a_folder(tmp_path: Path) -> None:
    (tmp_path / "pic").mkdir()
    r = run_cli("map", "show", EXAMPLE, "-o", tmp_path / "pic")
    _refused(r, str(tmp_path / "pic"), "is a folder")
    assert _listing(tmp_path / "pic") == []


@pytest.mark.parametrize("digits", ["-1", "0", "18"])
def test_map_convert_origin_digits_out_of_range(tmp_path: Path, digits: str) -> None:
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "c", "--origin-digits", digits)
    _refused(r, f"--origin-digits {digits} must be 1..17")
    assert _listing(tmp_path) == []


def test_map_convert_output_onto_a_folder(tmp_path: Path) -> None:
    (tmp_path / "c.yaml").mkdir()
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "c")
    _refused(r, "c.yaml", "is a folder")
    assert _listing(tmp_path) == ["c.yaml"]  # and no c.pgm beside it


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_map_show_pose_not_finite(tmp_path: Path, value: str) -> None:
    r = run_cli("map", "show", EXAMPLE, "--pose", value, "0", "0", "-o", tmp_path / "x.png")
    _refused(r, "--pose", "must be finite")
    assert _listing(tmp_path) == []
