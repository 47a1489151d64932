"""The simulated robot's life in sim time, and the control interface tests and playbooks drive it with.

In ``--sim`` mode the supervisor (or mapper) process runs the simulator itself: a scan every 0.1 s of
sim time (pose per scan), /map and the graph markers every map_update_interval (5 s), the driver state on
change and every second, and the node's presence on the ROS graph (its publisher GIDs, watched as the
rclpy backend watches them: :class:`.slamview.IncarnationWatch`). Sim time runs
at ``speed`` times wall time (1.0 = real time, 0 = as fast as the CPU allows): the supervisor's timers
(stood_s, periodic_save_s) run on sim time, systemd's watchdog on wall time, so a day of drives,
standstills and periodic saves fits into seconds.

Control: one text command per line, one JSON reply line per command, on a unix stream socket
(``--control PATH``) and/or from a scenario file (``--scenario FILE``, one command per line, ``#``
comments; each line starts when the previous one finished). Commands:

    ping | status                         reply at once (status: the supervisor's record + sim facts)
    enable | disable                      wheels (the driver's "enabled")
    plug | unplug                         the driver's plugged-in belief
    stand on|off                          on a stand: motion moves the odometry only (phantom motion)
    drive V W SECONDS                     cmd_vel V m/s, W rad/s for SECONDS of sim time (needs enable);
                                          the reply comes when the motion is over
    wait SECONDS                          reply after SECONDS of sim time
    speed FACTOR                          sim time per wall time (0 = flat out while a drive or wait
                                          is pending, real time otherwise)
    kidnap DX DY DYAW_DEG                 carry the robot (the truth moves, odometry does not)
    fit auto|VALUE                        force the fit score the node reports (auto = modelled)
    crash-serialize                       the next serialize_map dies half-way (truncated .posegraph)
    stall-serialize SECONDS               the next serialize_map stalls half-way for SECONDS (wall)
    stall-deserialize SECONDS             the next deserialize_map takes SECONDS (wall)
    kill-slam                             slam_toolbox dies (no scans, no services, gone from the graph)
    start-slam                            slam_toolbox starts again, a new process (launch's respawn)
    stop                                  shut the process down as SIGTERM would

A reply is ``{"ok": true, "cmd": "...", ...}`` or ``{"ok": false, "cmd": "...", "error": "..."}``.
``--sim-world FILE`` keeps the robot's true pose and plug state across restarts (a real robot stays
where it is when its supervisor is killed); without it the robot starts where its pose memory says.
Its optional ``cmd_vel_publishers`` (a list of node names) are other nodes publishing /cmd_vel (the
mapper's preflight refuses them).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import selectors
import socket
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from mapkeeper.components.backend import Pose
from mapkeeper.components.sim import SimRobot, SimSlamToolbox
from mapkeeper.components.slamview import IncarnationWatch, count_graph
from mapkeeper.components.supervisor import DriverState, Event, GraphMarkers, MapMessage, PoseEstimate, SlamPresence
from mapkeeper.errors import UsageError
from mapkeeper.fsutil import atomic_write_text

__all__ = ["SimDrive", "load_world", "parse_scenario"]

log = logging.getLogger(__name__)

SCAN_PERIOD_S = 0.1
DRIVER_PERIOD_S = 1.0

_ARGC = {
    "ping": 0,
    "status": 0,
    "enable": 0,
    "disable": 0,
    "plug": 0,
    "unplug": 0,
    "stand": 1,
    "drive": 3,
    "wait": 1,
    "speed": 1,
    "kidnap": 3,
    "fit": 1,
    "crash-serialize": 0,
    "stall-serialize": 1,
    "stall-deserialize": 1,
    "kill-slam": 0,
    "start-slam": 0,
    "stop": 0,
}


def _parse(line: str) -> tuple[str, list[str]]:
    words = line.split()
    if not words:
        raise ValueError("empty command")
    cmd, args = words[0].lower(), words[1:]
    if cmd not in _ARGC:
        raise ValueError(f"unknown command {cmd!r} (known: {', '.join(sorted(_ARGC))})")
    if len(args) != _ARGC[cmd]:
        raise ValueError(f"{cmd} takes {_ARGC[cmd]} argument(s), got {len(args)}")
    return cmd, args


def parse_scenario(path: Path) -> list[str]:
    """The command lines of a scenario file; UsageError naming the file and line for a bad one."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise UsageError(f"cannot read scenario: {exc.strerror}", path=path) from exc
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise UsageError(
            f"not a scenario: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})", path=path
        ) from None
    lines: list[str] = []
    for no, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        try:
            _parse(line)
        except ValueError as exc:
            raise UsageError(str(exc), path=path, line=no) from exc
        lines.append(line)
    return lines


