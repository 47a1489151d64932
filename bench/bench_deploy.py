"""Deploy benchmark on the robot lab: one robot, five robots with forks=5, and an idempotent rerun.

    sudo /work/venv/bin/python -m bench.bench_deploy      (root: it boots the lab)

Boots seven lab robots (scripts/lab/robotlab.py). robot1 is a warm-up deploy, so the controller's
wheelhouse cache is built before anything is timed. Then, in one run:

- baseline: deploy.yml to one fresh robot (robot2);
- fleet: deploy.yml to five fresh robots (robot3-7) with --forks 5; target <= 3.0x the baseline;
- rerun: deploy.yml again to the same five (nothing to change); target <= 0.7x the fleet's first run.

Prints the figures and ratios; exit 1 when a ratio misses its target.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from scripts.lab import robotlab

REPO = Path(__file__).resolve().parent.parent
PLAYBOOKS = REPO / "playbooks"
FLEET_TARGET = 3.0
RERUN_TARGET = 0.7


def _deploy(lab: robotlab.Lab, limit: str) -> float:
    env = dict(os.environ)
    env.update(
        ANSIBLE_CONFIG=str(PLAYBOOKS / "ansible.cfg"),
        ANSIBLE_SSH_CONTROL_PATH_DIR=lab.control_path_dir,
        PYTHONWARNINGS="ignore::DeprecationWarning",
    )
    argv = [str(Path(sys.executable).parent / "ansible-playbook"), "-i", lab.inventory, "deploy.yml"]
    argv += ["-l", limit, "--forks", "5"]
    t0 = time.monotonic()
    proc = subprocess.run(argv, cwd=PLAYBOOKS, env=env, capture_output=True, text=True, check=False)
    took = time.monotonic() - t0
    if proc.returncode != 0:
        sys.stderr.write(proc.stdout[-5000:] + proc.stderr[-2000:])
        raise SystemExit(f"deploy -l {limit} failed ({proc.returncode})")
    return took


def main() -> int:
    """Boot, measure, print, tear down."""
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    with robotlab.running(7) as lab:
        print(f"lab: 7 robots answered over SSH {lab.boot_s:.2f} s after the first nspawn started")
        warm = _deploy(lab, "robot1")
        one = _deploy(lab, "robot2")
        five = _deploy(lab, "robot3:robot4:robot5:robot6:robot7")
        rerun = _deploy(lab, "robot3:robot4:robot5:robot6:robot7")
    fleet_ratio, rerun_ratio = five / one, rerun / five
    print(f"warm-up deploy (controller cache cold): {warm:6.1f} s")
    print(f"deploy, 1 robot (baseline): {one:6.1f} s")
    print(f"deploy, 5 robots, forks=5: {five:6.1f} s = {fleet_ratio:.2f}x baseline (target <= {FLEET_TARGET})")
    print(f"idempotent rerun, 5 robots: {rerun:6.1f} s = {rerun_ratio:.2f}x first run (target <= {RERUN_TARGET})")
    ok = fleet_ratio <= FLEET_TARGET and rerun_ratio <= RERUN_TARGET
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
