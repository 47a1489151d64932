"""Per-task, per-robot timings of a play (``profile_tasks`` with the host kept), written as JSON.

ansible-core ships no ``profile_tasks`` (it lives in the ansible.posix collection, which the robots'
controllers need not have) and that one sums each task over all hosts. This one keeps every
(task, host) pair, so the table shows which robot waited on what:

    ANSIBLE_CALLBACKS_ENABLED=mapkeeper_profile MAPKEEPER_PROFILE=/tmp/profile.json ansible-playbook deploy.yml

The file holds ``{"wall_s": float, "tasks": [{"task", "role", "host", "action", "delegated", "status", "start_s",
"took_s"}, ...]}`` (``start_s`` from the play's start; ``delegated``: run on another host, e.g. the controller; a
skipped task is recorded with its status; a run_once task only for the host it ran on). bench/bench_deploy.py
reads it to print the profile table.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from ansible.plugins.callback import CallbackBase

DOCUMENTATION = """
name: mapkeeper_profile
type: aggregate
short_description: per-task, per-host timings written to the JSON file named by MAPKEEPER_PROFILE
description:
  - Records when each task started and finished on each host and writes them at the end of the run.
requirements:
  - enable in callbacks_enabled (ANSIBLE_CALLBACKS_ENABLED=mapkeeper_profile)
"""


class CallbackModule(CallbackBase):  # type: ignore[misc]
    """Record (task, host) start and end times; write them to $MAPKEEPER_PROFILE at the end."""

    CALLBACK_VERSION = 2.0
    CALLBACK_TYPE = "aggregate"
    CALLBACK_NAME = "mapkeeper_profile"
    CALLBACK_NEEDS_ENABLED = True

    def __init__(self) -> None:
        super().__init__()
        self._t0 = time.monotonic()
        self._started: dict[tuple[str, str], float] = {}
        self._rows: list[dict[str, Any]] = []

    def v2_runner_on_start(self, host: Any, task: Any) -> None:
        """A task began on a host."""
        self._started[(task._uuid, host.get_name())] = time.monotonic()

    def _done(self, result: Any, status: str) -> None:
        task, host = result._task, result._host.get_name()
        start = self._started.pop((task._uuid, host), None)
        now = time.monotonic()
        if start is None:  # e.g. a skipped task that never started
            start = now
        role = task._role.get_name() if getattr(task, "_role", None) else ""
        self._rows.append(
            {
                "task": task.get_name(),
                "role": role,
                "host": host,
                "action": task.action,
                "delegated": bool(result._result.get("_ansible_delegated_vars")),
                "status": status,
                "start_s": round(start - self._t0, 4),
                "took_s": round(now - start, 4),
            }
        )

    def v2_runner_on_ok(self, result: Any) -> None:
        """Record an ok/changed result."""
        self._done(result, "changed" if result._result.get("changed") else "ok")

    def v2_runner_on_failed(self, result: Any, ignore_errors: bool = False) -> None:
        """Record a failure."""
        self._done(result, "failed")

    def v2_runner_on_skipped(self, result: Any) -> None:
        """Record a skip."""
        self._done(result, "skipped")

    def v2_runner_on_unreachable(self, result: Any) -> None:
        """Record an unreachable host."""
        self._done(result, "unreachable")

    def v2_playbook_on_stats(self, stats: Any) -> None:
        """Write the rows once the play is over."""
        path = os.environ.get("MAPKEEPER_PROFILE")
        if not path:
            return
        doc = {"wall_s": round(time.monotonic() - self._t0, 4), "tasks": self._rows}
        with Path(path).open("w", encoding="utf-8") as f:
            json.dump(doc, f, indent=1)
            f.write("\n")
