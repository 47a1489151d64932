"""`mapkeeper supervise` driven by a scenario file (the unattended way, e.g. on a test robot)."""

from __future__ import annotations

from pathlib import Path

from tests.components.conftest import store_of, write_spec
from tests.helpers import build_file_tree, run_cli

DAY = """\
# a short drive, then stop as SIGTERM would
speed 0
wait 2
enable
drive 0.2 0 5   # 1 m
disable
wait 8
stop
"""


def test_a_scenario_file_from_the_environment_runs_to_its_stop(tmp_path: Path, maps_dir: Path) -> None:
    spec = write_spec(tmp_path, maps_dir)
    build_file_tree(tmp_path, {"day.txt": DAY})
    store = store_of(maps_dir)
    before = store.kept_version()
    r = run_cli(
        "supervise", "--spec", spec, "--maps-dir", maps_dir, env={"MAPKEEPER_SIM_SCENARIO": str(tmp_path / "day.txt")}
    )
    assert r.code == 0, r.err
    kept = store.kept_version()
    assert kept is not None and kept != before and kept.why == "after a drive"
    assert "map kept (after a drive): graph ok, image ok" in r.err
    assert r.out == "", "logs go to stderr (or the journal), never stdout"


def test_a_bad_scenario_line_is_named_with_file_and_line(tmp_path: Path, maps_dir: Path) -> None:
    spec = write_spec(tmp_path, maps_dir)
    build_file_tree(tmp_path, {"bad.txt": "enable\ndrive 0.2\n"})
    r = run_cli("supervise", "--spec", spec, "--sim", "--scenario", tmp_path / "bad.txt")
    assert r.code == 2
    assert f"{tmp_path / 'bad.txt'}:2: drive takes 3 argument(s), got 1" in r.err
    assert "Traceback" not in r.err


def test_a_control_socket_in_a_missing_folder_is_a_usage_error(tmp_path: Path, maps_dir: Path) -> None:
    spec = write_spec(tmp_path, maps_dir)
    r = run_cli("supervise", "--spec", spec, "--control", tmp_path / "no" / "ctl.sock")
    assert r.code == 2
    assert "cannot create the control socket" in r.err and "Traceback" not in r.err
