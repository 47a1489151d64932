"""`mapkeeper supervise` driven by a scenario file (the unattended way, e.g. on a test robot)."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from tests.components.conftest import store_of, write_spec
from tests.helpers import REPO, build_file_tree, run_cli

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


@pytest.mark.parametrize("verb", ["supervise", "mapper"])
def test_a_scenario_that_is_not_utf8_is_one_line_and_exit_2_before_anything_starts(
    tmp_path: Path, maps_dir: Path, verb: str
) -> None:
    """Issue 14.10: a binary or Latin-1 scenario file is named with the reason, nothing starts or is written."""
    spec = write_spec(tmp_path, maps_dir)
    bad = tmp_path / "day.txt"
    bad.write_bytes(b"enable\ndrive 0.2 0 5 # caf\xe9\n")
    control = tmp_path / "ctl.sock"
    before = sorted(p.relative_to(maps_dir) for p in maps_dir.rglob("*"))
    r = run_cli(verb, "--spec", spec, "--sim", "--maps-dir", maps_dir, "--control", control, "--scenario", bad)
    assert r.code == 2, r.err
    [line] = r.err.strip().splitlines()
    assert str(bad) in line and "not UTF-8 text (byte 0xe9 at offset 26)" in line, line
    assert "Traceback" not in r.err and r.out == ""
    assert not control.exists(), "nothing started"
    assert sorted(p.relative_to(maps_dir) for p in maps_dir.rglob("*")) == before, "nothing written"


def test_a_control_socket_in_a_missing_folder_is_a_usage_error(tmp_path: Path, maps_dir: Path) -> None:
    spec = write_spec(tmp_path, maps_dir)
    r = run_cli("supervise", "--spec", spec, "--control", tmp_path / "no" / "ctl.sock")
    assert r.code == 2
    assert "cannot create the control socket" in r.err and "Traceback" not in r.err


def without_ros(tmp_path: Path, maps_dir: Path) -> tuple[Path, dict[str, str]]:
    """A spec asking for the ROS 2 backend, and an environment in which rclpy cannot be imported."""
    spec = write_spec(tmp_path, maps_dir)
    doc = yaml.safe_load(spec.read_text())
    doc["services"]["supervisor_backend"] = "ros2"
    spec.write_text(yaml.safe_dump(doc, sort_keys=False))
    # a shell that sourced ROS puts its site-packages on PYTHONPATH: run with this checkout only
    return spec, {"PYTHONPATH": str(REPO), "AMENT_PREFIX_PATH": "", "MAPKEEPER_SYSTEMCTL": "true"}


@pytest.mark.parametrize("verb", ["supervise", "mapper"])
def test_without_ros2_the_rclpy_backend_says_what_to_do(tmp_path: Path, maps_dir: Path, verb: str) -> None:
    """Issue 13.3: no ModuleNotFoundError traceback but exit 2, how to source ROS 2, or --sim."""
    spec, env = without_ros(tmp_path, maps_dir)
    before = sorted(p.relative_to(maps_dir) for p in maps_dir.rglob("*"))
    r = run_cli(verb, "--spec", spec, "--maps-dir", maps_dir, env=env, timeout=60)
    assert r.code == 2, r.err
    assert "Traceback" not in r.err
    assert "the ROS 2 backend needs rclpy" in r.err
    assert "source /opt/ros/humble/setup.bash" in r.err and "--sim" in r.err
    assert sorted(p.relative_to(maps_dir) for p in maps_dir.rglob("*")) == before, "nothing written"


def test_supervise_on_an_empty_store_says_how_to_get_a_first_map(tmp_path: Path) -> None:
    """Issue 13.3: it keeps slam_toolbox in localization, says how to make or install the first map."""
    maps = tmp_path / "maps"
    maps.mkdir()
    spec = write_spec(tmp_path, maps)
    build_file_tree(tmp_path, {"idle.txt": "speed 0\nwait 70\nstop\n"})
    r = run_cli("supervise", "--spec", spec, "--sim", "--maps-dir", maps, "--scenario", tmp_path / "idle.txt")
    assert r.code == 0, r.err
    [hint] = [ln for ln in r.err.splitlines() if "no kept map in" in ln]
    assert "`mapkeeper mapper`" in hint and "`mapkeeper maps install-first NAME`" in hint
    tried = [ln for ln in r.err.splitlines() if "kept graph not running: no kept graph" in ln]
    assert len(tried) >= 2, "tried again later (the first map may be installed meanwhile)"
    assert "Traceback" not in r.err
