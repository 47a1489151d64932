"""systemd integration in one small module: sd_notify (READY, WATCHDOG, STATUS) and journal logging.

Type=notify: READY=1 once the supervisor's first set_localization_mode succeeded, WATCHDOG=1 at least every
half of WATCHDOG_USEC (sent every quarter, :attr:`Notifier.kick_period_s`, so that a late loop turn
never makes a gap of more than half), STATUS=<state>. Under systemd-python (``from systemd import daemon``) the calls go
through libsystemd's sd_notify. Robots get systemd-python from the distro (python3-systemd), which a
virtualenv sees only when it was made with --system-site-packages; when the import fails we write the
same datagram to $NOTIFY_SOCKET ourselves (sd_notify's protocol is one AF_UNIX datagram of
``KEY=VALUE`` lines; an ``@`` prefix names an abstract socket), so a unit never times out at start just
because a venv cannot see the binding.

Logging: to the journal (systemd.journal.JournalHandler) when $JOURNAL_STREAM says stderr is already
connected to journald, else to stderr.
"""

from __future__ import annotations

import logging
import os
import socket
import sys
from typing import Any

__all__ = ["Notifier", "setup_logging"]

log = logging.getLogger(__name__)


def _socket_notify(message: str) -> bool:
    """sd_notify without libsystemd: one datagram to $NOTIFY_SOCKET; False when there is none."""
    addr = os.environ.get("NOTIFY_SOCKET", "")
    if not addr:
        return False
    target = "\0" + addr[1:] if addr.startswith("@") else addr
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.connect(target)
            s.sendall(message.encode("utf-8"))
    except OSError as exc:
        log.warning("sd_notify to %s failed: %s", addr, exc)
        return False
    return True


class Notifier:
    """Talks to the service manager; silent when the process was not started by systemd."""

    def __init__(self, *, use_systemd: bool | None = None) -> None:
        self._daemon: Any = None
        if use_systemd is not False:
            try:
                from systemd import daemon
            except ImportError:
                if use_systemd:
                    raise
            else:
                self._daemon = daemon
        self.backend = "systemd-python" if self._daemon is not None else "socket"
        usec = os.environ.get("WATCHDOG_USEC", "")
        pid = os.environ.get("WATCHDOG_PID", "")
        self.watchdog_interval_s: float | None = None
        """Half of WatchdogSec: no two kicks may be further apart than this (None: no watchdog)."""
        if usec.isdigit() and int(usec) > 0 and (not pid or pid == str(os.getpid())):
            self.watchdog_interval_s = int(usec) / 1e6 / 2.0
        self._status = ""

    @property
    def kick_period_s(self) -> float | None:
        """How often to send WATCHDOG=1: half of :attr:`watchdog_interval_s`, the slack for a slow loop turn."""
        return None if self.watchdog_interval_s is None else self.watchdog_interval_s / 2.0

    def _send(self, message: str) -> bool:
        if self._daemon is not None:
            return bool(self._daemon.notify(message))
        return _socket_notify(message)

    def ready(self, status: str = "") -> None:
        """READY=1 (with STATUS= when given)."""
        self._send("READY=1" + (f"\nSTATUS={status}" if status else ""))
        if status:
            self._status = status

    def status(self, status: str) -> None:
        """STATUS=<text>, only when it changed."""
        if status != self._status:
            self._status = status
            self._send(f"STATUS={status}")

    def watchdog(self) -> None:
        """WATCHDOG=1."""
        self._send("WATCHDOG=1")

    def stopping(self) -> None:
        """STOPPING=1."""
        self._send("STOPPING=1")


def setup_logging(level: int = logging.INFO, *, name: str = "mapkeeper") -> str:
    """Log to the journal when $JOURNAL_STREAM is set (and systemd-python is there), else to stderr.

    Returns "journal" or "stderr".
    """
    root = logging.getLogger()
    root.setLevel(level)
    for h in list(root.handlers):
        root.removeHandler(h)
    handler: logging.Handler | None = None
    target = "stderr"
    if os.environ.get("JOURNAL_STREAM"):
        try:
            from systemd.journal import JournalHandler
        except ImportError:
            pass
        else:
            handler = JournalHandler(SYSLOG_IDENTIFIER=name)
            target = "journal"
    if handler is None:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    return target
