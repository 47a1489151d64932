"""Render every robot of a play on the controller, in one process, and only robots whose inputs changed.

Called once per play by the mapkeeper role (run_once). Reads ``{robot: spec path}`` as JSON on stdin and
writes each robot's files with mapkeeper's own render (the same ``render`` + ``write_tree`` as
``mapkeeper render``) into WORK/<robot>/, which then holds MANIFEST.json and spec.resolved.json. A
folder is rendered again only when its inputs changed: the spec file's bytes and the hash of mapkeeper's
source (templates included), recorded in WORK/<robot>/.mapkeeper-render.json. An unchanged fleet thus
costs one small process that hashes files and imports nothing of mapkeeper.

Prints one JSON document:
``{"source_hash": H, "robots": {robot: {"dir", "rendered", "spec_sha256", "warnings", "error"}}}``; a robot
whose spec does not load has ``error`` set (the message of ``mapkeeper validate``) and no folder change.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shutil
import sys
from pathlib import Path
from typing import Any

STAMP = ".mapkeeper-render.json"
RESOLVED = "spec.resolved.json"  # mapkeeper.onrobot.RESOLVED (this script must not import mapkeeper to check)
_FORMAT = "1"


def source_hash(source: Path) -> str:
    """Hash of what a render and the wheel are made of: pyproject.toml and every file under mapkeeper/."""
    h = hashlib.sha256()
    files = [source / "pyproject.toml", *sorted((source / "mapkeeper").rglob("*"))]
    for f in files:
        if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
            h.update(str(f.relative_to(source)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _stamp(folder: Path) -> dict[str, Any]:
    try:
        data = json.loads((folder / STAMP).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def render_one(spec: Path, folder: Path, source: str) -> dict[str, Any]:
    """Render ``spec`` into ``folder`` unless the folder already holds this spec's render by this source."""
    try:
        data = spec.read_bytes()
    except OSError as exc:
        return {"dir": str(folder), "rendered": False, "error": f"{spec}: cannot read the spec: {exc.strerror}"}
    digest = hashlib.sha256(data).hexdigest()
    key = hashlib.sha256(f"{_FORMAT}\0{source}\0".encode() + data).hexdigest()
    result: dict[str, Any] = {"dir": str(folder), "rendered": False, "spec_sha256": digest, "error": None}
    stamp = _stamp(folder)
    if stamp.get("key") == key and (folder / RESOLVED).is_file():
        return {**result, "warnings": stamp.get("warnings", [])}
    from mapkeeper.errors import MapkeeperError
    from mapkeeper.render import render, write_tree
    from mapkeeper.schema import load_spec

    try:
        loaded = load_spec(spec)
        files = render(loaded)
        tmp = folder.with_name(folder.name + ".tmp")
        shutil.rmtree(tmp, ignore_errors=True)
        write_tree(files, tmp)
    except MapkeeperError as exc:
        return {**result, "error": str(exc), "warnings": []}
    warnings = [w.format(loaded.path) for w in loaded.warnings]
    (tmp / STAMP).write_text(json.dumps({"key": key, "warnings": warnings}) + "\n", encoding="utf-8")
    shutil.rmtree(folder, ignore_errors=True)  # a file no longer rendered must not linger
    tmp.rename(folder)
    return {**result, "rendered": True, "warnings": warnings}


def main() -> int:
    """Read the robots from stdin, render what changed, print the JSON result."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--source", type=Path, required=True, help="the controller's mapkeeper checkout")
    p.add_argument("--work", type=Path, required=True, help="folder of the robots' render folders")
    a = p.parse_args()
    source = a.source.resolve()
    sys.path.insert(0, str(source))
    robots = json.load(sys.stdin)
    digest = source_hash(source)
    a.work.mkdir(parents=True, exist_ok=True)
    out = {name: render_one(Path(spec), a.work / name, digest) for name, spec in sorted(robots.items())}
    print(json.dumps({"source_hash": digest, "robots": out}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
