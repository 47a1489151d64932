"""`mapkeeper map info` / `map convert` as real processes, and the import-cost promise."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from mapkeeper.maps import load_map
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


def test_output_into_a_missing_folder_is_bad_input(tmp_path: Path) -> None:
    """An -o path into a folder that does not exist: exit 2 naming the folder, no traceback."""
    missing = tmp_path / "nodir"
    r = run_cli(
        "keepout", "make", REPO / "maps" / "example_room.yaml", "--from", "-0.17", "0.07", "-o", missing / "x.yaml"
    )
    assert r.code == 2
    assert f"{missing}: cannot write x.pgm: the folder does not exist" in r.err
    assert "Traceback" not in r.err
    assert not missing.exists()
