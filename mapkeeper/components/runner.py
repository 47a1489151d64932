"""The supervisor's long-running loop: events from a source, decisions from the core, effects here.

One thread does everything in order: take the events the source has (the simulator's steps, or the ROS 2
callbacks' queue), feed them to :class:`~mapkeeper.components.supervisor.Supervisor`, execute its
actions against the slam backend, the map store and the pose memory, and feed the results back. A save
is therefore never interleaved with a mode switch, and SIGTERM (which only sets a flag) lets a save in
progress finish or abort through the store's transaction before the clean shutdown starts.

The watchdog is kicked from this loop on wall time, so a loop that hangs (a slam_toolbox call that never
returns) is restarted by systemd instead of sitting there with the map in an unknown state.
"""

from __future__ import annotations

import logging
import signal
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Protocol

from mapkeeper.components.backend import MatchType, SlamBackend
from mapkeeper.components.notify import Notifier
from mapkeeper.components.posememory import write_last_pose
from mapkeeper.components.supervisor import (
    Action,
    Boot,
    CheckGraph,
    Event,
    GraphResult,
    LoadGraph,
    Log,
    ModeResult,
    PublishStatus,
    Ready,
    RememberPose,
    Save,
    SaveResult,
    SetMode,
    Shutdown,
    Stopped,
    Supervisor,
    Tick,
)
from mapkeeper.errors import MapkeeperError, SlamError, StoreError
from mapkeeper.mapfolder import graph_files
from mapkeeper.store import GuardRefused, MapStore

__all__ = ["EventSource", "Runner"]

log = logging.getLogger("mapkeeper.supervisor")

TICK_S = 1.0
STOP_GRACE_S = 30.0
"""After SIGTERM, give the shutdown (a save in flight, the mode call) this long before leaving anyway."""


class EventSource(Protocol):
    """Where events come from: the simulator's drive, or the ROS 2 callbacks."""

    stop_requested: bool

    def clock(self) -> float:
        """The time the supervisor's timers run on (sim time, or the wall clock)."""
        ...

    def poll(self, timeout_s: float) -> list[Event]:
        """Events that arrived, waiting at most ``timeout_s`` wall seconds for the first."""
        ...

    def close(self) -> None:
        """Release sockets / nodes."""


