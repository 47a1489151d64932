"""mapkeeper_probe: one module call tells the deploy which files differ, which are the robot owner's own,
which folders are missing, what is installed and what is held (issue 16.2, 10.2).

The module is run the way Ansible runs it on a robot, as a process reading its arguments from a JSON
file, against a folder laid out here.
"""

from __future__ import annotations

import grp
import hashlib
import json
import os
import pwd
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.onrobot import GENERATED_MARK
from tests.helpers import REPO

PROBE = REPO / "playbooks" / "roles" / "mapkeeper" / "library" / "mapkeeper_probe.py"
USER = pwd.getpwuid(os.getuid()).pw_name
GROUP = grp.getgrgid(os.getgid()).gr_name


def _probe(tmp_path: Path, **args: Any) -> dict[str, Any]:
    pytest.importorskip("ansible")
    argfile = tmp_path / "args.json"
    argfile.write_text(json.dumps({"ANSIBLE_MODULE_ARGS": {"_ansible_check_mode": True, **args}}), encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, str(PROBE), str(argfile)], capture_output=True, text=True, timeout=60, check=False
    )
    result: dict[str, Any] = json.loads(proc.stdout)
    assert proc.returncode == 0 and not result.get("failed"), proc.stdout + proc.stderr
    return result


def _want(path: Path, text: str, mode: str = "0644") -> dict[str, str]:
    return {
        "dest": str(path),
        "sha256": hashlib.sha256(text.encode()).hexdigest(),
        "owner": USER,
        "group": GROUP,
        "mode": mode,
    }


def test_files_are_compared_by_content_owner_and_mode_and_foreign_ones_are_named(tmp_path: Path) -> None:
    ours = f"# {GENERATED_MARK} 0.1.0 from the spec of robot r (sha256 abc).\nkey: 1\n"
    theirs = "# written by the robot's owner\nkey: 1\n"
    root = tmp_path / "robot"
    root.mkdir()
    (root / "same.yaml").write_text(ours)
    (root / "same.yaml").chmod(0o644)
    (root / "edited.yaml").write_text(ours.replace("1", "2"))
    (root / "mode.sh").write_text(ours)
    (root / "mode.sh").chmod(0o644)
    (root / "own.launch.py").write_text(theirs)
    (root / "adir").mkdir()
    shebang = "#!/bin/bash\n" + ours
    (root / "script.sh").write_text(shebang)
    (root / "script.sh").chmod(0o755)
    wants = [
        _want(root / "same.yaml", ours),
        _want(root / "edited.yaml", ours),
        _want(root / "mode.sh", ours, "0755"),
        _want(root / "own.launch.py", ours),
        _want(root / "adir", ours),
        _want(root / "absent.yaml", ours),
        _want(root / "script.sh", shebang, "0755"),
    ]
    r = _probe(tmp_path, files=wants)
    states = {Path(d).name: (s["state"], s["foreign"]) for d, s in r["files"].items()}
    assert states == {
        "same.yaml": ("same", False),
        "edited.yaml": ("content", False),  # hand-edited but still mapkeeper's: a plain backup: true copy
        "mode.sh": ("attrs", False),
        "own.launch.py": ("content", True),  # the robot owner's own file
        "adir": ("not_a_file", True),
        "absent.yaml": ("absent", False),
        "script.sh": ("same", False),  # the mark may follow a shebang
    }
    assert [Path(d).name for d in r["differ"]] == ["edited.yaml", "mode.sh", "own.launch.py", "adir", "absent.yaml"]
    assert sorted(Path(d).name for d in r["foreign"]) == ["adir", "own.launch.py"]
    assert r["changed"] is False


def test_folders_listings_reads_and_missing_paths(tmp_path: Path) -> None:
    ok = tmp_path / "ok"
    ok.mkdir()
    ok.chmod(0o755)
    loose = tmp_path / "loose"
    loose.mkdir()
    loose.chmod(0o777)
    (ok / "w.whl").write_bytes(b"wheel")
    (ok / "sub").mkdir()
    stamp = tmp_path / "stamp"
    stamp.write_text("abc key\n")
    r = _probe(
        tmp_path,
        dirs=[
            {"path": str(d), "owner": USER, "group": GROUP, "mode": "0755"}
            for d in (ok, loose, tmp_path / "missing", stamp)
        ],
        hash_dirs=[str(ok), str(tmp_path / "nothing")],
        list_dirs=[str(ok)],
        read=[str(stamp), str(tmp_path / "nothing")],
        exists=[str(stamp), str(tmp_path / "nothing")],
        dists=["pyyaml", "no-such-distribution"],
    )
    assert r["dirs_wrong"] == [str(loose), str(tmp_path / "missing"), str(stamp)]
    assert r["hashes"] == {str(ok): {"w.whl": hashlib.sha256(b"wheel").hexdigest()}, str(tmp_path / "nothing"): None}
    assert r["listing"] == {str(ok): ["sub", "w.whl"]}
    assert r["read"] == {str(stamp): "abc key\n", str(tmp_path / "nothing"): None}
    assert r["missing"] == [str(tmp_path / "nothing")]
    assert set(r["platform"]["system"]) == {"pyyaml"}
    assert r["platform"]["python"] == "{}.{}".format(*sys.version_info[:2])


def test_held_packages_are_read_from_dpkg(tmp_path: Path) -> None:
    if shutil.which("dpkg") is None:
        pytest.skip("needs dpkg (Debian/Ubuntu)")
    r = _probe(tmp_path, held=True)
    out = subprocess.run(["dpkg", "--get-selections"], capture_output=True, text=True, check=True).stdout
    assert r["held"] == sorted(line.split()[0] for line in out.splitlines() if line.split()[-1:] == ["hold"])
