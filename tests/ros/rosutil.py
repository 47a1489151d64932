"""Helpers of the real-ROS 2 stage: the environment, processes with their whole group, rclpy probes.

Nothing here imports rclpy at module level: the modules of tests/ros are collected by every pytest run
(the default stage deselects them with ``-m "not ros"``), and rclpy exists only under Debian's
/usr/bin/python3 with the prefix sourced (``bash scripts/dev.sh ros``, see tests/ros/README.md).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

PREFIX = Path(os.environ.get("MAPKEEPER_ROS_PREFIX", "/opt/ros/humble"))
# CycloneDDS on loopback (no multicast) finds peers by unicast over participant indices, 10 by default:
# a Nav2 launch has more participants (FIELD_NOTES "Building ROS 2 Humble here").
CYCLONEDDS_XML = (
    "<CycloneDDS><Domain><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<MaxAutoParticipantIndex>200</MaxAutoParticipantIndex></Discovery></Domain></CycloneDDS>"
)
# A domain's ports span 250 from 7400 + 250 * id; 200 participants use 2 ports each, so sessions take
# even ids only (no overlap with the next session's ports).
DOMAIN_IDS = range(2, 101, 2)
LOCK_DIR = Path(os.environ.get("MAPKEEPER_ROS_LOCKS", "/tmp"))


def unavailable_reason() -> str | None:
    """Why the real ROS 2 stage cannot run in this process, or None when it can."""
    if not (PREFIX / "setup.bash").is_file():
        return f"no ROS 2 prefix at {PREFIX} (build it: python3 scripts/ros/rosbuild.py ensure, as root)"
    if str(PREFIX) not in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        return f"{PREFIX}/setup.bash is not sourced (run the stage with: bash scripts/dev.sh ros)"
    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        return f"rclpy does not import under {sys.executable} ({exc}); use bash scripts/dev.sh ros"
    return None


@contextlib.contextmanager
def unique_domain() -> Iterator[int]:
    """A ROS_DOMAIN_ID no other test session on this machine holds (a flock per id)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    for domain in DOMAIN_IDS:
        f = (LOCK_DIR / f"mapkeeper-ros-domain-{domain}.lock").open("w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.close()
            continue
        try:
            yield domain
        finally:
            f.close()
        return
    raise RuntimeError(f"every ROS domain id of {list(DOMAIN_IDS)} is held by another test session")


def ros_environment(base: Mapping[str, str], tmp: Path, domain: int) -> dict[str, str]:
    """The environment of every ROS process of a session: logs in tmp, Cyclone, its own domain."""
    (tmp / "log").mkdir(parents=True, exist_ok=True)
    env = dict(base)
    env.update(
        ROS_LOG_DIR=str(tmp / "log"),
        ROS_HOME=str(tmp / "home"),
        RMW_IMPLEMENTATION="rmw_cyclonedds_cpp",
        ROS_DOMAIN_ID=str(domain),
        ROS_LOCALHOST_ONLY="1",
        CYCLONEDDS_URI=CYCLONEDDS_XML,
        RCUTILS_COLORIZED_OUTPUT="0",
        PYTHONUNBUFFERED="1",
    )
    return env


@dataclass
class RosProcess:
    """A process started in its own session (process group); :meth:`stop` tears the whole group down."""

    name: str
    popen: subprocess.Popen[bytes]
    log_path: Path
    _log: IO[bytes] = field(repr=False)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        """Everything the process (and its children) printed so far."""
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def _signal_group(self, sig: int) -> bool:
        try:
            os.killpg(self.popen.pid, sig)
        except ProcessLookupError:
            return False
        return True

    def _group_alive(self) -> bool:
        try:
            os.killpg(self.popen.pid, 0)
        except ProcessLookupError:
            return False
        return True

    def stop(self, grace_s: float = 10.0) -> int | None:
        """SIGINT to the group (ros2 launch shuts its nodes down), then SIGTERM, then SIGKILL.

        Returns the leader's exit code (None when it had to be killed).
        """
        code: int | None = None
        for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            if not self._signal_group(sig):
                break
            deadline = time.monotonic() + wait
            while time.monotonic() < deadline and self._group_alive():
                if self.popen.poll() is not None and code is None and sig != signal.SIGKILL:
                    code = self.popen.returncode
                time.sleep(0.05)
            if not self._group_alive():
                break
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.popen.wait(timeout=5)
        if code is None and self.popen.returncode is not None and self.popen.returncode >= 0:
            code = self.popen.returncode
        self._log.close()
        return code


@dataclass
class RosEnv:
    """The session's ROS environment: its variables, a scratch folder, the processes it started."""

    env: dict[str, str]
    tmp: Path
    domain: int
    processes: list[RosProcess] = field(default_factory=list)

    def start(
        self,
        argv: Sequence[str | os.PathLike[str]],
        name: str,
        *,
        cwd: Path | None = None,
        env: Mapping[str, str] | None = None,
    ) -> RosProcess:
        """Start argv with ROS sourced in a new process group, output to tmp/NAME-N.log."""
        log_path = self.tmp / f"{name}-{len(self.processes)}.log"
        log = log_path.open("wb")
        popen = subprocess.Popen(
            [str(a) for a in argv],
            cwd=cwd or self.tmp,
            env={**self.env, **(env or {})},
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        proc = RosProcess(name, popen, log_path, log)
        self.processes.append(proc)
        return proc

    def run(
        self, argv: Sequence[str | os.PathLike[str]], *, timeout: float = 60.0, env: Mapping[str, str] | None = None
    ) -> subprocess.CompletedProcess[str]:
        """Run argv to completion with ROS sourced (a CLI call such as ``ros2 param get``)."""
        return subprocess.run(
            [str(a) for a in argv],
            cwd=self.tmp,
            env={**self.env, **(env or {})},
            capture_output=True,
            text=True,
            timeout=timeout,
            check=False,
        )

    def stop_all(self) -> None:
        """Tear down every process group still running (the fixture's teardown)."""
        for proc in reversed(self.processes):
            if proc.alive() or proc._group_alive():
                proc.stop()
        self.processes.clear()


def wait_until(check: Callable[[], Any], timeout: float, what: str, *, period: float = 0.1) -> Any:
    """Poll check() until it returns something truthy; AssertionError naming ``what`` after timeout."""
    deadline = time.monotonic() + timeout
    while True:
        value = check()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(period)


class Probe:
    """One rclpy node of the test process, spun in a background thread, with bounded waits."""

    def __init__(self, name: str = "mapkeeper_test_probe") -> None:
        import rclpy
        from rclpy.executors import MultiThreadedExecutor

        self._rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        self.node: Any = rclpy.create_node(name)
        self._retired: list[Any] = []
        self._clients_lock = threading.Lock()
        self._stop = threading.Event()
        self._executor = MultiThreadedExecutor(num_threads=4)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name="probe-spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        """Spin until closed, surviving entities destroyed while the executor held them.

        rclpy humble's executor raises InvalidHandle from a wait or a take when a subscription or
        timer is destroyed from another thread meanwhile (executors.py _take_*: ``with x.handle``);
        the next spin_once rebuilds its wait set without it.
        """
        from rclpy.exceptions import InvalidHandle

        while not self._stop.is_set() and self._rclpy.ok():
            try:
                self._executor.spin_once(timeout_sec=0.1)
            except InvalidHandle:
                continue

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self._executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown()

    # ------------------------------------------------------------------------------------ graph

    def topics(self) -> dict[str, list[str]]:
        return dict(self.node.get_topic_names_and_types())

    def services(self) -> dict[str, list[str]]:
        return dict(self.node.get_service_names_and_types())

    def wait_topic(self, name: str, timeout: float = 30.0) -> list[str]:
        """The topic's types once some endpoint offers or wants it."""
        types: list[str] = wait_until(lambda: self.topics().get(name), timeout, f"topic {name}")
        return types

    def wait_publisher(self, name: str, timeout: float = 30.0) -> list[Any]:
        """The publishers' endpoint infos (QoS included) once the topic has one."""
        infos: list[Any] = wait_until(
            lambda: self.node.get_publishers_info_by_topic(name), timeout, f"a publisher on {name}"
        )
        return infos

    def graph_nodes(self) -> set[str]:
        """Full names (/ns/name) of the nodes in the graph."""
        return {ns.rstrip("/") + "/" + n for n, ns in self.node.get_node_names_and_namespaces()}

    def wait_node(self, name: str, timeout: float = 30.0) -> None:
        """Until a node of that full name (/ns/name) is in the graph."""
        wait_until(lambda: name in self.graph_nodes(), timeout, f"node {name}")

    def wait_gone(self, names: set[str], timeout: float = 30.0) -> None:
        """Until none of these nodes is in the graph (a stopped launch's nodes)."""
        wait_until(lambda: not (names & self.graph_nodes()), timeout, f"{sorted(names)} to leave the graph")

    # ---------------------------------------------------------------------------------- messages

    def subscribe(self, msg_type: Any, topic: str, qos: Any) -> Inbox:
        """Collect every message of a topic from now on (the inbox keeps arrival times)."""
        inbox = Inbox()
        sub = self.node.create_subscription(msg_type, topic, inbox.put, qos)
        inbox.unsubscribe = lambda: self.node.destroy_subscription(sub)
        return inbox

    def _client(self, srv_type: Any, name: str) -> Any:
        """A new client, retired (not destroyed) after use: destroying a client whose late response the
        executor is taking kills the spin (InvalidHandle in executors.py _take_client), and a client
        kept across a server's restart may never get an answer from the new server."""
        client = self.node.create_client(srv_type, name)
        with self._clients_lock:
            self._retired.append(client)
        return client

    def wait_service(self, name: str, timeout: float = 30.0, srv_type: Any = None) -> None:
        """Until a server offers the service (a client's wait_for_service: server matched)."""
        if srv_type is None:
            types = wait_until(lambda: self.services().get(name), timeout, f"service {name}")
            srv_type = _import_type(types[0])
        if not self._client(srv_type, name).wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"no server for {name} within {timeout:.0f} s")

    def offers(self, node: str, service: str) -> bool:
        """Whether the node (full name) serves ``<node>/<service>`` (its servers only, not clients)."""
        ns, _, name = node.rpartition("/")
        try:
            names = dict(self.node.get_service_names_and_types_by_node(name, ns or "/"))
        except Exception:  # the node left the graph meanwhile (rclpy raises NodeNameNonExistentError)
            return False
        return f"{node}/{service}" in names

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 30.0) -> Any:
        """Call a service and return its response (AssertionError when absent or silent)."""
        client = self._client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"service {name} not available within {timeout:.0f} s")
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout):
            future.cancel()
            raise AssertionError(f"service {name} did not answer within {timeout:.0f} s")
        return future.result()

    def parameters(self, node: str, timeout: float = 30.0) -> dict[str, Any]:
        """Every parameter a node declares, name -> rcl_interfaces ParameterValue (its type included)."""
        from rcl_interfaces.srv import GetParameters, ListParameters

        listed = self.call(ListParameters, f"{node}/list_parameters", ListParameters.Request(), timeout)
        names = list(listed.result.names)
        got = self.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=names), timeout)
        return dict(zip(names, got.values, strict=True))


