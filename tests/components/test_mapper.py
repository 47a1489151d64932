"""`mapkeeper mapper --sim`: preflight, the mapping session as a real process, the original in the store."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from mapkeeper.components.mapper import preflight, save_first_map
from mapkeeper.store import GuardRefused, guards
from tests.components.conftest import mapped_node, store_of, write_spec
from tests.components.simctl import SimProcess, short_dir
from tests.helpers import build_file_tree, run_cli


def fake_tool(folder: Path, name: str, script: str) -> Path:
    build_file_tree(folder, {name: "#!/bin/sh\n" + script + "\n"})
    p = folder / name
    p.chmod(0o755)
    return p


def test_preflight_refuses_running_navigation_a_second_slam_and_the_charger(tmp_path: Path) -> None:
    active = fake_tool(tmp_path, "systemctl", 'test "$3" = rosorin-nav.service && exit 0; exit 3')
    busy = fake_tool(tmp_path, "pgrep", 'echo "4242 /opt/ros/humble/lib/slam_toolbox/async_slam_toolbox_node"')
    problems = preflight(navigation_unit="rosorin-nav", plugged=True, systemctl=str(active), pgrep=str(busy))
    assert len(problems) == 3
    assert "rosorin-nav is running" in problems[0] and "systemctl stop rosorin-nav" in problems[0]
    assert "4242" in problems[1] and "kill -TERM" in problems[1]
    assert "plugged in" in problems[2]
    idle = fake_tool(tmp_path, "idle", "exit 1")
    assert preflight(navigation_unit="rosorin-nav", plugged=False, systemctl=str(idle), pgrep=str(idle)) == []


def test_mapper_cli_refuses_while_navigation_runs(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    spec = write_spec(tmp_path, maps)
    active = fake_tool(tmp_path, "systemctl", "exit 0")
    r = run_cli("mapper", "--spec", spec, "--sim", env={"MAPKEEPER_SYSTEMCTL": str(active)}, timeout=60)
    assert r.code == 1
    assert "preflight refused" in r.err and "sudo systemctl stop rosorin-nav" in r.err
    assert list(maps.iterdir()) == [], "nothing written"


def run_mapper(tmp_path: Path, maps: Path, spec: Path) -> tuple[int, str, str]:
    idle = fake_tool(tmp_path, "idle", "exit 1")
    p = SimProcess(
        "mapper",
        spec,
        maps,
        sock_dir=short_dir(),
        env={"MAPKEEPER_SYSTEMCTL": str(idle), "MAPKEEPER_PGREP": str(idle)},
        extra=("--json",),
    )
    try:
        p.run("speed 0", "enable")
        for _ in range(4):
            p.run("drive 0.2 0 10", "drive 0 0.8 1.9635")
        p.run("disable", "wait 6")
        assert p.sim()["nodes"] > 20, "the async node keeps a node about every 0.36 m (shouldProcessScan + karto)"
        p.proc.send_signal(signal.SIGINT)
        code = p.proc.wait(timeout=120)
        assert p.proc.stdout is not None
        out = p.proc.stdout.read().decode()
        return code, out, p.output()
    finally:
        p.close()


def test_a_first_map_session_keeps_the_original_and_installs_the_kept_graph(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    spec = write_spec(tmp_path, maps)
    code, out, err = run_mapper(tmp_path, maps, spec)
    assert code == 0, err
    doc = json.loads(out)
    assert doc["original"] is True and doc["installed"] is True
    assert doc["summary"].startswith("map ") and " cells = " in doc["summary"] and "occupied" in doc["summary"]
    assert doc["stats"]["unknown"] > 0, "free_thresh 0.196: map_saver's 205 stays unknown"
    for ext in ("posegraph", "data", "pgm", "yaml"):
        assert (maps / f"room_20260928.{ext}").is_file()
    assert doc["posegraph_bytes"] == (maps / "room_20260928.posegraph").stat().st_size
    assert "mapping: /map received" in err
    # --json: the prompt is an instruction for the person at the robot, a plain stderr line (not a warning)
    assert any(ln.startswith("mapping: /map received") and "Drive the room" in ln for ln in err.splitlines())
    assert "warning: mapping" not in err
    store = store_of(maps)
    kept = store.kept_version()
    assert kept is not None and kept.why == "first map"
    assert store.verify() == []
    assert not [p for p in maps.iterdir() if p.name.startswith(".mapper-")]

    # a second session never overwrites the original: it waits for a remap commit
    code, out, err = run_mapper(tmp_path, maps, spec)
    assert code == 0, err
    doc2 = json.loads(out)
    assert doc2["original"] is False
    folder = Path(doc2["folder"])
    assert folder.name.startswith("remap_") and (folder / "room_20260928.posegraph").is_file()
    assert store.kept_version() == kept


def test_the_first_map_passes_the_same_guards_as_every_save(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """serialize_map answering 0 without writing is refused by the store's guard, and so is a new guard's case."""
    maps = tmp_path / "maps"
    maps.mkdir()
    store = store_of(maps)
    node = mapped_node()
    real = node.serialize_map
    monkeypatch.setattr(node, "serialize_map", lambda filename: 0)
    with pytest.raises(GuardRefused) as exc:
        save_first_map(store, node)
    assert exc.value.reason == "nothing written" and exc.value.quarantine is not None
    assert store.kept_version() is None and not list(maps.glob("room_20260928.*")), "nothing kept"

    def one_more_guard(s: guards.StagedSave) -> guards.Refusal | None:
        return guards.Refusal("test guard", f"refuses the {s.why}") if s.why == "first map" else None

    monkeypatch.setattr(node, "serialize_map", real)
    monkeypatch.setattr(guards, "GUARDS", (*guards.GUARDS, one_more_guard))
    with pytest.raises(GuardRefused, match=r"save refused \(test guard\): refuses the first map"):
        save_first_map(store, node)
    assert store.kept_version() is None and not list(maps.glob("room_20260928.*"))
    assert len(list(store.quarantine_dir.iterdir())) == 2
    monkeypatch.setattr(guards, "GUARDS", guards.GUARDS[:-1])
    first = save_first_map(store, node)
    assert first.original and first.installed and store.verify() == []


def test_preflight_refuses_other_cmd_vel_publishers_naming_them(tmp_path: Path) -> None:
    """Issue 10.11 (the seed's trap): a second /cmd_vel publisher latches the driver's e-stop."""
    idle = fake_tool(tmp_path, "idle", "exit 1")
    problems = preflight(
        navigation_unit="rosorin-nav",
        plugged=False,
        cmd_vel_publishers=["/teleop_twist_keyboard", "/velocity_smoother"],
        systemctl=str(idle),
        pgrep=str(idle),
    )
    [problem] = problems
    assert "2 other node(s) publish /cmd_vel (/teleop_twist_keyboard, /velocity_smoother)" in problem
    assert "e-stop" in problem
    none = preflight(navigation_unit="x", plugged=False, cmd_vel_publishers=[], systemctl=str(idle), pgrep=str(idle))
    assert none == []


def test_mapper_cli_refuses_when_another_node_publishes_cmd_vel(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    spec = write_spec(tmp_path, maps)
    world = tmp_path / "world.json"
    world.write_text(json.dumps({"truth": [0.0, 0.0, 0.0], "cmd_vel_publishers": ["/gamepad_teleop"]}))
    idle = fake_tool(tmp_path, "idle", "exit 1")
    r = run_cli(
        "mapper",
        "--spec",
        spec,
        "--sim",
        "--sim-world",
        world,
        env={"MAPKEEPER_SYSTEMCTL": str(idle), "MAPKEEPER_PGREP": str(idle)},
        timeout=60,
    )
    assert r.code == 1, r.err
    assert "preflight refused" in r.err and "publish /cmd_vel (/gamepad_teleop)" in r.err
    assert list(maps.iterdir()) == [], "nothing written"
