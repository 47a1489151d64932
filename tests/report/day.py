"""A simulated robot day for the report: real `mapkeeper` processes against the slam_toolbox simulator.

The mapper makes the first map; a keepout mask and a home pose are made and stamped for it; the
supervisor saves after drives, refuses a save whose graph grew on a stand (phantom nodes), and stops;
a second mapper session makes a fresh map that `maps commit-remap` keeps under a new identity (the mask
and the home pose are stale from then on); the supervisor saves once more on the new map. Every step
goes through the CLI as on a robot (tests/components/simctl.py drives the simulator).
"""

from __future__ import annotations

import json
import signal
from dataclasses import dataclass
from pathlib import Path

from tests.components.conftest import store_of, write_spec
from tests.components.simctl import SimProcess, short_dir
from tests.helpers import build_file_tree, run_cli

__all__ = ["Day", "simulated_day"]


@dataclass(frozen=True)
class Day:
    """Where the day left its store, and what happened in it."""

    maps: Path
    spec: Path
    env: dict[str, str]
    first_identity: str
    remap_identity: str
    refused_reason: str


def _idle_tools(folder: Path) -> dict[str, str]:
    """systemctl / pgrep stand-ins that say nothing runs (navigation stopped, no other slam_toolbox)."""
    build_file_tree(folder, {"idle": "#!/bin/sh\nexit 3\n"})
    (folder / "idle").chmod(0o755)
    return {"MAPKEEPER_SYSTEMCTL": str(folder / "idle"), "MAPKEEPER_PGREP": str(folder / "idle")}


def _mapper(spec: Path, maps: Path, env: dict[str, str], laps: int) -> dict[str, object]:
    p = SimProcess("mapper", spec, maps, sock_dir=short_dir(), env=env, extra=("--json",))
    try:
        p.run("speed 0", "enable")
        for _ in range(laps):
            p.run("drive 0.2 0 10", "drive 0 0.8 1.9635")
        p.run("disable", "wait 6")
        p.proc.send_signal(signal.SIGINT)
        code = p.proc.wait(timeout=120)
        assert p.proc.stdout is not None
        out = p.proc.stdout.read().decode()
        assert code == 0, p.output()
        doc: dict[str, object] = json.loads(out)
        return doc
    finally:
        p.close()


def _supervise(spec: Path, maps: Path, env: dict[str, str], *lines: str) -> None:
    p = SimProcess("supervise", spec, maps, sock_dir=short_dir(), env=env)
    try:
        p.wait_status(lambda s: s["mapping"] is True, "mapping after boot")
        p.cmd("speed 0")
        p.run(*lines)
        assert p.terminate() == 0, p.output()
    finally:
        p.close()


def _cli(*args: str | Path, env: dict[str, str]) -> str:
    r = run_cli(*args, env=env)
    assert r.code == 0, f"{args}: {r.err}"
    return r.out


def simulated_day(tmp: Path) -> Day:
    """Run the day (about a minute) and return where it left the store."""
    maps = tmp / "maps"
    maps.mkdir()
    spec = write_spec(tmp, maps, stood_s=5.0, periodic_save_s=600.0)
    env = _idle_tools(tmp)
    store = store_of(maps)

    first = _mapper(spec, maps, env, laps=4)
    assert first["original"] is True and first["installed"] is True
    first_identity = store.identity()
    assert first_identity is not None

    # the owner makes a keepout mask from home and sets home, both stamped for the first map
    _cli("keepout", "make", maps / "room_live.yaml", "--from", "0.3", "0.3", env=env)
    (maps / "home_pose.json").write_text(json.dumps({"x": 0.3, "y": 0.3, "yaw": 0.0}) + "\n", encoding="utf-8")
    _cli("maps", "stamp", "--spec", spec, maps / "room_live_keepout.yaml", maps / "home_pose.json", env=env)

    # drives saved, then a save refused: wheels spinning on a stand the driver does not report
    _supervise(
        spec,
        maps,
        env,
        "enable",
        "drive 0.2 0 8",
        "drive 0 0.8 2",
        "disable",
        "wait 7",
        "enable",
        "drive 0.15 0.3 10",
        "disable",
        "wait 7",
        "stand on",
        "enable",
        "drive 0 0.8 60",
        "disable",
        "stand off",
        "wait 8",
    )
    refused = store.quarantined()
    assert refused, "the stand's phantom growth was refused"

    # a fresh mapping session, committed as a remap: a new identity
    second = _mapper(spec, maps, env, laps=3)
    assert second["original"] is False
    _cli("maps", "commit-remap", "--spec", spec, str(second["folder"]), env=env)
    remap_identity = store.identity()
    assert remap_identity is not None and remap_identity != first_identity

    _supervise(spec, maps, env, "enable", "drive 0.2 0.1 8", "disable", "wait 7")
    store.close()
    return Day(maps, spec, env, first_identity, remap_identity, refused[0].reason)
