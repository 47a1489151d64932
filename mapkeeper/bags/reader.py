"""Open any recorded drive with rosbags: ROS 2 (sqlite3 / mcap, compressed or not) and ROS 1.

One place turns rosbags' many exception types into :class:`~mapkeeper.errors.BagError` (exit 2,
naming the bag and the reason), supplies the Humble typestore for bags that carry no message
definitions (Humble .db3 bags never do), and works around old sqlite3 bags whose topics table
disagrees with metadata.yaml (rosbag2's own talker test bag): rosbags matches the two by their
QoS text and silently yields no messages for such a bag, so the storage files are read directly.
Messages stream in bag-time order; nothing is held beyond the current message.

A message definition rosbags cannot parse no longer refuses the whole bag: rosbag2 (Iron and later)
records a service-event topic's schema as the service's .srv text (ros2/rosbag2 issue 2365), which is no
message definition, so such a connection is read without a definition and its type counts as unknown;
only a check that needs that topic refuses it (naming it). Every refusal is one line (:func:`reason`):
rosbags' multi-line parse dumps and its empty assertion messages are turned into the cause.
"""

from __future__ import annotations

import re
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import TracebackType
from typing import Any

from mapkeeper.errors import BagError

__all__ = ["BagReader", "TopicInfo", "one_line", "reason", "require_rosbags"]

MAX_REASON = 240  # characters of a rosbags message shown in a one-line error
_ROSBAG2_WRITES = {"timestamp": "an integer (bag time, ns)", "data": "a blob (the serialized message)"}
_ASSERTION_MEANS = {
    # rosbags' rosbag1 reader asserts the exact record layout rosbag writes (rosbag1/reader.py)
    "read_index_data": "its index records are not laid out as rosbag writes them, so rosbags cannot index it",
    "messages": "a message record does not match the bag's index",
}


def require_rosbags() -> None:
    """Raise a clear BagError when the optional dependency rosbags is missing."""
    try:
        import rosbags  # noqa: F401
    except ImportError:
        raise BagError("reading bags needs the optional dependency rosbags: pip install 'mapkeeper[bags]'") from None


@dataclass(frozen=True)
class TopicInfo:
    """One topic of the bag as its index records it."""

    topic: str
    msgtype: str
    count: int
    known: bool  # its type is in the bag's definitions or the Humble typestore
    problem: str = ""  # why its type is not known when its definition could not be parsed


