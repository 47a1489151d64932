"""Action plugin of mapkeeper_files: reads each file's content on the controller, then runs the module once.

What copy's action plugin does for one file (read ``src`` on the controller, hand it to the module on the
robot), for all of them in one module call. A file is named by ``src`` (a controller path) or by ``rel``,
relative to the task's ``src_dir`` (the robot's render folder), or carries its ``content``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ansible.errors import AnsibleActionFail
from ansible.plugins.action import ActionBase


class ActionModule(ActionBase):  # type: ignore[misc]
    """Fill in every file's content from the controller; run mapkeeper_files on the host."""

    TRANSFERS_FILES = False

    def run(self, tmp: Any = None, task_vars: dict[str, Any] | None = None) -> dict[str, Any]:
        """Read the sources, execute the module, return its result."""
        result: dict[str, Any] = super().run(tmp, task_vars)
        args = dict(self._task.args)
        src_dir = args.pop("src_dir", None)
        files = []
        for entry in args.get("files") or []:
            f = dict(entry)
            src = f.pop("src", None)
            rel = f.pop("rel", None)
            if "content" not in f:
                if src is None and (rel is None or src_dir is None):
                    raise AnsibleActionFail(f"{f.get('dest')}: give content, src, or rel with src_dir")
                path = Path(src) if src is not None else Path(src_dir) / rel
                try:
                    f["content"] = path.read_text(encoding="utf-8")
                except (OSError, UnicodeDecodeError) as exc:
                    raise AnsibleActionFail(f"{path}: cannot read the file to install: {exc}") from None
            files.append(f)
        args["files"] = files
        result.update(self._execute_module(module_name="mapkeeper_files", module_args=args, task_vars=task_vars))
        return result