class Inbox:
    """Messages of one subscription with their arrival times (monotonic seconds)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self.items: list[tuple[float, Any]] = []
        self.unsubscribe: Callable[[], None] = lambda: None

    def put(self, msg: Any) -> None:
        with self._cond:
            self.items.append((time.monotonic(), msg))
            self._cond.notify_all()

    def wait(self, count: int = 1, timeout: float = 30.0, what: str = "messages") -> list[Any]:
        """The first ``count`` messages (AssertionError after the timeout)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(self.items) < count:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"got {len(self.items)} of {count} {what} within {timeout:.0f} s")
                self._cond.wait(left)
            return [m for _, m in self.items[:count]]

    def wait_for(self, predicate: Callable[[Any], bool], timeout: float = 30.0, what: str = "a message") -> Any:
        """The first message (old or new) for which predicate holds."""
        deadline = time.monotonic() + timeout
        seen = 0
        with self._cond:
            while True:
                for _, msg in self.items[seen:]:
                    if predicate(msg):
                        return msg
                seen = len(self.items)
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no {what} within {timeout:.0f} s ({seen} messages seen)")
                self._cond.wait(left)


def _import_type(name: str) -> Any:
    """The Python class of an interface type name such as ``std_srvs/srv/SetBool``."""
    import importlib

    package, kind, cls = name.split("/")
    return getattr(importlib.import_module(f"{package}.{kind}"), cls)


def parameter_python_value(value: Any) -> tuple[str, Any]:
    """A ParameterValue as (type name, Python value): bool, integer, double, string or *_array."""
    from rcl_interfaces.msg import ParameterType

    names = {
        ParameterType.PARAMETER_NOT_SET: ("not_set", None),
        ParameterType.PARAMETER_BOOL: ("bool", value.bool_value),
        ParameterType.PARAMETER_INTEGER: ("integer", value.integer_value),
        ParameterType.PARAMETER_DOUBLE: ("double", value.double_value),
        ParameterType.PARAMETER_STRING: ("string", value.string_value),
        ParameterType.PARAMETER_BYTE_ARRAY: ("byte_array", list(value.byte_array_value)),
        ParameterType.PARAMETER_BOOL_ARRAY: ("bool_array", list(value.bool_array_value)),
        ParameterType.PARAMETER_INTEGER_ARRAY: ("integer_array", list(value.integer_array_value)),
        ParameterType.PARAMETER_DOUBLE_ARRAY: ("double_array", list(value.double_array_value)),
        ParameterType.PARAMETER_STRING_ARRAY: ("string_array", list(value.string_array_value)),
    }
    return names[value.type]