class BagReader:
    """A context manager over one bag: ``with BagReader(path) as bag: for conn, ns, raw in bag.messages(): ...``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._reader: Any = None
        self.storage = ""
        self.compression = ""
        self._unparsed: dict[str, str] = {}  # msgtype -> why its recorded definition was set aside

    def __enter__(self) -> BagReader:
        require_rosbags()
        if not self.path.exists():
            raise BagError(
                "no such bag (expected a rosbag2 directory, a .db3/.mcap file or a ROS 1 .bag)", path=self.path
            )
        if self.path.is_dir() and not (self.path / "metadata.yaml").is_file():
            raise BagError("not a rosbag2 directory: metadata.yaml is missing", path=self.path)
        self._reader = self._open([self.path])
        if self.path.is_dir():
            stale = self._storage_files_unmatched()
            if stale is not None:
                self._reader.close()
                self._reader = self._open(stale)
        self._describe()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def _open(self, paths: list[Path]) -> Any:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            reader = AnyReader(paths, default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            rosbag1, rosbag2 = _lenient_readers()
            reader.readers = [rosbag2(p) for p in paths] if reader.is2 else [rosbag1(p) for p in paths]
            reader.open()
        except FileNotFoundError as exc:
            raise BagError(f"missing file: {exc}", path=self.path) from None
        except Exception as exc:  # rosbags raises many types (AnyReaderError, ReaderError, YAML, apsw, ...)
            raise BagError(
                f"cannot read this bag: {_sqlite_damage(self.path) or reason(exc)}", path=self.path
            ) from None
        self._unparsed = {k: v for r in reader.readers for k, v in getattr(r, "unparsed", {}).items()}
        return reader

    def _storage_files_unmatched(self) -> list[Path] | None:
        """The storage files to read directly when rosbags would silently drop their messages.

        rosbags pairs each storage file's topics with metadata.yaml's by topic, type and offered
        QoS; old sqlite3 bags (rosbag2's talker) store a QoS text that differs from the YAML's, so
        no pair matches and the bag reads as empty. This looks at rosbags' directory reader
        (``Reader.storage``: ``connections`` from the YAML, ``storages`` the opened files).
        """
        directory = getattr(self._reader.readers[0], "storage", None)
        storages = getattr(directory, "storages", None)
        if directory is None or storages is None:
            return None
        files: list[Path] = []
        lost = False
        for storage in storages:
            files.append(Path(storage.path))
            for sc in storage.connections:
                same = [c for c in directory.connections if c.topic == sc.topic and c.msgtype == sc.msgtype]
                if sc.msgcount and same and not any(c.ext == sc.ext for c in same):
                    lost = True
        if not lost:
            return None
        if self._reader.readers[0].compression_mode:
            raise BagError("old sqlite3 schema with compression is not supported", path=self.path)
        return files

    def _describe(self) -> None:
        r = self._reader
        if not r.is2:
            self.storage, self.compression = "rosbag1", ""
            return
        inner = r.readers[0]
        suffix = self.path.suffix if not self.path.is_dir() else ""
        storage_id = {".db3": "sqlite3", ".mcap": "mcap"}.get(suffix, "")
        if not storage_id:
            files = getattr(getattr(inner, "storage", None), "storages", [])
            storage_id = "mcap" if any(str(getattr(s, "path", "")).endswith(".mcap") for s in files) else "sqlite3"
        self.storage = storage_id
        self.compression = f"{inner.compression_format} ({inner.compression_mode})" if inner.compression_mode else ""

    @property
    def ros2(self) -> bool:
        """True for rosbag2 (CDR payloads), False for ROS 1 bags."""
        return bool(self._reader.is2)

    @property
    def start_ns(self) -> int:
        """Bag time of the first message (ns)."""
        return int(self._reader.start_time) if self.message_count else 0

    @property
    def end_ns(self) -> int:
        """Bag time just after the last message (ns)."""
        return int(self._reader.end_time) if self.message_count else 0

    @property
    def message_count(self) -> int:
        """Number of messages in the bag's index."""
        return int(self._reader.message_count)

    def size_bytes(self) -> int:
        """Bytes on disk of the bag (its files)."""
        if self.path.is_dir():
            return sum(p.stat().st_size for p in self.path.iterdir() if p.is_file())
        return self.path.stat().st_size

    def topics(self) -> list[TopicInfo]:
        """Every topic with its type and message count, sorted by name."""
        known = set(self._reader.typestore.fielddefs)
        out: dict[str, TopicInfo] = {}
        for c in self._reader.connections:
            prev = out.get(c.topic)
            count = c.msgcount + (prev.count if prev else 0)
            out[c.topic] = TopicInfo(c.topic, c.msgtype, count, c.msgtype in known, self._unparsed.get(c.msgtype, ""))
        return [out[k] for k in sorted(out)]

    def messages(self, topics: set[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, bag time ns, raw bytes)`` in time order, optionally for some topics only."""
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        try:
            for conn, ns, raw in self._reader.messages(connections=conns):
                if type(ns) is not int or isinstance(raw, str):
                    raise BagError(self._damaged_row(conn.topic, ns, raw), path=self.path)
                yield conn.topic, conn.msgtype, ns, raw
        except BagError:
            raise
        except Exception as exc:
            why = _sqlite_damage(self.path) or reason(exc)
            raise BagError(f"cannot read this bag's messages: {why}", path=self.path) from None

    def _damaged_row(self, topic: str, ns: object, raw: object) -> str:
        """A message whose bag time is no integer (ns) or whose data is text: the storage was written wrongly."""
        column = "timestamp" if type(ns) is not int else "data"
        value = ns if column == "timestamp" else raw
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:37] + "..."
        where = f" (the sqlite3 messages.{column} column)" if self.storage == "sqlite3" else ""
        return f"a {topic} message's {column} is {type(value).__name__} {shown}{where}, not {_ROSBAG2_WRITES[column]}"

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialize with rosbags (CDR or ROS 1); a BagError naming the type when it is unknown or corrupt."""
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as exc:
            raise BagError(f"cannot decode a {msgtype} message: {reason(exc)}", path=self.path) from None


def one_line(text: str) -> str:
    """``text`` with every control or other unprintable character escaped (``\\n``, ``\\x1b``).

    Topic names, types and frame ids come from the bag; one with a newline or a terminal escape
    must not split an error into several lines or recolour the terminal.
    """
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def reason(exc: BaseException) -> str:
    """Why rosbags refused, in one line: its message, or where it failed when the message is empty.

    rosbags' parse errors carry the whole definition over many lines, its index errors a tuple's
    repr, and its internal ``assert`` checks (rosbag1 index records of another layout) no text at all.
    """
    text = str(exc).strip()
    if "Could not parse" in text:
        found = re.search(r"MSG: ([\w/]+)", text)
        what = f"the message definition of {found.group(1)}" if found else "a message definition"
        service = " (it is a service definition, which rosbags cannot use)" if "SRV: " in text else ""
        return f"{what} in the bag cannot be parsed by rosbags{service}"
    text = re.sub(r"\('(.*)',\)", r"\1", text)  # rosbags' "Bag index looks damaged: ('...',)"
    if not text:
        frames = traceback.extract_tb(exc.__traceback__)
        inside = [f for f in frames if "rosbags" in f.filename] or frames
        if not inside:
            return f"{type(exc).__name__} (no detail given)"
        last = inside[-1]
        where = f"{last.name}, {'/'.join(Path(last.filename).parts[-2:])}:{last.lineno}"
        if isinstance(exc, AssertionError):
            what = _ASSERTION_MEANS.get(last.name, "its layout is not what rosbags expects")
            return f"rosbags cannot read it: {what} (a consistency check failed in {where})"
        return f"{type(exc).__name__} in rosbags ({where})"
    first, _, more = text.partition("\n")
    first = first + (" ..." if more.strip() else "")
    return first if len(first) <= MAX_REASON else first[: MAX_REASON - 4] + " ..."


def _definition_problem(conn: Any) -> str | None:
    """Why rosbags cannot parse ``conn``'s recorded message definition, or None when it can."""
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import get_types_from_idl, get_types_from_msg

    fmt, data = conn.msgdef.format, conn.msgdef.data
    if fmt == MessageDefinitionFormat.NONE:
        return None
    if fmt == MessageDefinitionFormat.MSG and ("\nSRV: " in f"\n{data}" or "\n---\n" in data):
        # rosbag2 writes a service-event topic's schema as the .srv text (ros2/rosbag2 issue 2365)
        return "its recorded definition is a service definition, not a message definition"
    try:
        if fmt == MessageDefinitionFormat.MSG:
            get_types_from_msg(data, conn.msgtype)
        else:
            sep = "=" * 80 + "\n"
            parts = [p.split("\n", 1)[1] for p in data.split(sep)[1:]] if data.startswith(f"{sep}IDL: ") else [data]
            for idl in parts:
                get_types_from_idl(idl)
    except Exception as exc:  # rosbags' parsers raise their own and grammar errors
        return f"its recorded definition cannot be parsed: {reason(exc)}"
    return None


def _set_aside_unparsable(connections: list[Any]) -> dict[str, str]:
    """Read connections whose definition rosbags cannot parse without one; return msgtype -> why."""
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat

    unparsed: dict[str, str] = {}
    for i, conn in enumerate(connections):
        problem = _definition_problem(conn)
        if problem is not None:
            unparsed[conn.msgtype] = problem
            connections[i] = conn._replace(msgdef=MessageDefinition(MessageDefinitionFormat.NONE, ""))
    return unparsed


@cache
def _lenient_readers() -> tuple[type[Any], type[Any]]:
    """rosbags' ROS 1 and rosbag2 readers that set aside definitions rosbags cannot parse.

    AnyReader parses every connection's definition when it opens and gives up on the first it cannot
    parse; these readers run first (AnyReader enters them) and leave such a connection without one.
    Their connections are matched by id and topic, never by definition, so messages stream as before.
    """
    from rosbags.rosbag1 import Reader as Rosbag1Reader
    from rosbags.rosbag2 import Reader as Rosbag2Reader

    class LenientRosbag1(Rosbag1Reader):
        unparsed: dict[str, str]

        def open(self) -> None:
            super().open()
            self.unparsed = _set_aside_unparsable(self.connections)

    class LenientRosbag2(Rosbag2Reader):
        unparsed: dict[str, str]

        def open(self) -> None:
            super().open()
            self.unparsed = _set_aside_unparsable(self.connections)

    return LenientRosbag1, LenientRosbag2


def _sqlite_damage(path: Path) -> str | None:
    """The first row of the bag's plain .db3 files whose timestamp is no integer or whose data is no blob.

    rosbag2 declares ``messages.timestamp INTEGER`` and ``data BLOB``, but sqlite stores any value in
    any column; rosbags then fails far from the cause (``int - str``). Asked only after a failure.
    """
    import sqlite3

    files = sorted(path.glob("*.db3")) if path.is_dir() else [path] if path.suffix == ".db3" else []
    for db in files:
        try:
            con = sqlite3.connect(f"{db.resolve().as_uri()}?mode=ro", uri=True)
        except sqlite3.Error:
            continue
        try:
            row = con.execute(
                "SELECT id, 'timestamp', typeof(timestamp), quote(timestamp) FROM messages "
                "WHERE typeof(timestamp) != 'integer' UNION ALL "
                "SELECT id, 'data', typeof(data), substr(quote(data), 1, 40) FROM messages "
                "WHERE typeof(data) != 'blob' LIMIT 1"
            ).fetchone()
        except sqlite3.Error:
            row = None
        finally:
            con.close()
        if row is not None:
            rid, column, kind, value = row
            return f"{db.name}: messages row {rid}: {column} is {kind} {value}, not {_ROSBAG2_WRITES[column]}"
    return None
