"""The roles read the validated spec (defaults applied) from spec.resolved.json, not the raw YAML (issue 12.3).

Also the ties that keep the one place for each on-robot fact honest: the roles spell no on-robot path of
their own, the rendered units name the paths the JSON gives, the JSON's launch_opens is what the rendered
launch files really open, and every rendered file is placed on the robot and carries the header the
deploy recognises as mapkeeper's.
"""

from __future__ import annotations

import json
import re
import sys
import types
from pathlib import Path
from typing import Any

import pytest
import yaml

from mapkeeper.onrobot import GENERATED_MARK, ON_ROBOT, RESOLVED
from mapkeeper.render import MANIFEST, render
from mapkeeper.schema import load_spec
from tests.helpers import REPO, run_cli
from tests.render.test_launch import _LaunchDescription, _Node
from tests.schema.patching import patched_spec_text
from tests.store.storekit import ORIGINAL, make_store, write_first_map, write_image

SEED = REPO / "specs" / "rosorin.yaml"
PLAYBOOKS = REPO / "playbooks"


def _spec_without(tmp_path: Path, section: str, key: str) -> Path:
    data = yaml.safe_load(SEED.read_text(encoding="utf-8"))
    del data[section][key]
    out = tmp_path / "spec" / "robot.yaml"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return out


def _resolved(files: dict[str, str]) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(files[RESOLVED])
    return doc


def test_a_spec_without_maps_live_gives_the_roles_the_models_default(tmp_path: Path, local_play: Any) -> None:
    spec = _spec_without(tmp_path, "maps", "live")
    assert run_cli("validate", spec).code == 0  # the model's default applies: room_live
    r = local_play([], {"robot": spec}, ["mapkeeper_maps", "mapkeeper_names", "mapkeeper_cli"], roles=["mapkeeper"])
    assert r.rc == 0, r.out[-3000:]
    facts = r.facts["robot"]
    assert facts["mapkeeper_maps"]["live"] == "room_live"
    assert facts["mapkeeper_names"]["keepout_mask"] == "room_live_keepout.yaml"  # what keepout.yml installs
    assert facts["mapkeeper_cli"] == ON_ROBOT["cli"]


def test_a_spec_that_does_not_validate_stops_only_its_robot(tmp_path: Path, local_play: Any) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SEED.read_text(encoding="utf-8").replace("value: 8.0", "value: 30.0"), encoding="utf-8")
    r = local_play([], {"good": SEED, "bad": bad}, ["mapkeeper_maps"], roles=["mapkeeper"])
    assert r.rc != 0
    assert f"bad: {bad}:" in r.out and "slam.overrides.max_laser_range.value" in r.out
    assert "Traceback" not in r.out
    assert set(r.facts) == {"good"}


