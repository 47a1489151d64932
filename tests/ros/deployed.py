"""The rendered robot put in place as a deploy puts it, for the real nodes (issue 11.1 and 11.5).

The rendered launch files and units name every file by its absolute on-robot path (render's ``paths``):
the package folder ``<workspace>/src/<package>`` for config/ and launch/, the maps folder for the kept
map and the keepout mask. So the spec's home, workspace and maps folder are moved into the test's
folder, the render is written, and each file the install plan of spec.resolved.json places in the
package (``kind: ros``) is copied to its ``dest`` exactly as the deploy's copy does; no ament index,
no colcon, no share folder is involved. The maps folder gets a kept map made by the store and the
example room's keepout mask stamped (or not) with its identity, so that nav.launch.py serves it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import yaml

from mapkeeper.onrobot import RESOLVED
from mapkeeper.render import render, write_tree
from mapkeeper.schema import load_spec
from tests.helpers import REPO
from tests.ros.robot import RenderedRobot
from tests.schema.patching import deep_merge
from tests.store.storekit import ORIGINAL, make_store, write_first_map

SPEC = REPO / "specs" / "rosorin.yaml"
EXAMPLE_ROOM = REPO / "maps" / "example_room.yaml"
EXAMPLE_MASK = REPO / "maps" / "example_room_keepout.yaml"


def deploy_robot(
    tmp: Path, patch: dict[str, Any] | None = None, *, mask: str | None = "stamped", kept: bool = True
) -> RenderedRobot:
    """specs/rosorin.yaml (+ ``patch``) rendered and installed under ``tmp`` as the deploy installs it.

    ``mask``: ``"stamped"`` puts the example room's keepout mask in place with the kept map's identity,
    ``"other map"`` with another map's identity, None puts none. ``kept=False``: an empty maps folder (a
    robot before its first map; no mask either).
    """
    tmp.mkdir(parents=True, exist_ok=True)
    home = tmp / "home"
    spec = yaml.safe_load(SPEC.read_text(encoding="utf-8"))
    moved = {
        "robot": {"home": str(home), "workspace": str(home / "ros2_ws")},
        "maps": {"directory": str(home / "maps")},
    }
    spec = deep_merge(deep_merge(spec, moved), patch or {})
    spec_path = tmp / "robot.yaml"
    spec_path.write_text(yaml.safe_dump(spec, sort_keys=False), encoding="utf-8")
    files = render(load_spec(spec_path))
    out = tmp / "render"
    write_tree(files, out)
    for entry in json.loads(files[RESOLVED])["install"]:
        if entry["kind"] == "ros":
            dest = Path(entry["dest"])
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(out / entry["rel"], dest)
    maps = Path(spec["maps"]["directory"])
    maps.mkdir(parents=True)
    if kept:
        _kept_map(maps, spec, mask)
    overlay = tmp / "overlay"  # nothing to find through AMENT_PREFIX_PATH: every path is absolute
    overlay.mkdir()
    return RenderedRobot(spec=spec, spec_path=spec_path, out=out, overlay=overlay, maps=maps)


def _kept_map(maps: Path, spec: dict[str, Any], mask: str | None) -> None:
    """A first map installed by the store, and the example mask as the live map's keepout mask."""
    write_first_map(maps)
    store = make_store(maps)
    assert store.install_first(ORIGINAL)
    if mask is None:
        return
    data = yaml.safe_load(EXAMPLE_MASK.read_text(encoding="utf-8"))
    shutil.copyfile(EXAMPLE_MASK.parent / str(data["image"]), maps / str(data["image"]))
    dest = maps / f"{spec['maps']['live']}_keepout.yaml"
    dest.write_text(EXAMPLE_MASK.read_text(encoding="utf-8"), encoding="utf-8")
    store.stamp_identity(dest, None if mask == "stamped" else "room_20200101@0123456789ab")


def launch_path(robot: RenderedRobot, rel: str) -> Path:
    """Where the deploy put a rendered launch file (the path the units run)."""
    entries = json.loads((robot.out / RESOLVED).read_text(encoding="utf-8"))["install"]
    [dest] = [e["dest"] for e in entries if e["rel"] == rel]
    return Path(dest)
