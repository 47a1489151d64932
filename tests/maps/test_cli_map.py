"""`mapkeeper map info` / `map convert` as real processes, and the import-cost promise."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mapkeeper.maps import load_map, save_map
from tests.helpers import REPO, build_file_tree, run_cli, shared_path

EXAMPLE = REPO / "maps" / "example_room.yaml"


def test_info_seed_format_line() -> None:
    r = run_cli("map", "info", EXAMPLE)
    assert r.code == 0, r.err
    lines = r.out.splitlines()
    assert lines[0] == (
        "map 90x140 cells = 4.5 x 7.0 m, res 0.05, origin -1.36 -3.11; occupied 838 free 7744 unknown 4018"
    )
    assert "pixels: 3 grey levels, 0..254; most common 254: 7744, 205: 4018, 0: 838" in r.out
    assert r.err == ""  # the example has nothing to warn about


def test_info_json_is_one_document() -> None:
    r = run_cli("map", "info", EXAMPLE, "--json")
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert (doc["width"], doc["height"], doc["free"], doc["occupied"], doc["unknown"]) == (90, 140, 7744, 838, 4018)
    assert doc["origin"] == [-1.358, -3.109, 0.0] and doc["warnings"] == [] and doc["unknown_keys"] == []


def test_info_warnings(tmp_path: Path) -> None:
    shutil.copy(REPO / "maps" / "example_room.pgm", tmp_path / "r.pgm")
    build_file_tree(
        tmp_path,
        {
            "r.yaml": "image: r.pgm\nmode: trinary\nresolution: 0.05\norigin: [-13.1, -7.62, 0.3]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.25\nframe_id: map\nsampling: 2\n"
        },
    )
    r = run_cli("map", "info", tmp_path / "r.yaml", "--json")
    doc = json.loads(r.out)
    w = doc["warnings"]
    assert any("4018 pixels of 205" in x and "read as FREE" in x for x in w)
    assert any("origin x -13.1 has only 3 significant digits" in x and "1.0 cells" in x for x in w)
    assert any("origin yaw 0.3" in x for x in w)
    assert any("unknown YAML keys (map_server ignores them): frame_id, sampling" in x for x in w)
    assert doc["free"] == 7744 + 4018  # what Nav2 really loads under free_thresh 0.25
    r = run_cli("map", "info", tmp_path / "r.yaml")
    assert r.err.count("warning: ") == 4


def test_real_map_info_counts() -> None:
    y = shared_path("data/maps/nav2bringup_humble_turtlebot3_world.yaml")
    r = run_cli("map", "info", y, "--json")
    doc = json.loads(r.out)
    m = load_map(y)
    assert doc["free"] == int((m.data == 0).sum()) and doc["unknown"] == int((m.data == -1).sum())
    assert doc["free"] + doc["occupied"] + doc["unknown"] == 384 * 384


def test_convert_round_trip_and_warning(tmp_path: Path) -> None:
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "copy")
    assert r.code == 0 and r.err == "", r.err
    assert (tmp_path / "copy.pgm").read_bytes() == (REPO / "maps" / "example_room.pgm").read_bytes()
    assert (tmp_path / "copy.yaml").read_text() == (
        "image: copy.pgm\nmode: trinary\nresolution: 0.05\norigin: [-1.358, -3.109, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196"
    )
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "saver", "--free-thresh", "0.25", "--origin-digits", "3")
    assert r.code == 0
    assert "free_thresh 0.25 with 4018 unknown cells" in r.err
    assert "origin: [-1.36, -3.11, 0]" in (tmp_path / "saver.yaml").read_text()
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "bad", "--free-thresh", "0.7", "--occupied-thresh", "0.2")
    assert r.code == 2 and "thresholds" in r.err
    assert not (tmp_path / "bad.yaml").exists() and not (tmp_path / "bad.pgm").exists()
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "s", "--format", "png", "--mode", "scale")
    assert r.code == 0
    assert (load_map(tmp_path / "s.yaml").data == load_map(EXAMPLE).data).all()


def test_importing_the_package_and_cli_loads_no_numpy() -> None:
    code = "import sys, mapkeeper.cli, mapkeeper.maps; sys.exit(1 if 'numpy' in sys.modules else 0)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=REPO, check=False)
    assert proc.returncode == 0


def test_output_into_a_missing_folder_creates_it(tmp_path: Path) -> None:
    """One rule for every writer (README conventions): missing folders of an output path are created."""
    missing = tmp_path / "nodir"
    r = run_cli(
        "keepout", "make", REPO / "maps" / "example_room.yaml", "--from", "-0.17", "0.07", "-o", missing / "x.yaml"
    )
    assert r.code == 0, r.err
    assert sorted(p.name for p in missing.iterdir()) == ["x.pgm", "x.yaml"]
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "a" / "b" / "copy")
    assert r.code == 0, r.err
    assert (tmp_path / "a" / "b" / "copy.pgm").read_bytes() == (REPO / "maps" / "example_room.pgm").read_bytes()
    r = run_cli("map", "show", EXAMPLE, "-o", tmp_path / "pics" / "room.png")
    assert r.code == 0 and (tmp_path / "pics" / "room.png").is_file()
    r = run_cli("render", "specs/rosorin.yaml", "--out", tmp_path / "r" / "s" / "robot")
    assert r.code == 0 and (tmp_path / "r" / "s" / "robot" / "MANIFEST.json").is_file()


def test_bad_input_leaves_no_folder_behind(tmp_path: Path) -> None:
    build_file_tree(tmp_path, {"bad.yaml": "image: nowhere.pgm\nresolution: 0.05\n"})
    r = run_cli("map", "convert", tmp_path / "bad.yaml", "-o", tmp_path / "new" / "x")
    assert r.code == 2 and not (tmp_path / "new").exists()
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "new2" / "x", "--free-thresh", "0.9")
    assert r.code == 2 and "thresholds" in r.err and not (tmp_path / "new2").exists()
    r = run_cli("keepout", "make", EXAMPLE, "--from", "50", "50", "-o", tmp_path / "new3" / "k.yaml")
    assert r.code == 2 and not (tmp_path / "new3").exists()


def test_output_through_a_file_is_bad_input(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    r = run_cli("map", "convert", EXAMPLE, "-o", tmp_path / "file" / "sub" / "x")
    assert r.code == 2 and f"{tmp_path / 'file'} is a file, not a folder" in r.err
    assert "Traceback" not in r.err and sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_convert_warns_when_trinary_collapses_a_scale_mask(tmp_path: Path) -> None:
    """13.14: the Nav2 depot speed mask (scale, 1.0 / 0.0) holds 57947 cells between 0 and 100."""
    src = shared_path("data/maps/nav2bringup_depot_speed.yaml")
    r = run_cli("map", "convert", src, "-o", tmp_path / "t")
    assert r.code == 0, r.err
    assert (
        "57947 cells hold values between 0 and 100 (a scale or raw map: costs, speed limits); trinary collapses "
        "them to free (4228), occupied (0) or unknown (53719); mode raw keeps every value (map convert --mode raw)"
    ) in r.err
    r = run_cli("map", "convert", src, "-o", tmp_path / "r", "--mode", "raw")
    assert r.code == 0 and r.err == "", r.err
    assert np.array_equal(load_map(tmp_path / "r.yaml").data, load_map(src).data)


def test_save_map_prints_nothing_and_returns_its_warnings(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """12.7: the library returns warnings; only the command prints them."""
    m = load_map(shared_path("data/maps/nav2bringup_depot_speed.yaml"))
    saved = save_map(m, tmp_path / "t")
    assert capsys.readouterr() == ("", "")
    assert len(saved.warnings) == 1 and saved.warnings[0].startswith(f"{tmp_path / 't'}: 57947 cells")


def test_areas_and_lengths_are_rounded_for_people() -> None:
    """13.8: `keepout make` printed `m2 35300.46000000001` (the raw float of 14120184 cells at 0.05 m)."""
    from mapkeeper.maps.stats import human

    area = 14120184 * 0.05 * 0.05
    assert repr(area) != "35300.46"  # the float itself carries the noise
    assert human(area) == "35300.46"
    assert (human(19.36), human(20.0), human(-0.0001), human(-1.3579, 3)) == ("19.36", "20", "0", "-1.358")
