"""Print what mapkeeper's wheelhouse must match on this robot: machine, Python, distro distributions.

Run with the robot's system python3 (the interpreter the venv is created from). Arguments are the
distribution names the robot's distro may already provide (numpy, PyYAML, ...); those found are
used from the system through --system-site-packages and pinned in the wheelhouse's constraints.
"""

import contextlib
import importlib.metadata
import json
import platform
import sys

found = {}
for name in sys.argv[1:]:
    with contextlib.suppress(importlib.metadata.PackageNotFoundError):
        found[name] = importlib.metadata.version(name)
print(
    json.dumps(
        {
            "machine": platform.machine(),
            "python": "{}.{}".format(*sys.version_info[:2]),
            "libc": "-".join(platform.libc_ver()),
            "system": found,
        }
    )
)
