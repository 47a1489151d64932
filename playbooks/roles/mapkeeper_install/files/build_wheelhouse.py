"""Build mapkeeper's offline wheelhouse on the controller: the wheel, and the dependency wheels per platform.

Called by the mapkeeper_install role, once per play, and only when the result is not there yet (the role
checks the sidecar files below before it starts this script, so an unchanged fleet never runs it):

- ``wheel``: ``WORK/wheels/mapkeeper-<version>-py3-none-any.whl`` built from SOURCE with a fixed
  SOURCE_DATE_EPOCH, so the same source gives the same bytes (an unchanged mapkeeper is never copied
  again), and ``WORK/wheels/<source hash>.json`` = ``{"wheel", "version", "sha256"}``. The source hash
  is the one render_fleet.py computed (pyproject.toml + mapkeeper/**).
- ``deps``: ``WORK/wheelhouse/<key>.tar``, binary wheels of mapkeeper's dependencies for one robot
  machine and Python (``pip download --platform ... --only-binary=:all:``), resolved against the versions
  the robot's distro already has (``--constraint``) and without those distributions themselves: the
  robot's venv uses them through --system-site-packages. The tar is deterministic (sorted names, zero
  times and owners); ``WORK/wheelhouse/<key>.json`` = ``{"tar", "sha256", "files"}``.

Prints the sidecar's JSON document.
"""

from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path
from typing import Any


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _write_json(path: Path, doc: dict[str, Any]) -> None:
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, sort_keys=True) + "\n", encoding="utf-8")
    tmp.rename(path)  # the role takes the sidecar's presence as "built": it appears complete or not at all


def build_wheel(source: Path, work: Path, source_hash: str, epoch: str) -> dict[str, Any]:
    """Build the mapkeeper wheel of ``source``; record it in ``<source hash>.json``."""
    out = work / "wheels"
    out.mkdir(parents=True, exist_ok=True)
    for old in [*out.glob("mapkeeper-*.whl"), *out.glob("*.json")]:
        old.unlink()
    build = work / "wheel-build"
    shutil.rmtree(build, ignore_errors=True)
    env = dict(os.environ, SOURCE_DATE_EPOCH=epoch)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir",
         str(build), str(source)],
        check=True,
        env=env,
        stdout=sys.stderr,
    )  # fmt: skip
    wheels = sorted(build.glob("mapkeeper-*.whl"))
    if len(wheels) != 1:
        raise SystemExit(f"expected one mapkeeper wheel in {build}, found {[w.name for w in wheels]}")
    wheel = out / wheels[0].name
    wheels[0].rename(wheel)
    shutil.rmtree(build, ignore_errors=True)
    doc = {"wheel": str(wheel), "version": wheel.name.split("-")[1], "sha256": _sha256(wheel)}
    _write_json(out / f"{source_hash}.json", doc)
    return doc


def build_deps(
    wheel: Path, work: Path, key: str, *, machine: str, python: str, manylinux: str, constraints: list[str],
    system: list[str],
) -> dict[str, Any]:  # fmt: skip
    """The deterministic tar of dependency wheels for one platform; recorded in ``<key>.json``."""
    house = work / "wheelhouse"
    house.mkdir(parents=True, exist_ok=True)
    tar_path = house / f"{key}.tar"
    download = house / f"{key}.download"
    shutil.rmtree(download, ignore_errors=True)
    download.mkdir(parents=True)
    cfile = house / f"{key}.constraints.txt"
    cfile.write_text("".join(c + "\n" for c in constraints), encoding="utf-8")
    abi = "cp" + python.replace(".", "")
    argv = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:"]
    argv += ["--platform", f"{manylinux}_{machine}", "--python-version", python, "--implementation", "cp"]
    argv += ["--abi", abi, "--constraint", str(cfile), "--dest", str(download), str(wheel)]
    subprocess.run(argv, check=True, stdout=sys.stderr)
    skip = {_norm(n) for n in [*system, "mapkeeper"]}
    keep = sorted(w for w in download.glob("*.whl") if _norm(w.name.split("-")[0]) not in skip)
    tmp = tar_path.with_suffix(".tmp")
    with tarfile.open(tmp, "w", format=tarfile.PAX_FORMAT) as tar:
        for w in keep:
            data = w.read_bytes()
            info = tarfile.TarInfo(w.name)
            info.size, info.mode, info.mtime = len(data), 0o644, 0
            tar.addfile(info, io.BytesIO(data))
    tmp.rename(tar_path)
    shutil.rmtree(download)
    doc = {"tar": str(tar_path), "sha256": _sha256(tar_path), "files": [w.name for w in keep]}
    _write_json(house / f"{key}.json", doc)
    return doc


def main() -> int:
    """Parse the role's arguments, build, print the sidecar's JSON."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    sub = p.add_subparsers(dest="what", required=True)
    w = sub.add_parser("wheel", help="build the mapkeeper wheel")
    w.add_argument("--source", type=Path, required=True)
    w.add_argument("--work", type=Path, required=True)
    w.add_argument("--source-hash", required=True)
    w.add_argument("--epoch", default="315532800")
    d = sub.add_parser("deps", help="download the dependency wheels of one platform")
    d.add_argument("--wheel", type=Path, required=True)
    d.add_argument("--work", type=Path, required=True)
    d.add_argument("--key", required=True)
    d.add_argument("--machine", required=True)
    d.add_argument("--python", required=True)
    d.add_argument("--manylinux", default="manylinux2014")
    d.add_argument("--constraint", action="append", default=[])
    d.add_argument("--system", action="append", default=[])
    a = p.parse_args()
    if a.what == "wheel":
        doc = build_wheel(a.source.resolve(), a.work, a.source_hash, a.epoch)
    else:
        doc = build_deps(
            a.wheel,
            a.work,
            a.key,
            machine=a.machine,
            python=a.python,
            manylinux=a.manylinux,
            constraints=a.constraint,
            system=a.system,
        )
    print(json.dumps(doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
