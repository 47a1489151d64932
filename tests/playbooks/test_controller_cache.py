"""Nothing is rebuilt on the controller while its inputs are unchanged (issue 16.2): render and the wheel.

render_fleet.py renders a robot again only when its spec's bytes or mapkeeper's source changed, removes
files no longer rendered, and reports a spec that does not load instead of failing the whole fleet.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

from mapkeeper.onrobot import RESOLVED
from tests.helpers import REPO

SEED = REPO / "specs" / "rosorin.yaml"
RENDER_FLEET = REPO / "playbooks" / "roles" / "mapkeeper" / "files" / "render_fleet.py"


def _render_fleet(robots: dict[str, Path], work: Path, source: Path = REPO) -> dict[str, Any]:
    proc = subprocess.run(
        [sys.executable, str(RENDER_FLEET), "--source", str(source), "--work", str(work)],
        input=json.dumps({k: str(v) for k, v in robots.items()}),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    doc: dict[str, Any] = json.loads(proc.stdout)
    return doc


def test_an_unchanged_fleet_is_not_rendered_again(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_bytes(SEED.read_bytes())
    b.write_bytes(SEED.read_bytes())
    work = tmp_path / "render"
    first = _render_fleet({"a": a, "b": b}, work)
    assert {r: v["rendered"] for r, v in first["robots"].items()} == {"a": True, "b": True}
    assert all(v["error"] is None for v in first["robots"].values())
    assert (work / "a" / RESOLVED).is_file()
    stamp = (work / "a" / RESOLVED).stat().st_mtime_ns

    again = _render_fleet({"a": a, "b": b}, work)
    assert {r: v["rendered"] for r, v in again["robots"].items()} == {"a": False, "b": False}
    assert again["source_hash"] == first["source_hash"]
    assert (work / "a" / RESOLVED).stat().st_mtime_ns == stamp
    assert again["robots"]["a"]["warnings"] == first["robots"]["a"]["warnings"]

    b.write_text(b.read_text(encoding="utf-8").replace("stood_s: 5.0", "stood_s: 7.5"), encoding="utf-8")
    (work / "b" / "launch" / "stale.launch.py").write_text("left over\n", encoding="utf-8")
    changed = _render_fleet({"a": a, "b": b}, work)
    assert changed["robots"]["b"]["error"] is None
    assert {r: v["rendered"] for r, v in changed["robots"].items()} == {"a": False, "b": True}
    assert '"stood_s": 7.5' in (work / "b" / RESOLVED).read_text(encoding="utf-8")
    assert not (work / "b" / "launch" / "stale.launch.py").exists(), "a file no longer rendered lingers"


def test_a_source_change_renders_every_robot_again(tmp_path: Path) -> None:
    source = tmp_path / "src"
    shutil.copytree(REPO / "mapkeeper", source / "mapkeeper", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(REPO / "pyproject.toml", source / "pyproject.toml")
    work = tmp_path / "render"
    first = _render_fleet({"a": SEED}, work, source)
    template = source / "mapkeeper" / "templates" / "config" / "slam.yaml.j2"
    template.write_text(template.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    again = _render_fleet({"a": SEED}, work, source)
    assert again["source_hash"] != first["source_hash"]
    assert again["robots"]["a"]["rendered"] is True


def test_a_bad_spec_is_reported_for_its_robot_only(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(SEED.read_text(encoding="utf-8").replace("value: 8.0", "value: 30.0"), encoding="utf-8")
    work = tmp_path / "render"
    doc = _render_fleet({"good": SEED, "bad": bad, "gone": tmp_path / "missing.yaml"}, work)
    assert doc["robots"]["good"]["error"] is None
    assert doc["robots"]["bad"]["error"].startswith(f"{bad}:")
    assert "slam.overrides.max_laser_range.value" in doc["robots"]["bad"]["error"]
    assert "cannot read the spec" in doc["robots"]["gone"]["error"]
    assert not (work / "bad").exists()