def load_world(path: Path | None, default: Pose) -> SimRobot:
    """The robot as the world file left it, else standing at ``default`` (unplugged, wheels off)."""
    if path is not None and path.exists():
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
            x, y, yaw = (float(v) for v in data["truth"])
            others = data.get("cmd_vel_publishers", [])
            if not isinstance(others, list) or not all(isinstance(n, str) for n in others):
                raise TypeError("cmd_vel_publishers must be a list of node names")
            return SimRobot(
                truth=Pose(x, y, yaw), plugged=bool(data.get("plugged", False)), cmd_vel_publishers=tuple(others)
            )
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise UsageError(f"not a sim world file: {exc}", path=path) from exc
    return SimRobot(truth=default)


@dataclass
class _Client:
    sock: socket.socket | None
    buf: bytes = b""
    busy: bool = False
    lines: deque[str] = field(default_factory=deque)


@dataclass
class _Motion:
    v: float
    w: float
    until: float
    client: _Client


class SimDrive:
    """Steps the simulated robot and node; an event source for :class:`~mapkeeper.components.runner.Runner`."""

    def __init__(
        self,
        robot: SimRobot,
        node: SimSlamToolbox,
        *,
        start_t: float,
        speed: float = 1.0,
        control: Path | None = None,
        scenario: list[str] | None = None,
        world_file: Path | None = None,
    ) -> None:
        self.robot = robot
        self.node = node
        self.t = start_t
        self._t0 = start_t
        self.speed = speed
        self.on_stand = False
        self.stop_requested = False
        self.status_provider: Callable[[], dict[str, object]] = dict
        self.steps = 0
        self._world_file = world_file
        self._world_key: tuple[object, ...] = ()
        self._sel = selectors.DefaultSelector()
        self._listener: socket.socket | None = None
        self._control = control
        self._clients: list[_Client] = []
        self._motion: _Motion | None = None
        self._waits: list[tuple[float, _Client, str]] = []
        self._map_period = node.params.map_update_interval
        self._next_map = start_t + self._map_period
        self._watch = IncarnationWatch()
        self._watch.update(node.publisher_gids())
        self._next_driver = start_t
        self._driver_key: tuple[bool, bool] | None = None
        self._next_wall = time.monotonic()
        if control is not None:
            with contextlib.suppress(FileNotFoundError):
                control.unlink()
            s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                s.bind(str(control))
            except OSError as exc:
                s.close()
                raise UsageError(f"cannot create the control socket: {exc.strerror or exc}", path=control) from exc
            s.listen(8)
            s.setblocking(False)
            self._listener = s
            self._sel.register(s, selectors.EVENT_READ, None)
        if scenario:
            script = _Client(None)
            script.lines.extend(scenario)
            self._clients.append(script)

    # ------------------------------------------------------------------------------------- interface

    def clock(self) -> float:
        """Sim time (seconds; starts at the wall clock's epoch time so records look like the robot's)."""
        return self.t

    def close(self) -> None:
        """Close the control socket and write the world file."""
        self._persist(force=True)
        for c in self._clients:
            if c.sock is not None:
                with contextlib.suppress(OSError):
                    c.sock.close()
        if self._listener is not None:
            self._listener.close()
            if self._control is not None:
                with contextlib.suppress(FileNotFoundError):
                    self._control.unlink()
        self._sel.close()

    def poll(self, timeout_s: float) -> list[Event]:
        """Serve the control socket for up to ``timeout_s`` (wall); one sim step when it is due."""
        speed = self._effective_speed()
        now = time.monotonic()
        wait = max(0.0, min(timeout_s, self._next_wall - now)) if speed > 0 else 0.0
        if self._listener is not None:
            for key, _ in self._sel.select(wait):
                if key.data is None:
                    self._accept()
                else:
                    self._read(key.data)
        elif wait > 0:
            time.sleep(wait)
        self._run_lines()
        speed = self._effective_speed()
        if speed > 0 and time.monotonic() < self._next_wall:
            return []
        if speed > 0:
            self._next_wall = max(self._next_wall + SCAN_PERIOD_S / speed, time.monotonic() - 1.0)
        else:
            self._next_wall = time.monotonic()
        return self._step()

    def _effective_speed(self) -> float:
        """speed 0 runs flat out only while a drive or wait is pending, else real time (no runaway)."""
        if self.speed > 0:
            return self.speed
        return 0.0 if (self._motion is not None or self._waits) else 1.0

    # ------------------------------------------------------------------------------------------ steps

    def _step(self) -> list[Event]:
        self.steps += 1
        # from the step count, not summed: 0.1 s steps summed at epoch magnitude drift by 1e-7 s each, and
        # which step a period's boundary falls in would depend on the rounding
        self.t = self._t0 + self.steps * SCAN_PERIOD_S
        out: list[Event] = []
        m = self._motion
        if m is not None:
            if self.robot.enabled:
                self.robot.move(m.v, m.w, SCAN_PERIOD_S, on_stand=self.on_stand)
            if self.t >= m.until - 1e-9:
                self._motion = None
                self._reply(m.client, {"ok": True, "cmd": "drive"})
        change = self._watch.update(self.node.publisher_gids())
        if change is not None:
            out.append(SlamPresence(self.t, change, f"process {self.node.incarnation}"))
        r = self.node.process_scan()
        if r is not None:
            out.append(PoseEstimate(self.t, r[0], r[1]))
        if self.t >= self._next_map:
            self._next_map += self._map_period
            if not self.node.dead:
                out.append(MapMessage(self.t))
            markers = self.node.graph_markers()
            if markers is not None:
                n = count_graph(markers)
                out.append(GraphMarkers(self.t, n.nodes, n.localization, self.node.node_time()))
        key = (self.robot.enabled, self.robot.plugged)
        if key != self._driver_key or self.t >= self._next_driver:
            self._driver_key = key
            self._next_driver = self.t + DRIVER_PERIOD_S
            out.append(DriverState(self.t, self.robot.enabled, self.robot.plugged))
        if self._waits:
            due = [w for w in self._waits if self.t >= w[0] - 1e-9]
            for w in due:
                self._waits.remove(w)
                self._reply(w[1], {"ok": True, "cmd": w[2]})
        if self.steps % 10 == 0:
            self._persist()
        return out

    def _persist(self, *, force: bool = False) -> None:
        if self._world_file is None:
            return
        tr = self.robot.truth
        key = (round(tr.x, 3), round(tr.y, 3), round(tr.yaw, 3), self.robot.plugged)
        if key == self._world_key and not force:
            return
        self._world_key = key
        record: dict[str, object] = {"truth": [tr.x, tr.y, tr.yaw], "plugged": self.robot.plugged}
        if self.robot.cmd_vel_publishers:
            record["cmd_vel_publishers"] = list(self.robot.cmd_vel_publishers)
        try:
            atomic_write_text(self._world_file, json.dumps(record) + "\n", durable=False)
        except OSError as exc:
            log.warning("%s: sim world not written: %s", self._world_file, exc.strerror or exc)

    # ---------------------------------------------------------------------------------------- control

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            conn, _ = self._listener.accept()
        except BlockingIOError:
            return
        conn.setblocking(False)
        c = _Client(conn)
        self._clients.append(c)
        self._sel.register(conn, selectors.EVENT_READ, c)

    def _read(self, c: _Client) -> None:
        assert c.sock is not None
        try:
            chunk = c.sock.recv(4096)
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        if not chunk:
            self._drop(c)
            return
        c.buf += chunk
        while b"\n" in c.buf:
            line, c.buf = c.buf.split(b"\n", 1)
            text = line.decode("utf-8", "replace").strip()
            if text:
                c.lines.append(text)

    def _drop(self, c: _Client) -> None:
        if c.sock is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._sel.unregister(c.sock)
            c.sock.close()
            c.sock = None
        if c in self._clients:
            self._clients.remove(c)

    def _reply(self, c: _Client, record: dict[str, object]) -> None:
        c.busy = False
        if c.sock is None:
            if not record.get("ok", False):
                log.warning("scenario: %s", record.get("error"))
            return
        try:
            c.sock.setblocking(True)
            c.sock.sendall(json.dumps(record).encode() + b"\n")
            c.sock.setblocking(False)
        except OSError:
            self._drop(c)

    def _run_lines(self) -> None:
        for c in list(self._clients):
            while c.lines and not c.busy:
                self._command(c, c.lines.popleft())

    def _command(self, c: _Client, line: str) -> None:
        try:
            cmd, args = _parse(line)
            numeric = ("drive", "wait", "speed", "kidnap", "stall-serialize", "stall-deserialize")
            nums = [float(a) for a in args] if cmd in numeric else []
        except ValueError as exc:
            self._reply(c, {"ok": False, "cmd": line, "error": str(exc)})
            return
        r = self.robot
        if cmd == "status":
            self._reply(c, {"ok": True, "cmd": cmd, "status": self.status_provider(), "sim": self.facts()})
            return
        if cmd in ("enable", "disable"):
            r.enabled = cmd == "enable"
        elif cmd in ("plug", "unplug"):
            r.plugged = cmd == "plug"
        elif cmd == "stand":
            if args[0] not in ("on", "off"):
                self._reply(c, {"ok": False, "cmd": line, "error": "stand takes on or off"})
                return
            self.on_stand = args[0] == "on"
        elif cmd == "speed":
            if nums[0] < 0:
                self._reply(c, {"ok": False, "cmd": line, "error": "speed must be >= 0"})
                return
            self.speed = nums[0]
            self._next_wall = time.monotonic()
        elif cmd == "kidnap":
            r.kidnap(nums[0], nums[1], math.radians(nums[2]))
        elif cmd == "fit":
            if args[0] == "auto":
                self.node.fit_override = None
            else:
                try:
                    self.node.fit_override = float(args[0])
                except ValueError:
                    self._reply(c, {"ok": False, "cmd": line, "error": "fit takes auto or a number"})
                    return
        elif cmd == "crash-serialize":
            self.node.crash_next_serialize = True
        elif cmd == "stall-serialize":
            self.node.serialize_stall_s = max(0.0, nums[0])
        elif cmd == "stall-deserialize":
            self.node.deserialize_stall_s = max(0.0, nums[0])
        elif cmd == "kill-slam":
            self.node.kill()
        elif cmd == "start-slam":
            if not self.node.dead:
                self._reply(c, {"ok": False, "cmd": line, "error": "slam_toolbox is running: kill-slam first"})
                return
            self.node.start()
        elif cmd == "stop":
            self.stop_requested = True
        elif cmd == "drive":
            if not r.enabled:
                self._reply(c, {"ok": False, "cmd": line, "error": "wheels disabled: send enable first"})
                return
            if self._motion is not None:
                self._reply(c, {"ok": False, "cmd": line, "error": "already driving"})
                return
            c.busy = True
            self._motion = _Motion(nums[0], nums[1], self.t + nums[2], c)
            return
        elif cmd == "wait":
            c.busy = True
            self._waits.append((self.t + nums[0], c, "wait"))
            return
        self._reply(c, {"ok": True, "cmd": cmd})

    def facts(self) -> dict[str, object]:
        """What only the simulator knows (for tests): truth, node mode, graph."""
        n = self.node
        tr = self.robot.truth
        return {
            "t": round(self.t, 2),
            "truth": [round(tr.x, 3), round(tr.y, 3), round(math.degrees(tr.yaw), 1)],
            "node_mode": n.mode,
            "node_dead": n.dead,
            "node_process": n.incarnation,
            "nodes": len(n.nodes),
            "localization_vertices": len(n.localization_vertices),
            "phantom_nodes": sum(1 for x in n.nodes if x.phantom),
            "spoiled_nodes": sum(1 for x in n.nodes if x.spoiled),
            "ignored_initial_poses": n.ignored_initial_poses,
            "enabled": self.robot.enabled,
            "plugged": self.robot.plugged,
            "on_stand": self.on_stand,
            "speed": self.speed,
            "steps": self.steps,
        }
