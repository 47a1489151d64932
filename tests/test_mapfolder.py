"""mapkeeper.mapfolder owns the maps folder's names: the rules, their upstream source, and no one else spells them."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from mapkeeper.mapfolder import GRAPH_SUFFIXES, MapFolder, graph_files, keepout_mask_name
from tests.helpers import shared_path

REPO = Path(__file__).resolve().parent.parent
PACKAGE = REPO / "mapkeeper"
SERIALIZATION = "reference/slam_toolbox-2.6.10/source/include/slam_toolbox/serialization.hpp"
SPELLINGS = ("_keepout.yaml", ".posegraph", ".data", "posegraph")
"""String constants that would spell a naming rule again (whole constants, or their ending; prose with
spaces, such as a field description mentioning ``<kept>.posegraph``, is not a rule)."""


def test_graph_suffixes_are_the_ones_slam_toolbox_appends() -> None:
    text = shared_path(SERIALIZATION).read_text(encoding="utf-8")
    # serialization.hpp:44-45: mapper.SaveToFile(filename + ".posegraph"); dataset.SaveToFile(filename + ".data")
    for suffix in GRAPH_SUFFIXES:
        assert f'filename + std::string("{suffix}")' in text
    assert graph_files("/m/room") == ("/m/room.posegraph", "/m/room.data")


def test_keepout_rule_and_folder_names() -> None:
    assert keepout_mask_name("room_live.yaml") == keepout_mask_name("room_live") == "room_live_keepout.yaml"
    f = MapFolder(Path("/m"), original="room_20260928")
    assert f.keepout_mask == Path("/m/room_live_keepout.yaml")
    assert f.graph_names == ("room.posegraph", "room.data")
    assert f.original_graph_names == ("room_20260928.posegraph", "room_20260928.data")
    assert f.live_names == ("room_live.yaml", "room_live.pgm", "room_live.png")
    assert f.kept_base == Path("/m/room") and f.last_pose_path == Path("/m/last_pose.json")
    assert f.current_link("room.data") == ".mapkeeper/current/room.data"
    assert MapFolder.identity_file(f.keepout_mask) == Path("/m/room_live_keepout.yaml.mapid")
    doc = f.to_json()
    assert doc["keepout_mask"] == "room_live_keepout.yaml" and doc["keepout_stem"] == "room_live_keepout"


def test_the_spec_render_and_the_store_agree_on_the_keepout_name(tmp_path: Path) -> None:
    from mapkeeper.render import context, render
    from mapkeeper.schema import load_spec
    from mapkeeper.store import MapStore

    text = (REPO / "specs/rosorin.yaml").read_text(encoding="utf-8").replace("live: room_live", "live: floor_live")
    spec = tmp_path / "robot.yaml"
    spec.write_text(text, encoding="utf-8")
    loaded = load_spec(spec)
    assert loaded.spec.maps.live == "floor_live", "the spec names the live image"
    folder = MapFolder.from_maps(loaded.spec.maps)
    ctx = context(loaded)
    assert ctx["paths"]["keepout_mask"] == f"{loaded.spec.maps.directory}/floor_live_keepout.yaml"
    assert ctx["names"] == folder.to_json()
    launch = render(loaded)["launch/nav.launch.py"]
    assert f"KEEPOUT_MASK = '{loaded.spec.maps.directory}/floor_live_keepout.yaml'" in launch
    store = MapStore.from_spec(loaded, navigation_active=lambda: False)
    assert store.keepout_mask == folder.keepout_mask


def test_the_names_module_imports_nothing_heavy() -> None:
    code = (
        "import sys, mapkeeper.mapfolder; "
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'numpy', 'pydantic', 'yaml', 'jinja2', 'PIL'}))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip() == "[]"


def _docstrings(tree: ast.AST) -> set[int]:
    ids: set[int] = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list):
            for stmt in body:
                if isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant):
                    ids.add(id(stmt.value))
    return ids


def spellings(root: Path = PACKAGE) -> list[str]:
    """``file:line: constant`` for every code string (docstrings aside) that spells a name rule."""
    found: list[str] = []
    for path in sorted(root.rglob("*.py")):
        if path.name == "mapfolder.py" and path.parent == root:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docs = _docstrings(tree)
        for node in ast.walk(tree):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docs:
                v = node.value
                if " " not in v and (v in SPELLINGS or v.endswith(SPELLINGS[:3])):
                    found.append(f"{path.relative_to(REPO)}:{node.lineno}: {v!r}")
    return found


def test_no_module_but_the_names_owner_spells_a_name_rule() -> None:
    # The simulator's slam_toolbox writes its pair by graph_files() too: it is the same upstream rule.
    assert spellings() == []
