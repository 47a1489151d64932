"""The README's quick start on a Debian 12 without python3-venv, as a newcomer meets it (issue 13.1, 13.2).

The tree is the robot lab's cached bookworm root (scripts/lab/robotlab.py builds it once with
debootstrap and restores it in about a second) with python3-venv purged, so /usr/bin/python3 has no
ensurepip: exactly the state in which `python3 -m venv` fails half-way and leaves a virtualenv without
pip. A copy of this checkout runs in it under systemd-nspawn (not booted, host network: apt and pip
download for real). The story, in order:

1. `python3 -m venv .venv` fails and leaves .venv/bin/python without pip (what the first run left);
2. a normal user's `dev.sh demo` says exactly which package to install, and stops;
3. root's `dev.sh demo` installs python3-venv, makes the broken venv again, shows one line per step
   and no warnings while setting up, then renders the example robot; a second run sets up nothing;
4. root's `dev.sh test` (the README's second command) installs the system packages and runs the
   linters, mypy and the CLI tests in that same venv.

Takes about 3-5 minutes (downloads); marked slow, and e2e by this folder.
"""

from __future__ import annotations

import configparser
import os
import re
import shutil
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapkeeper.render import render
from mapkeeper.schema import load_spec
from scripts.lab import robotlab
from tests.helpers import REPO, need_root, need_tool

pytestmark = pytest.mark.slow

MACHINE = f"mkquickstart-{os.getpid()}"  # not the lab's prefix: its teardown must never touch this
SRC = "/src/mapkeeper"
VENV_PACKAGES = ("python3-venv", "python3.11-venv", "python3-pip-whl", "python3-setuptools-whl")


def _host_ca_bundle() -> Path | None:
    """The CA bundle this machine's pip trusts ($PIP_CERT or /etc/pip.conf), when one is set.

    Behind a TLS-inspecting proxy PyPI is reachable only with it; it is bound read-only outside
    /etc and handed to pip alone, so the tree's own trust store stays the stock Debian one.
    """
    cert = os.environ.get("PIP_CERT")
    if not cert:
        conf = configparser.ConfigParser()
        conf.read(["/etc/pip.conf", "/etc/xdg/pip/pip.conf"])
        cert = conf.get("global", "cert", fallback=None)
    return Path(cert) if cert and Path(cert).is_file() else None


