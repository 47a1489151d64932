"""mapkeeper_files: every differing file in one module call, each as ``copy`` would install it (issue 16, 10.2).

Run the way Ansible runs it on a robot (a process reading its arguments from a JSON file), on a folder
laid out here: the robot owner's file is kept as a backup and reported, a failed validation leaves the
installed file as it was, --check writes nothing but returns the diff, folders get their parents.
"""

from __future__ import annotations

import grp
import json
import os
import pwd
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.onrobot import GENERATED_MARK
from tests.helpers import REPO

MODULE = REPO / "playbooks" / "roles" / "mapkeeper" / "library" / "mapkeeper_files.py"
USER = pwd.getpwuid(os.getuid()).pw_name
GROUP = grp.getgrgid(os.getgid()).gr_name
OURS = f"# {GENERATED_MARK} 0.1.0 from the spec of robot r (sha256 abc).\nkey: 2\n"


def _run(tmp_path: Path, *, check: bool = False, diff: bool = False, **args: Any) -> dict[str, Any]:
    pytest.importorskip("ansible")
    argfile = tmp_path / "args.json"
    payload = {"_ansible_check_mode": check, "_ansible_diff": diff, **args}
    argfile.write_text(json.dumps({"ANSIBLE_MODULE_ARGS": payload}), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(MODULE), str(argfile)], capture_output=True, text=True, timeout=60, check=False
    )
    result: dict[str, Any] = json.loads(proc.stdout)
    return result


def _file(dest: Path, content: str = OURS, mode: str = "0644", **extra: Any) -> dict[str, Any]:
    return {"dest": str(dest), "content": content, "owner": USER, "group": GROUP, "mode": mode, **extra}


def test_the_owners_file_is_kept_as_a_backup_and_reported(tmp_path: Path) -> None:
    robot = tmp_path / "robot"
    robot.mkdir()
    own = robot / "nav.launch.py"
    own.write_text("# the robot's own launch file\n")
    ours_old = robot / "slam.yaml"
    ours_old.write_text(OURS.replace("2", "1"))
    same = robot / "same.sh"
    same.write_text(OURS)
    same.chmod(0o644)
    r = _run(
        tmp_path,
        files=[
            _file(own, backup=True),
            _file(ours_old, backup=True),
            _file(same, mode="0755"),
            _file(robot / "new.yaml", backup=True),
        ],
    )
    assert r["changed"] is True and not r.get("failed"), r
    by_name = {Path(f["dest"]).name: f for f in r["files"]}
    assert by_name["nav.launch.py"]["foreign"] is True
    assert Path(by_name["nav.launch.py"]["backup_file"]).read_text() == "# the robot's own launch file\n"
    assert Path(by_name["nav.launch.py"]["backup_file"]).name.startswith("nav.launch.py.")
    assert by_name["slam.yaml"]["foreign"] is False and "backup_file" in by_name["slam.yaml"]
    assert by_name["same.sh"]["changed"] is True and "backup_file" not in by_name["same.sh"]  # mode only
    assert (same.stat().st_mode & 0o777) == 0o755
    assert by_name["new.yaml"]["changed"] and "backup_file" not in by_name["new.yaml"]
    for f in (own, ours_old, robot / "new.yaml"):
        assert f.read_text() == OURS and (f.stat().st_mode & 0o777) == 0o644
    assert not list(robot.glob(".*mapkeeper-tmp")), "a temporary file was left behind"

    again = _run(tmp_path, files=[_file(own, backup=True), _file(same, mode="0755")])
    assert again["changed"] is False
    assert len(list(robot.glob("nav.launch.py.*~"))) == 1


def test_a_file_that_fails_validation_is_not_installed(tmp_path: Path) -> None:
    unit = tmp_path / "robot.service"
    unit.write_text(OURS)
    r = _run(tmp_path, files=[_file(unit, OURS + "broken\n", validate="/bin/sh -c 'grep -q broken $0 && exit 3' %s")])
    assert r.get("failed") and "validation failed (3)" in r["msg"]
    assert unit.read_text() == OURS
    assert sorted(p.name for p in tmp_path.iterdir()) == ["args.json", "robot.service"]
    ok = _run(tmp_path, files=[_file(unit, OURS + "fine\n", validate="/bin/grep -q fine %s")])
    assert ok["changed"] and unit.read_text() == OURS + "fine\n"


def test_check_mode_writes_nothing_and_returns_the_diff(tmp_path: Path) -> None:
    f = tmp_path / "slam.yaml"
    f.write_text(OURS.replace("key: 2", "key: 12"))
    before = f.read_text()
    r = _run(tmp_path, check=True, diff=True, files=[_file(f, backup=True)], dirs=[_dir(tmp_path / "a" / "b")])
    assert r["changed"] is True
    [d] = r["diff"]
    assert d["before_header"] == str(f) and d["before"] == before and d["after"] == OURS
    assert f.read_text() == before and not (tmp_path / "a").exists()
    assert not list(tmp_path.glob("slam.yaml.*~"))


def _dir(path: Path, mode: str = "0750") -> dict[str, str]:
    return {"path": str(path), "owner": USER, "group": GROUP, "mode": mode}


def test_folders_are_made_with_their_parents_and_fixed(tmp_path: Path) -> None:
    loose = tmp_path / "loose"
    loose.mkdir(mode=0o777)
    loose.chmod(0o777)
    r = _run(tmp_path, dirs=[_dir(tmp_path / "ws" / "src" / "pkg" / "config"), _dir(loose)])
    assert r["changed"] is True and [d["changed"] for d in r["dirs"]] == [True, True]
    for d in ("ws", "ws/src", "ws/src/pkg", "ws/src/pkg/config", "loose"):
        assert ((tmp_path / d).stat().st_mode & 0o777) == 0o750, d
    assert _run(tmp_path, dirs=[_dir(tmp_path / "ws" / "src" / "pkg" / "config")])["changed"] is False
