"""Build mapkeeper's offline wheelhouse for one robot platform, on the controller.

Called by the mapkeeper_install role (once per play and platform). It writes, under WORK:

- ``wheels/mapkeeper-<version>-py3-none-any.whl``: built from SOURCE with a fixed SOURCE_DATE_EPOCH,
  so the same source gives the same bytes (an unchanged mapkeeper is never copied again). The build
  is skipped while the source's hash is unchanged.
- ``wheelhouse/<key>.tar``: binary wheels of mapkeeper's dependencies for the robot's machine and
  Python (``pip download --platform ... --only-binary=:all:``), resolved against the versions the
  robot's distro already has (``--constraint``) and without those distributions themselves: the
  robot's venv uses them through --system-site-packages. The tar is deterministic (sorted names,
  zero times and owners) and downloaded once per key.

Prints one JSON document: ``{"wheel": PATH, "version": V, "deps": PATH, "deps_files": [NAME, ...]}``.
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


def _source_hash(source: Path) -> str:
    h = hashlib.sha256()
    files = [source / "pyproject.toml", *sorted((source / "mapkeeper").rglob("*"))]
    for f in files:
        if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
            h.update(str(f.relative_to(source)).encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:16]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def build_wheel(source: Path, work: Path, epoch: str) -> Path:
    """The mapkeeper wheel of ``source`` (rebuilt only when the source changed)."""
    out = work / "wheels"
    out.mkdir(parents=True, exist_ok=True)
    stamp = out / f".source-{_source_hash(source)}"
    wheels = sorted(out.glob("mapkeeper-*.whl"))
    if stamp.exists() and len(wheels) == 1:
        return wheels[0]
    for old in [*wheels, *out.glob(".source-*")]:
        old.unlink()
    env = dict(os.environ, SOURCE_DATE_EPOCH=epoch)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--wheel-dir", str(out), str(source)],
        check=True,
        env=env,
        stdout=sys.stderr,
    )
    wheels = sorted(out.glob("mapkeeper-*.whl"))
    if len(wheels) != 1:
        raise SystemExit(f"expected one mapkeeper wheel in {out}, found {[w.name for w in wheels]}")
    stamp.touch()
    return wheels[0]


def build_deps(
    wheel: Path, work: Path, key: str, *, machine: str, python: str, manylinux: str, constraints: list[str],
    system: list[str],
) -> Path:  # fmt: skip
    """The deterministic tar of dependency wheels for one platform (downloaded once per key)."""
    house = work / "wheelhouse"
    tar_path = house / f"{key}.tar"
    if tar_path.exists():
        return tar_path
    download = house / f"{key}.download"
    shutil.rmtree(download, ignore_errors=True)
    download.mkdir(parents=True)
    cfile = house / f"{key}.constraints.txt"
    cfile.write_text("".join(c + "\n" for c in constraints), encoding="utf-8")
    abi = "cp" + python.replace(".", "")
    argv = [sys.executable, "-m", "pip", "download", "--quiet", "--only-binary=:all:"]
    argv += ["--platform", f"{manylinux}_{machine}", "--python-version", python, "--implementation", "cp"]
    argv += ["--abi", abi, "--constraint", str(cfile), "--dest", str(download), str(wheel)]
    subprocess.run(
        argv,
        check=True,
        stdout=sys.stderr,
    )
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
    return tar_path


def main() -> int:
    """Parse the role's arguments, build, print the JSON result."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--source", type=Path, required=True)
    p.add_argument("--work", type=Path, required=True)
    p.add_argument("--key", required=True)
    p.add_argument("--machine", required=True)
    p.add_argument("--python", required=True)
    p.add_argument("--manylinux", default="manylinux2014")
    p.add_argument("--constraint", action="append", default=[])
    p.add_argument("--system", action="append", default=[])
    p.add_argument("--epoch", default="315532800")
    a = p.parse_args()
    wheel = build_wheel(a.source.resolve(), a.work, a.epoch)
    deps = build_deps(
        wheel,
        a.work,
        a.key,
        machine=a.machine,
        python=a.python,
        manylinux=a.manylinux,
        constraints=a.constraint,
        system=a.system,
    )
    with tarfile.open(deps) as tar:
        names = sorted(tar.getnames())
    result = {"wheel": str(wheel), "version": wheel.name.split("-")[1], "deps": str(deps), "deps_files": names}
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
