"""Small helpers shared by the tests: file trees, the CLI as a process, ../shared data, CI rules."""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = Path(os.environ.get("MAPKEEPER_SHARED", REPO.parent / "shared"))
IN_CI = os.environ.get("CI", "").lower() in {"1", "true", "yes"}

__all__ = [
    "IN_CI",
    "REPO",
    "SHARED",
    "CliResult",
    "build_file_tree",
    "need",
    "need_root",
    "need_tool",
    "run_cli",
    "run_cli_into_closed_pipe",
    "shared_path",
]


def build_file_tree(root: Path, spec: Mapping[str, str | bytes]) -> Path:
    """Create files under ``root`` from ``{relative path: content}`` (copier's helper, tiny)."""
    for rel, content in spec.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
    return root


def shared_path(rel: str) -> Path:
    """A path under ../shared; the test skips with a reason when it is absent (fails in CI)."""
    p = SHARED / rel
    if not p.exists():
        if IN_CI:
            pytest.fail(f"{p} is missing: CI must run with ../shared beside the clone")
        pytest.skip(f"{p} is absent: these tests read shared data from ../shared")
    return p


def need(condition: bool, reason: str) -> None:
    """Skip when ``condition`` is false on a user's machine; fail instead when CI=true."""
    if condition:
        return
    if IN_CI:
        pytest.fail(f"CI must be able to run this test: {reason}")
    pytest.skip(reason)


def need_root() -> None:
    """Root (namespaces, nspawn, apt) or skip/fail per the CI rule."""
    need(os.geteuid() == 0, "needs root")


def need_tool(name: str) -> str:
    """The path of an executable, or skip/fail per the CI rule."""
    path = shutil.which(name)
    need(path is not None, f"needs {name} on PATH")
    assert path is not None
    return path


@dataclass
class CliResult:
    """Exit code and output of one `mapkeeper` process."""

    code: int
    out: str
    err: str


def run_cli(
    *args: str | os.PathLike[str],
    cwd: Path | None = None,
    env: Mapping[str, str] | None = None,
    timeout: float = 120,
) -> CliResult:
    """Run `python -m mapkeeper ARGS` as a real process with this checkout on PYTHONPATH."""
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = str(REPO) + os.pathsep + full_env.get("PYTHONPATH", "")
    full_env.pop("MAPKEEPER_SPEC", None)
    if env:
        full_env.update(env)
    proc = subprocess.run(
        [sys.executable, "-m", "mapkeeper", *map(str, args)],
        cwd=cwd or REPO,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )
    return CliResult(proc.returncode, proc.stdout, proc.stderr)


def run_cli_into_closed_pipe(
    *args: str | os.PathLike[str], cwd: Path | None = None, env: Mapping[str, str] | None = None
) -> CliResult:
    """`mapkeeper ARGS` with stdout a pipe whose reader is gone before it writes (``| head -1``, made certain)."""
    full_env = dict(os.environ)
    full_env["PYTHONPATH"] = str(REPO) + os.pathsep + full_env.get("PYTHONPATH", "")
    full_env.pop("MAPKEEPER_SPEC", None)
    full_env.update(env or {})
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        proc = subprocess.run(
            [sys.executable, "-m", "mapkeeper", *map(str, args)],
            cwd=cwd or REPO,
            env=full_env,
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
            check=False,
        )
    finally:
        os.close(write_end)
    return CliResult(proc.returncode, "", proc.stderr)


def run_cli_here(args: list[str]) -> tuple[int, str, str]:
    """``mapkeeper.cli.main(args)`` in this process: (exit code, stdout, stderr); argparse's exit included."""
    from mapkeeper.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(args)
        except SystemExit as exc:  # argparse's --help / --version
            code = int(exc.code or 0)
    return code, out.getvalue(), err.getvalue()
