"""Local plays for the roles' controller side: ``ansible-playbook`` against this machine (no robot, no root).

A test writes a small play that includes a role, runs it with ``ansible_connection=local`` and reads what
the role set from a JSON file the play writes. The roles' controller-side steps (render, the resolved spec,
the plan of files) are thereby tested without the robot lab.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from tests.helpers import REPO, need

PLAYBOOKS = REPO / "playbooks"


@dataclass
class LocalPlay:
    """One finished local play: exit code, output, and the facts the play dumped."""

    rc: int
    out: str
    facts: dict[str, Any]


def ansible_playbook() -> Path:
    """The ansible-playbook next to this Python (a dev install), or skip."""
    exe = Path(sys.executable).parent / "ansible-playbook"
    need(exe.exists(), f"needs ansible-core next to {sys.executable} (pip install -e .[dev])")
    return exe


@pytest.fixture
def local_play(tmp_path: Path) -> Any:
    """``run(tasks, specs={host: spec path}, dump=[fact names])`` -> LocalPlay (hosts run locally)."""

    def run(
        tasks: list[dict[str, Any]], specs: dict[str, Path], dump: list[str], *, roles: list[str] | None = None
    ) -> LocalPlay:
        exe = ansible_playbook()
        out_dir = tmp_path / "facts"
        out_dir.mkdir(exist_ok=True)
        hosts = {
            h: {"ansible_connection": "local", "ansible_python_interpreter": sys.executable, "mapkeeper_spec": str(s)}
            for h, s in specs.items()
        }
        inventory = tmp_path / "inventory.yml"
        inventory.write_text(json.dumps({"all": {"children": {"fleet": {"hosts": hosts}}}}), encoding="utf-8")
        dump_task = {
            "name": "Dump the facts under test",
            "ansible.builtin.copy": {
                "content": "{{ {" + ", ".join(f"'{d}': {d}" for d in dump) + "} | to_json }}",
                "dest": f"{out_dir}/{{{{ inventory_hostname }}}}.json",
                "mode": "0644",
            },
            "delegate_to": "localhost",
        }
        play = [
            {
                "name": "Local play under test",
                "hosts": "fleet",
                "gather_facts": False,
                "roles": roles or [],
                "tasks": [*tasks, dump_task],
            }
        ]
        playbook = PLAYBOOKS / f".test-play-{os.getpid()}-{tmp_path.name}.yml"  # beside the roles (roles_path)
        playbook.write_text(yaml.safe_dump(play, sort_keys=False), encoding="utf-8")
        env = dict(
            os.environ,
            ANSIBLE_CONFIG=str(PLAYBOOKS / "ansible.cfg"),
            ANSIBLE_NOCOLOR="1",
            ANSIBLE_LOCAL_TEMP=str(tmp_path / "ansible-tmp"),
            ANSIBLE_HOME=str(tmp_path / "ansible-home"),
            PYTHONWARNINGS="ignore::DeprecationWarning",
        )
        try:
            proc = subprocess.run(
                [str(exe), "-i", str(inventory), str(playbook), "-e", f"mapkeeper_work_dir={tmp_path / 'work'}"],
                cwd=PLAYBOOKS,
                env=env,
                capture_output=True,
                text=True,
                timeout=300,
                check=False,
            )
        finally:
            playbook.unlink(missing_ok=True)
        facts = {p.stem: json.loads(p.read_text(encoding="utf-8")) for p in out_dir.glob("*.json")}
        return LocalPlay(proc.returncode, proc.stdout + proc.stderr, facts)

    return run


@pytest.fixture(scope="session")
def seed_files() -> dict[str, str]:
    """Every file rendered for specs/rosorin.yaml (spec.resolved.json and MANIFEST.json included)."""
    from mapkeeper.render import render
    from mapkeeper.schema import load_spec

    return render(load_spec(REPO / "specs" / "rosorin.yaml"))