def test_the_resolved_spec_is_rendered_deterministically_and_in_the_manifest(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert run_cli("render", SEED, "--out", out).code == 0
    text = (out / RESOLVED).read_text(encoding="utf-8")
    doc = json.loads(text)
    assert doc["generated"].startswith(GENERATED_MARK)
    assert doc["spec"]["maps"]["live"] == "room_live" and doc["spec"]["keeping"]["periodic_save_s"] == 600.0
    assert doc["spec_sha256"] == load_spec(SEED).sha256
    assert str(tmp_path) not in text and str(REPO) not in text  # no controller paths
    assert text == render(load_spec(SEED))[RESOLVED]
    manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    assert RESOLVED in manifest
    # the diff rules cover it like any rendered file: a hand edit is drift, flagged against the manifest
    (out / RESOLVED).write_text(text.replace('"room_live"', '"elsewhere"'), encoding="utf-8")
    drift = run_cli("diff", SEED, out, "--json")
    assert drift.code == 1
    [changed] = json.loads(drift.out)["changed"]
    assert changed["path"] == RESOLVED and changed["hand_edited"]


def test_on_robot_paths_come_from_one_place(seed_files: dict[str, str]) -> None:
    doc = _resolved(seed_files)
    on_robot = doc["on_robot"]
    assert {k: on_robot[k] for k in ON_ROBOT} == ON_ROBOT
    assert on_robot["spec"] == f"{ON_ROBOT['spec_dir']}/rosorin.yaml"
    # the rendered supervisor unit runs exactly the CLI and the spec the playbooks install
    unit = seed_files["systemd/rosorin-mapkeeper.service"]
    exec_start = re.search(r"^ExecStart=(.*)$", unit, re.MULTILINE)
    assert exec_start is not None
    assert exec_start.group(1).split()[:4] == [on_robot["cli"], "supervise", "--spec", on_robot["spec"]]
    for entry in doc["install"]:
        if entry["kind"] == "unit":
            name = entry["dest"].removeprefix(ON_ROBOT["unit_dir"] + "/")
            assert "/" not in name and name == f"{entry['service']}.service"
            assert entry["validate"] == f"{ON_ROBOT['verify_unit']} %s {name} {ON_ROBOT['unit_staging']}"
    # and the roles spell none of them themselves: every on-robot path reaches them through the JSON
    spelled = []
    for f in sorted((PLAYBOOKS / "roles").rglob("*")):
        if f.is_file() and f.suffix in {".yml", ".yaml", ".j2", ".sh", ""}:
            text = f.read_text(encoding="utf-8")
            spelled += [f"{f.relative_to(PLAYBOOKS)}: {v}" for v in set(ON_ROBOT.values()) if v in text]
    assert spelled == []


def test_every_rendered_file_has_a_place_on_the_robot_and_the_header(seed_files: dict[str, str]) -> None:
    doc = _resolved(seed_files)
    rendered = sorted(p for p in seed_files if p not in {MANIFEST, RESOLVED})
    placed = [e["rel"] for e in doc["install"] if e["kind"] != "stage"]
    assert sorted(placed) == rendered
    staged = [e["rel"] for e in doc["install"] if e["kind"] == "stage"]
    assert staged == sorted(p for p in rendered if p.startswith("systemd/"))
    kinds = [e["kind"] for e in doc["install"]]
    assert kinds.index("unit") > max(i for i, k in enumerate(kinds) if k == "stage"), "units are staged first"
    for e in doc["install"]:
        assert e["sha256"] == json.loads(seed_files[MANIFEST])[e["rel"]]
        assert e["backup"] == (e["kind"] != "stage")
        # the deploy takes a robot file without this mark for the robot owner's own (kept as a backup)
        assert any(GENERATED_MARK in line for line in seed_files[e["rel"]].splitlines()[:3]), e["rel"]


def _opened(text: str, share: str, monkeypatch: pytest.MonkeyPatch) -> set[str]:
    """Every file a launch file hands to a node when it runs: parameter files and *_filename values."""
    launch = types.ModuleType("launch")
    launch.LaunchDescription = _LaunchDescription  # type: ignore[attr-defined]
    actions = types.ModuleType("launch_ros.actions")
    actions.Node = _Node  # type: ignore[attr-defined]
    packages = types.ModuleType("ament_index_python.packages")
    packages.get_package_share_directory = lambda pkg: share  # type: ignore[attr-defined]
    for name, mod in {
        "launch": launch,
        "launch_ros": types.ModuleType("launch_ros"),
        "launch_ros.actions": actions,
        "ament_index_python": types.ModuleType("ament_index_python"),
        "ament_index_python.packages": packages,
    }.items():
        monkeypatch.setitem(sys.modules, name, mod)
    namespace: dict[str, Any] = {"__name__": "launch_file"}
    exec(compile(text, "launch_file.py", "exec"), namespace)
    opened: set[str] = set()
    for action in namespace["generate_launch_description"]().actions:
        for p in action.kwargs.get("parameters", []):
            if isinstance(p, str):
                opened.add(p)
            elif isinstance(p, dict):
                opened |= {v for k, v in p.items() if k.endswith("_filename") or k == "map_file_name"}
    return opened


@pytest.mark.parametrize("keepout", [True, False])
def test_launch_opens_is_what_the_rendered_launch_files_open(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, keepout: bool
) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    spec = tmp_path / "robot.yaml"
    patch = {"maps": {"directory": str(maps)}, "keepout": {"enabled": keepout}}
    spec.write_text(patched_spec_text(patch), encoding="utf-8")
    files = render(load_spec(spec))
    doc = _resolved(files)
    # everything a launch file may look for in the maps folder is there, so every optional node starts: the
    # pose files, and a keepout mask the store stamped with the kept map's identity (nav.launch.py serves no other)
    for name in ("last_pose.json", "home_pose.json"):
        (maps / name).write_text('{"x": 0, "y": 0, "yaw": 0}\n', encoding="utf-8")
    write_first_map(maps)
    store = make_store(maps)
    assert store.install_first(ORIGINAL)
    write_image(maps / "room_live_keepout")
    store.stamp_identity(maps / "room_live_keepout.yaml")
    opened_by: dict[str, set[str]] = {}
    for rel in files:
        if rel.startswith("launch/"):
            opened_by[rel] = _opened(files[rel], doc["on_robot"]["share_dir"], monkeypatch)
    # files in the maps folder are looked for first (os.path.exists / try); everything else must exist
    required = {p for opened in opened_by.values() for p in opened if not p.startswith(str(maps) + "/")}
    assert required == set(doc["launch_opens"])
    assert all(p.startswith("/") for p in doc["launch_opens"])
    # and per launch file (launch_files), each named by its absolute path in the package folder
    assert {rel: set(f["opens"]) for rel, f in doc["launch_files"].items()} == opened_by
    package = doc["on_robot"]["package_dir"]
    assert {rel: f["path"] for rel, f in doc["launch_files"].items()} == {rel: f"{package}/{rel}" for rel in opened_by}