class Tree:
    """One bookworm root tree and commands run in it with systemd-nspawn."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.ca = _host_ca_bundle()

    def run(self, script: str, *, timeout: float = 900) -> subprocess.CompletedProcess[str]:
        argv = [
            "systemd-nspawn",
            "-D",
            str(self.root),
            "--register=no",
            "--keep-unit",
            "--as-pid2",
            "--quiet",
            "--console=pipe",
        ]
        argv += ["--resolv-conf=copy-host", f"--machine={MACHINE}", f"--chdir={SRC}"]
        if self.ca is not None:
            argv += [f"--bind-ro={self.ca}:/run/host-ca.crt", "--setenv=PIP_CERT=/run/host-ca.crt"]
        argv += ["--", "/bin/bash", "-c", script]
        try:
            return subprocess.run(argv, capture_output=True, text=True, timeout=timeout, check=False)
        finally:
            shutil.rmtree(robotlab.PROPAGATE / MACHINE, ignore_errors=True)


def _setup_lines(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("dev.sh: ")]


def _in_order(lines: list[str], fragments: list[str]) -> bool:
    """Each fragment in its own line, in this order (other lines may come between)."""
    it = iter(lines)
    return all(any(f in ln for ln in it) for f in fragments)


@pytest.fixture
def tree() -> Iterator[Tree]:
    """The lab's bookworm tree with python3-venv purged and a copy of this checkout in /src/mapkeeper.

    In /dev/shm like the lab's own tree: about 1 GB of small files once set up, written and removed
    several times faster than on the disk.
    """
    need_root()
    for tool in ("systemd-nspawn", "debootstrap", "zstd"):
        need_tool(tool)
    shm = Path("/dev/shm")
    work = Path(tempfile.mkdtemp(prefix="mapkeeper-quickstart-", dir=shm if shm.is_dir() else None))
    root, _ = robotlab.ensure_rootfs(work / "root")
    try:
        ignore = shutil.ignore_patterns(  # what .gitignore names: a clean clone has none of it
            ".git", ".venv*", "__pycache__", ".mypy_cache", ".ruff_cache", ".pytest_cache", "out", "build", "dist",
            "*.egg-info", ".cache",
        )  # fmt: skip
        shutil.copytree(REPO, root / SRC.lstrip("/"), ignore=ignore)
        t = Tree(root)
        purge = t.run(f"dpkg --purge {' '.join(VENV_PACKAGES)}")
        assert purge.returncode == 0, purge.stdout + purge.stderr
        yield t
    finally:
        shutil.rmtree(work, ignore_errors=True)


def test_the_quick_start_on_debian_12_without_python3_venv(tree: Tree) -> None:
    check = tree.run("dpkg-query -W -f='${Status}' python3-venv; /usr/bin/python3 -c 'import ensurepip'")
    assert check.returncode != 0 and "install ok installed" not in check.stdout, "python3-venv is purged"

    # 1. the half-made virtualenv the first attempt leaves
    failed = tree.run("/usr/bin/python3 -m venv .venv; test -x .venv/bin/python && ! .venv/bin/python -m pip -V")
    assert failed.returncode == 0, failed.stdout + failed.stderr
    assert "because ensurepip is not" in failed.stdout + failed.stderr

    # 2. a normal user: told exactly what to install; nothing else happens
    user = tree.run(
        "cp -a . /tmp/user-copy && chown -R nobody /tmp/user-copy && cd /tmp/user-copy && "
        "setpriv --reuid=nobody --regid=nogroup --clear-groups bash scripts/dev.sh demo"
    )
    assert user.returncode == 1, user.stdout + user.stderr
    assert "install it and run this again:  sudo apt-get install python3-venv" in user.stderr
    assert "No module named pip" not in user.stderr

    # 3. root: python3-venv installed, the venv made again, one line per step, no warnings
    t0 = time.monotonic()
    demo = tree.run("bash scripts/dev.sh demo")
    demo_s = time.monotonic() - t0
    assert demo.returncode == 0, demo.stdout + demo.stderr
    setup, ready, _ = demo.stderr.partition(f"{SRC}/.venv ready (")
    assert ready, demo.stderr
    steps = [
        f"{SRC}/.venv is broken",
        "has no ensurepip, so venv cannot install pip: installing python3-venv",
        f"creating {SRC}/.venv with python3",
        "upgrading pip",
        "installing mapkeeper (editable) with its [test] dependencies",
    ]
    assert _in_order(_setup_lines(setup), steps), setup
    # pip's own "WARNING: Retrying ..." is the network's, not the set-up's
    noise = [ln for ln in setup.splitlines()[:-1] if not ln.startswith("dev.sh: ") and "Retrying" not in ln]
    assert noise == [], "setting up prints only its own step lines (no setuptools or pip warnings)"
    rendered = len(render(load_spec(REPO / "specs" / "rosorin.yaml")))  # every generated file, whatever they are
    assert f"rendered {rendered} files for robot rosorin" in demo.stdout
    assert (tree.root / SRC.lstrip("/") / "out/rosorin/config/slam.yaml").is_file()

    again = tree.run("bash scripts/dev.sh demo")
    assert again.returncode == 0 and _setup_lines(again.stderr) == [], again.stderr

    # 4. the README's second command, as root, after the first
    t0 = time.monotonic()
    test = tree.run("bash scripts/dev.sh test -q -p no:cacheprovider tests/test_cli.py")
    test_s = time.monotonic() - t0
    assert test.returncode == 0, test.stdout[-3000:] + test.stderr[-3000:]
    assert _in_order(_setup_lines(test.stderr), ["installing system packages", "installing mapkeeper", "ready"])
    assert "Success: no issues found" in test.stdout
    assert re.search(r"\d+ passed", test.stdout)
    print(f"quick start on bookworm without python3-venv: demo {demo_s:.0f} s, test {test_s:.0f} s")