class Runner:
    """Runs one supervisor until it stops; see the module docstring."""

    def __init__(
        self,
        *,
        core: Supervisor,
        backend: SlamBackend,
        source: EventSource,
        store: MapStore,
        pose_path: Path,
        notifier: Notifier,
        on_status: Callable[[dict[str, object]], None] | None = None,
    ) -> None:
        self.core = core
        self.backend = backend
        self.source = source
        self.store = store
        self.pose_path = pose_path
        self.identity = store.identity()
        self.notifier = notifier
        self.on_status = on_status
        self.stopped = False
        self.last_status: dict[str, object] = {}
        self.backend_calls = 0
        self.store_calls = 0
        self.pose_writes = 0
        self._stop = False

    # ------------------------------------------------------------------------------------- signals

    def install_signals(self) -> None:
        """SIGTERM / SIGINT ask for a clean stop (the handler only sets a flag)."""
        signal.signal(signal.SIGTERM, self._on_signal)
        signal.signal(signal.SIGINT, self._on_signal)

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self._stop = True

    def request_stop(self) -> None:
        """Ask for a clean stop from code (tests, the sim's ``stop`` command)."""
        self._stop = True

    # ---------------------------------------------------------------------------------------- loop

    def run(self, boot: Boot) -> int:
        """Feed ``boot`` and run until the core says Stopped; 0 on a clean stop."""
        src = self.source
        self.feed(boot)
        next_tick = src.clock() + TICK_S
        wd = self.notifier.watchdog_interval_s
        next_wd = time.monotonic()
        give_up: float | None = None
        while not self.stopped:
            if (self._stop or src.stop_requested) and give_up is None:
                self.notifier.stopping()
                give_up = time.monotonic() + STOP_GRACE_S
                self.feed(Shutdown(src.clock()))
                continue
            if give_up is not None and time.monotonic() > give_up:
                log.error("shutdown did not finish within %.0f s; leaving anyway", STOP_GRACE_S)
                break
            timeout = 0.5 if wd is None else max(0.0, min(0.5, next_wd - time.monotonic()))
            for ev in src.poll(timeout):
                self.feed(ev)
            now = src.clock()
            if now >= next_tick:
                next_tick = max(next_tick + TICK_S, now - TICK_S)
                self.feed(Tick(now))
            if wd is not None and time.monotonic() >= next_wd:
                self.notifier.watchdog()
                next_wd = time.monotonic() + wd
        return 0

    def feed(self, event: Event) -> None:
        """Handle one event and everything its actions cause, in order."""
        queue: deque[Event] = deque([event])
        while queue:
            for action in self.core.handle(queue.popleft()):
                result = self._execute(action)
                if result is not None:
                    queue.append(result)

    # ------------------------------------------------------------------------------------- actions

    def _execute(self, a: Action) -> Event | None:
        now = self.source.clock()
        if isinstance(a, Log):
            getattr(log, a.level)(a.message)
        elif isinstance(a, PublishStatus):
            self.last_status = a.record
            self.notifier.status(a.summary)
            self.backend.publish_status(a.record)
            if self.on_status is not None:
                self.on_status(a.record)
        elif isinstance(a, RememberPose):
            self.pose_writes += 1
            try:
                write_last_pose(self.pose_path, a.pose, fit=a.fit, t=a.now, identity=self.identity)
            except OSError as exc:
                log.warning("%s: pose not remembered: %s", self.pose_path, exc)
        elif isinstance(a, SetMode):
            self.backend_calls += 1
            try:
                self.backend.set_localization_mode(a.localization)
            except SlamError as exc:
                return ModeResult(now, a.localization, False, str(exc))
            return ModeResult(now, a.localization, True)
        elif isinstance(a, Ready):
            self.notifier.ready(self.core.state)
        elif isinstance(a, LoadGraph | CheckGraph):
            return self._graph(a, now)
        elif isinstance(a, Save):
            return self._save(a)
        elif isinstance(a, Stopped):
            self.stopped = True
        return None

    def _graph(self, a: LoadGraph | CheckGraph, now: float) -> GraphResult:
        self.backend_calls += 1
        try:
            if isinstance(a, LoadGraph):
                missing = [Path(f).name for f in graph_files(a.filename) if not Path(f).exists()]
                if missing:
                    where = Path(a.filename).parent
                    return GraphResult(now, False, error=f"no kept graph: {' and '.join(missing)} missing in {where}")
                # under the store lock: a restore swapping the pair between the node's two opens would
                # hand it a mixed pair
                self.store_calls += 1
                with self.store.lock("supervisor (load)", wait_s=10.0):
                    self.backend.deserialize_map(a.filename, MatchType.LOCALIZE_AT_POSE, a.pose)
            size = self.backend.graph_size()
        except (SlamError, StoreError) as exc:
            return GraphResult(self.source.clock(), False, error=str(exc))
        return GraphResult(self.source.clock(), True, nodes=size.nodes)

    def _save(self, a: Save) -> SaveResult:
        """serialize_map + save_map into the store's staging folder, then commit (verify + guards)."""
        self.store_calls += 1
        self.backend_calls += 1
        try:
            with self.store.lock("supervisor", wait_s=5.0), self.store.begin_save(a.why) as txn:
                rc = self.backend.serialize_map(str(txn.graph_base))
                if rc != 0:
                    raise SlamError(f"serialize_map answered {rc}")
                rc = self.backend.save_map(str(txn.image_base))
                if rc != 0:
                    raise SlamError(f"save_map answered {rc}" + (" (no map received yet)" if rc == 1 else ""))
                version = txn.commit(driven_m=a.driven_m, turned_rad=a.turned_rad)
        except GuardRefused as exc:
            return SaveResult(self.source.clock(), a.why, False, f"refused: {exc.message}")
        except MapkeeperError as exc:
            return SaveResult(self.source.clock(), a.why, False, f"failed: {exc.message}")
        size = version.graph_bytes(self.store.kept)
        return SaveResult(
            self.source.clock(), a.why, True, f"graph ok, image ok, version {version.stamp} ({size} bytes)"
        )
