"""The supervisor's long-running loop: events from a source, decisions from the core, effects here.

One thread does everything in order: take the events the source has (the simulator's steps, or the ROS 2
callbacks' queue), feed them to :class:`~mapkeeper.components.supervisor.Supervisor`, execute its
actions against the slam backend, the map store and the pose memory, and feed the results back. A save
is therefore never interleaved with a mode switch, and SIGTERM (which only sets a flag) lets a save in
progress finish or abort through the store's transaction before the clean shutdown starts.

The watchdog is kicked from this loop on wall time, so a loop that hangs (a slam_toolbox call that never
returns) is restarted by systemd instead of sitting there with the map in an unknown state. Every wait
that can be long is bounded and kicks it meanwhile (:meth:`Runner.keepalive`): the store lock is taken in
short attempts, the backends call the keepalive while a service call is outstanding (a 13.5 MB serialize
on a Jetson takes seconds), and the check of a load waits for its graph marker message as an event, not
in a blocking call. The kicks come every quarter of WatchdogSec (:attr:`.notify.Notifier.kick_period_s`),
so no path goes longer than half of it without one.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import signal
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from types import FrameType
from typing import Protocol

from mapkeeper.components.backend import MatchType, SlamBackend
from mapkeeper.components.notify import Notifier
from mapkeeper.components.posememory import write_last_pose
from mapkeeper.components.supervisor import (
    Action,
    Boot,
    Event,
    LoadGraph,
    LoadResult,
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
from mapkeeper.errors import MapkeeperError, SlamError, StoreError, StoreLocked
from mapkeeper.mapfolder import graph_files
from mapkeeper.store import GuardRefused, MapStore

__all__ = ["EventSource", "Runner"]

log = logging.getLogger("mapkeeper.supervisor")

TICK_S = 1.0
STOP_GRACE_S = 30.0
"""After SIGTERM, give the shutdown (a save in flight, the mode call) this long before leaving anyway."""
LOAD_LOCK_WAIT_S = 10.0
SAVE_LOCK_WAIT_S = 5.0
LOCK_STEP_S = 0.2
"""The store lock is tried this often while waiting for it (the watchdog is kicked in between)."""


def _os_error(exc: OSError) -> str:
    """An OSError in words (the supervisor reports it and carries on)."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "no space left on the device (disk full)"
    text = exc.strerror or str(exc)
    return f"{text} ({exc.filename})" if exc.filename else text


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
        self.kicks = 0
        self._pose_failing = False
        self._stop = False
        self._kick_s = notifier.kick_period_s
        self._next_kick = time.monotonic()
        if hasattr(backend, "keepalive"):
            backend.keepalive = self.keepalive

    # ------------------------------------------------------------------------------------ watchdog

    def keepalive(self) -> None:
        """WATCHDOG=1 when the kick period is over; cheap enough to call from any wait, as often as liked."""
        if self._kick_s is None:
            return
        now = time.monotonic()
        if now >= self._next_kick:
            self.notifier.watchdog()
            self.kicks += 1
            self._next_kick = now + self._kick_s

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
            self.keepalive()
            timeout = 0.5 if self._kick_s is None else max(0.0, min(0.5, self._next_kick - time.monotonic()))
            for ev in src.poll(timeout):
                self.feed(ev)
                self.keepalive()
            now = src.clock()
            if now >= next_tick:
                next_tick = max(next_tick + TICK_S, now - TICK_S)
                self.feed(Tick(now))
        return 0

    def feed(self, event: Event) -> None:
        """Handle one event and everything its actions cause, in order."""
        queue: deque[Event] = deque([event])
        while queue:
            for action in self.core.handle(queue.popleft()):
                result = self._execute(action)
                self.keepalive()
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
                if not self._pose_failing:  # once, not once a second while the disk stays full
                    log.warning("%s: pose not remembered (until it can be written again): %s", self.pose_path, exc)
                self._pose_failing = True
            else:
                if self._pose_failing:
                    log.info("%s: pose remembered again", self.pose_path)
                self._pose_failing = False
        elif isinstance(a, SetMode):
            self.backend_calls += 1
            try:
                self.backend.set_localization_mode(a.localization)
            except SlamError as exc:
                return ModeResult(now, a.localization, False, str(exc))
            return ModeResult(now, a.localization, True)
        elif isinstance(a, Ready):
            self.notifier.ready(self.core.state)
        elif isinstance(a, LoadGraph):
            return self._load(a)
        elif isinstance(a, Save):
            return self._save(a)
        elif isinstance(a, Stopped):
            self.stopped = True
        return None

    @contextlib.contextmanager
    def _store_lock(self, owner: str, wait_s: float) -> Iterator[None]:
        """The store lock, waited for in short attempts with the watchdog kicked in between."""
        deadline = time.monotonic() + wait_s
        with contextlib.ExitStack() as stack:
            while True:
                try:
                    stack.enter_context(self.store.lock(owner, wait_s=0.0))
                    break
                except StoreLocked as exc:
                    if time.monotonic() >= deadline:
                        raise StoreLocked(f"{exc.message} (waited {wait_s:g} s)", path=exc.path) from None
                self.keepalive()
                time.sleep(min(LOCK_STEP_S, max(0.0, deadline - time.monotonic())))
            yield

    def _load(self, a: LoadGraph) -> LoadResult:
        """deserialize_map under the store lock; the graph markers published after it tell what loaded."""
        self.backend_calls += 1
        missing = [Path(f).name for f in graph_files(a.filename) if not Path(f).exists()]
        if missing:
            where = Path(a.filename).parent
            return LoadResult(
                self.source.clock(),
                False,
                f"no kept graph: {' and '.join(missing)} missing in {where} (make the first map with "
                "`mapkeeper mapper`, or install one with `mapkeeper maps install-first`)",
            )
        try:
            damaged = self._kept_damage()
            if damaged:
                return LoadResult(self.source.clock(), False, damaged)
            # under the store lock: a restore swapping the pair between the node's two opens would
            # hand it a mixed pair
            self.store_calls += 1
            with self._store_lock("supervisor (load)", LOAD_LOCK_WAIT_S):
                self.backend.deserialize_map(a.filename, MatchType.LOCALIZE_AT_POSE, a.pose)
        except (SlamError, StoreError) as exc:
            return LoadResult(self.source.clock(), False, str(exc))
        except OSError as exc:
            return LoadResult(self.source.clock(), False, f"the map store: {_os_error(exc)}")
        return LoadResult(self.source.clock(), True)

    def _kept_damage(self) -> str:
        """Why the kept pair must not be loaded ("" when it is whole, repairing it from history first).

        slam_toolbox 2.6.10 must never be handed a damaged graph: when serialization::read fails
        (serialization.hpp:73, e.g. a truncated .posegraph) deserializePoseGraphCallback returns at
        slam_toolbox_common.cpp:809-812 and the half-read Mapper and Dataset of lines 806-807 are
        destroyed, which crashes the node with a segmentation fault more often than not (measured:
        tests/ros/test_sim_vs_real_start.py); respawned, it would crash again at every load. A kept pair
        that differs from its history version (a write-through, a dangling link, a lost ``current``) is
        first made whole from the store's own verified history, as every writer does.
        """
        if not self.store.kept_problems():
            return ""
        self.store_calls += 1
        for note in self.store.repair_kept("supervisor (repair before loading)"):
            log.warning("%s", note)
        left = self.store.kept_problems()
        if left:
            return "the kept map is not whole, not loaded: " + "; ".join(p.format() for p in left)
        log.warning("the kept map was not whole; made again from history before loading it")
        return ""

    def _save(self, a: Save) -> SaveResult:
        """serialize_map + save_map into the store's staging folder, then commit (verify + guards).

        Every failure is a SaveResult, never an exception out of the loop: a full disk (ENOSPC) or a
        store that cannot be locked leaves the kept map as it was, and is tried again later (transient);
        a guard's verdict on the graph itself is not.
        """
        self.store_calls += 1
        self.backend_calls += 1
        try:
            with self._store_lock("supervisor", SAVE_LOCK_WAIT_S), self.store.begin_save(a.why) as txn:
                rc = self.backend.serialize_map(str(txn.graph_base))
                if rc != 0:
                    raise SlamError(f"serialize_map answered {rc}")
                rc = self.backend.save_map(str(txn.image_base))
                if rc != 0:
                    raise SlamError(f"save_map answered {rc}" + (" (no map received yet)" if rc == 1 else ""))
                self.keepalive()
                version = txn.commit(driven_m=a.driven_m, turned_rad=a.turned_rad)
        except GuardRefused as exc:
            transient = exc.reason == "disk full"
            return SaveResult(self.source.clock(), a.why, False, f"refused: {exc.message}", transient)
        except MapkeeperError as exc:
            return SaveResult(self.source.clock(), a.why, False, f"failed: {exc.message}", True)
        except OSError as exc:
            return SaveResult(self.source.clock(), a.why, False, f"failed: {_os_error(exc)}", True)
        size = version.graph_bytes(self.store.kept)
        return SaveResult(
            self.source.clock(), a.why, True, f"graph ok, image ok, version {version.stamp} ({size} bytes)"
        )
