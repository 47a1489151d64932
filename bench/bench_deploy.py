"""Deploy benchmark on the robot lab: first deploy and no-op deploy of 1, 5, 10 and 20 robots (issue 16).

    sudo /work/venv/bin/python -m bench.bench_deploy [--sizes 1,5,10,20] [--runs 3] [--profile DIR]

Root: it boots the lab (scripts/lab/robotlab.py). For each size N a fresh lab of N robots is booted (every
robot clean, with its own hand-written workspace package) and, with ``--forks N``:

- first deploy: deploy.yml to all N (the controller's render cache is emptied first, so every robot's
  spec is really rendered; the wheelhouse is warm, as on a controller that has deployed before);
- no-op: deploy.yml again (nothing to change), median of ``--runs``;
- baseline, measured in the same lab and interleaved with the no-op runs: a bare play with as many tasks
  as the no-op deploy ran per robot (its profile says how many), each ``ansible.builtin.command: /bin/true``
  with ``changed_when: false``, same robots, same ansible.cfg, same forks.

Targets: no-op deploy of 5 robots <= 1.5x its baseline; first deploy of 5 robots <= 2.0x that of 1 robot.
Prints the table, the machine's load (a ROS 2 compile beside it makes every figure noisy) and, with
``--profile DIR``, writes each run's per-task, per-robot profile (playbooks/callback_plugins/
mapkeeper_profile.py) to DIR and prints the 5-robot tables. Exit 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from scripts.lab import robotlab

REPO = Path(__file__).resolve().parent.parent
PLAYBOOKS = REPO / "playbooks"
RENDER_CACHE = REPO / ".cache" / "playbooks" / "render"
NOOP_TARGET = 1.5
FIRST_TARGET = 2.0


def _play(lab: robotlab.Lab, playbook: Path, forks: int, profile: Path | None) -> float:
    env = dict(os.environ)
    env.update(
        ANSIBLE_CONFIG=str(PLAYBOOKS / "ansible.cfg"),
        ANSIBLE_SSH_CONTROL_PATH_DIR=lab.control_path_dir,
        PYTHONWARNINGS="ignore::DeprecationWarning",
    )
    if profile is not None:
        env.update(ANSIBLE_CALLBACKS_ENABLED="mapkeeper_profile", MAPKEEPER_PROFILE=str(profile))
    argv = [str(Path(sys.executable).parent / "ansible-playbook"), "-i", lab.inventory, str(playbook)]
    argv += ["--forks", str(forks)]
    t0 = time.monotonic()
    proc = subprocess.run(argv, cwd=PLAYBOOKS, env=env, capture_output=True, text=True, check=False)
    took = time.monotonic() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout[-5000:] + proc.stderr[-2000:])
        raise SystemExit(f"{playbook.name} on {len(lab.robots)} robots failed ({proc.returncode})")
    return took


def _tasks_per_robot(profile: Path) -> int:
    """How many tasks the play ran (or skipped) on each robot: the baseline gets as many."""
    rows = json.loads(profile.read_text(encoding="utf-8"))["tasks"]
    per: dict[str, int] = defaultdict(int)
    for row in rows:
        per[row["host"]] += 1
    return max(per.values())


def _baseline_play(folder: Path, tasks: int) -> Path:
    play = [
        {
            "name": "Baseline: as many trivial module calls as the deploy has tasks",
            "hosts": "fleet",
            "gather_facts": False,
            "tasks": [
                {"name": f"Trivial task {i + 1}", "ansible.builtin.command": "/bin/true", "changed_when": False}
                for i in range(tasks)
            ],
        }
    ]
    path = folder / "baseline.yml"
    path.write_text(json.dumps(play, indent=1) + "\n", encoding="utf-8")
    return path


def profile_table(profile: Path) -> str:
    """Per-task seconds for each robot (a task's time on a robot: from its start there to its result)."""
    doc = json.loads(profile.read_text(encoding="utf-8"))
    hosts = sorted({r["host"] for r in doc["tasks"]}, key=lambda h: (len(h), h))
    order: list[str] = []
    took: dict[str, dict[str, float]] = defaultdict(dict)
    status: dict[str, set[str]] = defaultdict(set)
    for r in doc["tasks"]:
        if r["task"] not in order:
            order.append(r["task"])
        took[r["task"]][r["host"]] = took[r["task"]].get(r["host"], 0.0) + r["took_s"]
        status[r["task"]].add(r["status"])
    lines = [f"| task | {' | '.join(hosts)} | status |", "|---|" + "---:|" * len(hosts) + "---|"]
    for t in order:
        cells = " | ".join(f"{took[t].get(h, 0.0):.2f}" for h in hosts)
        lines.append(f"| {t} | {cells} | {'/'.join(sorted(status[t]))} |")
    total = " | ".join(f"{sum(took[t].get(h, 0.0) for t in order):.2f}" for h in hosts)
    lines.append(f"| **sum of task times** | {total} | wall {doc['wall_s']:.1f} s |")
    return "\n".join(lines)


def _load() -> str:
    one, five, _ = os.getloadavg()
    colcon = subprocess.run(["pgrep", "-f", "colcon"], capture_output=True, text=True, check=False).stdout.split()
    return f"load {one:.1f}/{five:.1f} (1/5 min), {os.cpu_count()} cores, colcon {'running' if colcon else 'idle'}"


def measure(size: int, runs: int, work: Path, profile_dir: Path | None) -> dict[str, Any]:
    """Boot ``size`` fresh robots; time the first deploy, then no-op and baseline runs interleaved."""
    deploy = PLAYBOOKS / "deploy.yml"
    with robotlab.running(size, wait_s=3600.0) as lab:
        shutil.rmtree(RENDER_CACHE, ignore_errors=True)
        prof = (profile_dir or work) / f"first-{size}.json"
        first = _play(lab, deploy, size, prof)
        noops, bases = [], []
        baseline: Path | None = None
        tasks = 0
        for i in range(runs):
            prof = (profile_dir or work) / f"noop-{size}-{i + 1}.json"
            noops.append(_play(lab, deploy, size, prof))
            if baseline is None:
                tasks = _tasks_per_robot(prof)
                baseline = _baseline_play(work, tasks)
            bases.append(_play(lab, baseline, size, None))
        boot_s = lab.boot_s
    return {
        "robots": size,
        "boot_s": boot_s,
        "first_s": first,
        "noop_s": statistics.median(noops),
        "baseline_s": statistics.median(bases),
        "tasks": tasks,
    }


def main(argv: list[str] | None = None) -> int:
    """Boot, measure each size, print the table and the verdict."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", default="1,5,10,20", help="robot counts, comma-separated (default 1,5,10,20)")
    ap.add_argument("--runs", type=int, default=3, help="no-op and baseline runs per size (median; default 3)")
    ap.add_argument("--profile", type=Path, default=None, help="keep every run's profile JSON in this folder")
    args = ap.parse_args(argv)
    sizes = sorted({int(s) for s in args.sizes.split(",")})
    if args.profile:
        args.profile.mkdir(parents=True, exist_ok=True)
    print(f"before: {_load()}")
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        with robotlab.running(1, wait_s=3600.0) as lab:  # warm the controller's wheelhouse; not timed
            _play(lab, PLAYBOOKS / "deploy.yml", 1, None)
        results = [measure(n, args.runs, work, args.profile) for n in sizes]
    print(f"after: {_load()}")
    by_size = {r["robots"]: r for r in results}
    print("| robots = forks | first deploy | no-op deploy | baseline (tasks) | no-op / baseline | first / first(1) |")
    print("|---:|---:|---:|---:|---:|---:|")
    one = by_size.get(1)
    for r in results:
        scale = f"{r['first_s'] / one['first_s']:.2f}x" if one else "-"
        print(
            f"| {r['robots']} | {r['first_s']:.1f} s | {r['noop_s']:.1f} s | {r['baseline_s']:.1f} s ({r['tasks']}) "
            f"| {r['noop_s'] / r['baseline_s']:.2f}x | {scale} |"
        )
    ok = True
    if 5 in by_size:
        noop_ratio = by_size[5]["noop_s"] / by_size[5]["baseline_s"]
        print(f"no-op deploy of 5 robots = {noop_ratio:.2f}x its baseline (target <= {NOOP_TARGET})")
        ok = ok and noop_ratio <= NOOP_TARGET
        if one:
            first_ratio = by_size[5]["first_s"] / one["first_s"]
            print(f"first deploy of 5 robots = {first_ratio:.2f}x one robot (target <= {FIRST_TARGET})")
            ok = ok and first_ratio <= FIRST_TARGET
        if args.profile:
            print("\nfirst deploy, 5 robots:\n" + profile_table(args.profile / "first-5.json"))
            print("\nno-op deploy, 5 robots:\n" + profile_table(args.profile / "noop-5-1.json"))
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
