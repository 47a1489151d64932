"""Asking systemd whether a unit runs: the one ``systemctl is-active`` probe of mapkeeper.

The store refuses a restore, remap or import while navigation runs, and the mapper's preflight refuses
to start then; both ask here. The store gets the probe handed in (:meth:`MapStore.from_spec
<mapkeeper.store.MapStore.from_spec>`), so it never runs a process itself. ``$MAPKEEPER_SYSTEMCTL`` names
another program to ask (tests play a running or stopped unit with it).
"""

from __future__ import annotations

import os
import subprocess
from collections.abc import Callable

from mapkeeper.errors import StoreError

__all__ = ["TIMEOUT_S", "navigation_probe", "systemctl_exe", "unit_active"]

TIMEOUT_S = 15.0


def systemctl_exe() -> str:
    """The systemctl to ask: ``$MAPKEEPER_SYSTEMCTL`` or ``systemctl``."""
    return os.environ.get("MAPKEEPER_SYSTEMCTL", "systemctl")


def unit_active(unit: str, *, systemctl: str | None = None, timeout_s: float = TIMEOUT_S) -> bool | None:
    """``systemctl is-active --quiet <unit>``: True when active; None when there is no systemctl to ask.

    A systemctl that does not answer within ``timeout_s`` is a StoreError (the caller must not guess).
    """
    exe = systemctl or systemctl_exe()
    try:
        r = subprocess.run([exe, "is-active", "--quiet", unit], capture_output=True, timeout=timeout_s, check=False)
    except FileNotFoundError:
        return None
    except subprocess.TimeoutExpired:
        raise StoreError(f"`{exe} is-active {unit}` did not answer within {timeout_s:.0f} s") from None
    return r.returncode == 0


def navigation_probe(unit: str | None, *, systemctl: str | None = None) -> Callable[[], bool]:
    """The store's probe for ``services.navigation``: no unit, or no systemd here, means not running."""

    def active() -> bool:
        return bool(unit) and unit_active(str(unit), systemctl=systemctl) is True

    return active
