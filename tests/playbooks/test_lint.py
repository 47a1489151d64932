"""The playbooks pass ansible-lint's production profile, offline (every module by its FQCN)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from tests.helpers import REPO, need

PLAYBOOKS = REPO / "playbooks"


def _ansible_lint() -> Path:
    exe = Path(sys.executable).parent / "ansible-lint"
    need(exe.exists(), f"needs ansible-lint next to {sys.executable} (pip install -e .[dev])")
    return exe


def test_ansible_lint_production_profile_passes_offline() -> None:
    env = dict(os.environ, ANSIBLE_LINT_SKIP_SCHEMA_UPDATE="1", NO_COLOR="1", PYTHONWARNINGS="ignore")
    proc = subprocess.run(
        [str(_ansible_lint()), "--offline", "--profile", "production", "--nocolor"],
        cwd=PLAYBOOKS,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    assert "Profile 'production' was required, and it passed" in proc.stdout + proc.stderr


def test_every_role_has_typed_argument_specs() -> None:
    import yaml

    roles = sorted(p for p in (PLAYBOOKS / "roles").iterdir() if p.is_dir())
    assert {r.name for r in roles} >= {"mapkeeper", "mapkeeper_install", "mapkeeper_deploy", "mapkeeper_maps"}
    for role in roles:
        specs = yaml.safe_load((role / "meta" / "argument_specs.yml").read_text(encoding="utf-8"))
        for entry, spec in specs["argument_specs"].items():
            for name, option in (spec.get("options") or {}).items():
                assert "type" in option, f"{role.name}:{entry}: option {name} has no type"
                assert option.get("description"), f"{role.name}:{entry}: option {name} has no description"
