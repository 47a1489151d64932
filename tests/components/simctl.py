"""Drive a `mapkeeper supervise --sim` child process through its control socket (tests and bench)."""

from __future__ import annotations

import atexit
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from tests.helpers import REPO


def short_dir() -> Path:
    """A short folder for unix sockets (sun_path is limited to 107 bytes), removed when the run ends."""
    path = Path(tempfile.mkdtemp(prefix="mk-", dir="/tmp"))
    atexit.register(shutil.rmtree, path, True)
    return path


class SimProcess:
    """One supervisor (or mapper) child process with the simulator, its control socket and its output."""

    def __init__(
        self,
        verb: str,
        spec: Path,
        maps_dir: Path,
        *,
        sock_dir: Path,
        world: Path | None = None,
        env: Mapping[str, str] | None = None,
        extra: tuple[str, ...] = (),
        speed: float = 1.0,
    ) -> None:
        self.control = sock_dir / "ctl.sock"
        self.log = (sock_dir / f"{verb}-{time.monotonic_ns()}.log").open("w+b")  # lives as long as the process
        full_env = dict(os.environ)
        full_env["PYTHONPATH"] = str(REPO) + os.pathsep + full_env.get("PYTHONPATH", "")
        for k in ("NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID", "JOURNAL_STREAM", "MAPKEEPER_SPEC"):
            full_env.pop(k, None)
        full_env.update(env or {})
        cmd = [sys.executable, "-m", "mapkeeper", verb, "--spec", str(spec), "--sim", "--maps-dir", str(maps_dir)]
        cmd += ["--control", str(self.control), "--sim-speed", str(speed), *extra]
        if world is not None:
            cmd += ["--sim-world", str(world)]
        self.proc = subprocess.Popen(cmd, cwd=REPO, env=full_env, stdout=subprocess.PIPE, stderr=self.log)
        self.wait_for(self.control.exists, what="control socket", timeout=60)

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read().decode("utf-8", "replace")

    def cmd(self, line: str, timeout: float = 120.0) -> dict[str, Any]:
        """Send one command; the reply comes when it is done (drive / wait run in sim time)."""
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(timeout)
            s.connect(str(self.control))
            s.sendall(line.encode() + b"\n")
            buf = b""
            while not buf.endswith(b"\n"):
                chunk = s.recv(65536)
                if not chunk:
                    raise RuntimeError(f"{line!r}: connection closed; output:\n{self.output()}")
                buf += chunk
        reply: dict[str, Any] = json.loads(buf)
        if not reply.get("ok"):
            raise RuntimeError(f"{line!r} failed: {reply}")
        return reply

    def send(self, line: str) -> socket.socket:
        """Send a command without waiting for its reply (close the returned socket when done)."""
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        s.connect(str(self.control))
        s.sendall(line.encode() + b"\n")
        return s

    def run(self, *lines: str) -> None:
        for line in lines:
            self.cmd(line)

    def status(self) -> dict[str, Any]:
        s: dict[str, Any] = self.cmd("status")["status"]
        return s

    def sim(self) -> dict[str, Any]:
        s: dict[str, Any] = self.cmd("status")["sim"]
        return s

    def wait_for(self, cond: Callable[[], bool], *, what: str, timeout: float = 60.0) -> None:
        """Poll until ``cond()``; generous timeouts, never a timing assertion."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"process exited ({self.proc.returncode}) waiting for {what}:\n{self.output()}")
            try:
                if cond():
                    return
            except (OSError, RuntimeError):
                pass
            time.sleep(0.05)
        raise TimeoutError(f"no {what} within {timeout} s:\n{self.output()}")

    def wait_status(self, pred: Callable[[dict[str, Any]], bool], what: str, timeout: float = 60.0) -> dict[str, Any]:
        last: dict[str, Any] = {}

        def check() -> bool:
            nonlocal last
            last = self.status()
            return pred(last)

        try:
            self.wait_for(check, what=what, timeout=timeout)
        except TimeoutError as exc:
            raise TimeoutError(f"{exc}\nlast status: {last}") from None
        return last

    def terminate(self, timeout: float = 60.0) -> int:
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout=timeout)

    def kill(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=30)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.kill()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        self.log.close()


class Datagrams:
    """Every sd_notify datagram on a bound unix datagram socket, with its arrival time, read by a thread."""

    def __init__(self, s: socket.socket) -> None:
        self.items: list[tuple[float, str]] = []
        self._s = s
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._s.recv(4096).decode()
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic()
            self.items.extend((now, line) for line in msg.split("\n"))

    def lines(self, prefix: str) -> list[tuple[float, str]]:
        """(arrival, line) of every line starting with ``prefix`` so far."""
        return [(t, line) for t, line in list(self.items) if line.startswith(prefix)]

    def kicks(self, since: float, until: float) -> list[float]:
        """Arrival times of WATCHDOG=1 between ``since`` and ``until`` (monotonic seconds)."""
        return [t for t, _ in self.lines("WATCHDOG=1") if since <= t <= until]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
