"""The one systemctl probe: active, inactive, no systemctl here, and a systemctl that hangs."""

from __future__ import annotations

from pathlib import Path

import pytest

from mapkeeper.components.units import navigation_probe, unit_active
from mapkeeper.errors import StoreError
from tests.helpers import build_file_tree


def tool(folder: Path, script: str) -> str:
    build_file_tree(folder, {"systemctl": "#!/bin/sh\n" + script + "\n"})
    (folder / "systemctl").chmod(0o755)
    return str(folder / "systemctl")


def test_unit_active_answers_and_names_the_unit(tmp_path: Path) -> None:
    exe = tool(tmp_path, 'test "$1 $2 $3" = "is-active --quiet rosorin-nav.service"')
    assert unit_active("rosorin-nav.service", systemctl=exe) is True
    assert unit_active("other.service", systemctl=exe) is False
    assert unit_active("x", systemctl=str(tmp_path / "absent")) is None


def test_a_hanging_systemctl_is_an_error_not_a_guess(tmp_path: Path) -> None:
    exe = tool(tmp_path, "sleep 5")
    with pytest.raises(StoreError, match=r"is-active rosorin-nav` did not answer within 0 s"):
        unit_active("rosorin-nav", systemctl=exe, timeout_s=0.2)


def test_navigation_probe_reads_mapkeeper_systemctl(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAPKEEPER_SYSTEMCTL", tool(tmp_path, "exit 0"))
    assert navigation_probe("rosorin-nav")() is True
    assert navigation_probe(None)() is False
    monkeypatch.setenv("MAPKEEPER_SYSTEMCTL", str(tmp_path / "absent"))
    assert navigation_probe("rosorin-nav")() is False, "no systemd here: no unit can run"
