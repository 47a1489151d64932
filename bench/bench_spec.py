"""Benchmark: `mapkeeper validate` and `mapkeeper render` on specs/rosorin.yaml as whole cold processes.

Each command runs as a fresh interpreter (what a user, a playbook or CI pays), interleaved with the
baseline `python -c "import pydantic, jinja2, yaml"` measured in the same run, and is reported as the
ratio of medians to that baseline. Targets: validate <= 1.6x, render <= 2.0x.

A fleet's CI validates every robot's spec in one process (`mapkeeper validate specs/*.yaml`): 100
specs (the seed's, each with its own robot and host name) in at most 3x the time of one spec's cold
validate, measured side by side in the same run.

Two clocks: the CPU time of the process (user + system, from wait4), which stays meaningful on a
machine shared with other jobs, and wall time. The verdict uses CPU time; wall time is printed
beside it. Run it on a quiet machine to trust the wall-time ratios too.

    python -m bench.bench_spec [--runs N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench._verdict import Verdict  # noqa: E402

TARGETS = {"validate": 1.6, "render": 2.0}
FLEET = 100
FLEET_TARGET = 3.0  # validate of FLEET specs against validate of one, both cold


def _fleet(folder: Path) -> list[str]:
    """FLEET copies of the seed spec, each a robot of its own (name, host)."""
    folder.mkdir()
    seed = (REPO / "specs" / "rosorin.yaml").read_text(encoding="utf-8")
    paths = []
    for i in range(FLEET):
        text = seed.replace("name: rosorin", f"name: robot{i:03d}").replace("host: rosorin-wifi", f"host: r{i:03d}")
        path = folder / f"robot{i:03d}.yaml"
        path.write_text(text, encoding="utf-8")
        paths.append(str(path))
    return paths


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, float]:
    """(cpu seconds, wall seconds) of one process."""
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - start
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed with exit code {proc.returncode}")
    return usage.ru_utime + usage.ru_stime, wall


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark; exit 1 when a target is missed."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", type=int, default=15, help="cold runs per command (default 15)")
    args = ap.parse_args(argv)
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        # Bytecode as an installed package has it (pip compiles on install), for every module of every
        # command alike: a private pycache, written by the warm-up run even where PYTHONDONTWRITEBYTECODE
        # is set. The same goes for mapkeeper's compiled-template cache.
        env = dict(
            os.environ,
            PYTHONPATH=str(REPO),
            PYTHONPYCACHEPREFIX=str(Path(tmp) / "pycache"),
            MAPKEEPER_CACHE_DIR=str(Path(tmp) / "cache"),
        )
        env.pop("PYTHONDONTWRITEBYTECODE", None)
        # What the installed `mapkeeper` console script runs (pip's entry-point wrapper), without an install.
        cli = [py, "-c", "import sys; from mapkeeper.cli import main; sys.exit(main())"]
        commands = {
            "baseline": [py, "-c", "import pydantic, jinja2, yaml"],
            "validate": [*cli, "validate", "specs/rosorin.yaml"],
            "render": [*cli, "render", "specs/rosorin.yaml", "--out", str(Path(tmp) / "out")],
            "fleet": [*cli, "validate", *_fleet(Path(tmp) / "fleet")],
        }
        for cmd in commands.values():  # warm-up: page cache, .pyc files, compiled templates
            _run(cmd, env)
        cpu: dict[str, list[float]] = {name: [] for name in commands}
        wall: dict[str, list[float]] = {name: [] for name in commands}
        for _ in range(args.runs):
            for name, cmd in commands.items():
                c, w = _run(cmd, env)
                cpu[name].append(c)
                wall[name].append(w)
    base_cpu = statistics.median(cpu["baseline"])
    base_wall = statistics.median(wall["baseline"])
    print(
        f"baseline  python -c 'import pydantic, jinja2, yaml': median cpu {base_cpu * 1000:.1f} ms, "
        f"wall {base_wall * 1000:.1f} ms ({args.runs} runs each, interleaved)"
    )
    verdict = Verdict("bench_spec")
    for name, target in TARGETS.items():
        c = statistics.median(cpu[name])
        w = statistics.median(wall[name])
        ratio = c / base_cpu
        print(
            f"{name:9} cpu {c * 1000:6.1f} ms = {ratio:.2f}x   wall {w * 1000:6.1f} ms = {w / base_wall:.2f}x   "
            f"(target <= {target}x) {verdict.at_most(name, ratio, target)}"
        )
    c = statistics.median(cpu["fleet"])
    w = statistics.median(wall["fleet"])
    one_cpu, one_wall = statistics.median(cpu["validate"]), statistics.median(wall["validate"])
    ratio = c / one_cpu
    print(
        f"validate of {FLEET} specs in one process: cpu {c * 1000:6.1f} ms = {ratio:.2f}x one spec's validate   "
        f"wall {w * 1000:6.1f} ms = {w / one_wall:.2f}x   (target <= {FLEET_TARGET}x) "
        f"{verdict.at_most(f'validate of {FLEET} specs', ratio, FLEET_TARGET)}"
    )
    return verdict.finish()


if __name__ == "__main__":
    raise SystemExit(main())
