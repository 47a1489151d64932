"""scripts/dev.sh's set-up on a throwaway copy of the checkout: broken virtualenvs are made again.

Debian's python3 without python3-venv leaves a virtualenv without pip behind when `python3 -m venv`
fails (issue 13.1); every later run then failed with "No module named pip" because dev.sh only
checked that .venv/bin/python existed. The whole first-run story on a real Debian 12 without
python3-venv is tests/e2e/test_quickstart.py; these run offline in seconds (pip has no index, so the
install step after the venv fails on purpose and the test looks at what happened before it).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import REPO

pytestmark = pytest.mark.slow


def _checkout(tmp: Path) -> Path:
    """The files dev.sh's set-up reads: pyproject.toml, README.md (the package's readme), the package."""
    dest = tmp / "repo"
    (dest / "scripts").mkdir(parents=True)
    shutil.copy2(REPO / "scripts" / "dev.sh", dest / "scripts" / "dev.sh")
    shutil.copy2(REPO / "pyproject.toml", dest / "pyproject.toml")
    shutil.copy2(REPO / "README.md", dest / "README.md")
    shutil.copytree(REPO / "mapkeeper", dest / "mapkeeper", ignore=shutil.ignore_patterns("__pycache__"))
    return dest


def _dev_sh(
    repo: Path, *args: str, offline: Path, python: Path | str = sys.executable
) -> subprocess.CompletedProcess[str]:
    """dev.sh with pip offline (no index, wheels only from ``offline``) and PYTHON=``python``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "MAPKEEPER_", "VIRTUAL_ENV"))}
    env.update({"PYTHON": str(python), "PIP_NO_INDEX": "1", "PIP_FIND_LINKS": str(offline)})
    env.update({"PIP_DISABLE_PIP_VERSION_CHECK": "1", "PIP_NO_CACHE_DIR": "1"})
    return subprocess.run(
        ["bash", str(repo / "scripts" / "dev.sh"), *args],
        cwd=repo,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )


def _has_pip(venv: Path) -> bool:
    probe = subprocess.run([venv / "bin" / "python", "-m", "pip", "--version"], capture_output=True, check=False)
    return probe.returncode == 0


def test_a_venv_without_pip_is_made_again(tmp_path: Path) -> None:
    """What a failed `python3 -m venv` on Debian leaves: bin/python and pyvenv.cfg, no pip."""
    repo = _checkout(tmp_path)
    venv = repo / ".venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", venv], check=True)
    assert not _has_pip(venv)
    empty = tmp_path / "no-wheels"
    empty.mkdir()

    r = _dev_sh(repo, "demo", offline=empty)

    assert "is broken" in r.stderr and "making it again" in r.stderr, r.stderr
    assert f"creating {venv} with" in r.stderr
    assert _has_pip(venv), "the rebuilt virtualenv has pip"
    # offline on purpose: the dependency install fails, so no stamp claims a finished set-up
    assert r.returncode != 0
    assert "installing mapkeeper (editable) with its [test] dependencies" in r.stderr
    assert not (venv / ".mapkeeper-stamp").exists()
    assert "No module named pip" not in r.stderr


def test_a_venv_whose_python_is_gone_is_made_again(tmp_path: Path) -> None:
    """A stamp from a finished set-up does not save a venv whose interpreter no longer runs."""
    repo = _checkout(tmp_path)
    venv = repo / ".venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", venv], check=True)
    (venv / "bin" / "python").unlink()
    (venv / "bin" / "python").symlink_to(tmp_path / "uninstalled-python")
    (venv / ".mapkeeper-stamp").write_text("0123456789abcdef dev\n", encoding="utf-8")
    empty = tmp_path / "no-wheels"
    empty.mkdir()

    r = _dev_sh(repo, "demo", offline=empty)

    assert "making it again" in r.stderr, r.stderr
    assert _has_pip(venv)


def test_a_folder_that_is_not_a_venv_is_left_alone(tmp_path: Path) -> None:
    repo = _checkout(tmp_path)
    venv = repo / ".venv"
    venv.mkdir()
    (venv / "notes.txt").write_text("mine\n", encoding="utf-8")

    r = _dev_sh(repo, "demo", offline=tmp_path)

    assert r.returncode == 1
    assert f"{venv} exists but is not a virtualenv" in r.stderr
    assert (venv / "notes.txt").read_text(encoding="utf-8") == "mine\n"


def test_a_python_older_than_3_10_is_named(tmp_path: Path) -> None:
    repo = _checkout(tmp_path)
    fake = tmp_path / "python3"  # answers dev.sh's version probes as a Python 3.8 would
    fake.write_text('#!/bin/sh\ncase "$2" in *print*) echo 3.8 ;; *) exit 1 ;; esac\n', encoding="utf-8")
    fake.chmod(0o755)

    r = _dev_sh(repo, "demo", offline=tmp_path, python=fake)

    assert r.returncode == 1
    assert f"{fake} is Python 3.8; mapkeeper needs Python >= 3.10" in r.stderr
    assert not (repo / ".venv").exists()
