"""Open any recorded drive with rosbags: ROS 2 (sqlite3 / mcap, compressed or not) and ROS 1.

One place turns rosbags' many exception types into :class:`~mapkeeper.errors.BagError` (exit 2,
naming the bag and the reason), supplies the Humble typestore for bags that carry no message
definitions (Humble .db3 bags never do), and works around old sqlite3 bags whose topics table
disagrees with metadata.yaml (rosbag2's own talker test bag): rosbags matches the two by their
QoS text and silently yields no messages for such a bag, so the storage files are read directly.
Messages stream in bag-time order; nothing is held beyond the current message.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any

from mapkeeper.errors import BagError

__all__ = ["BagReader", "TopicInfo", "require_rosbags"]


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


class BagReader:
    """A context manager over one bag: ``with BagReader(path) as bag: for conn, ns, raw in bag.messages(): ...``."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._reader: Any = None
        self.storage = ""
        self.compression = ""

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
            reader.open()
        except FileNotFoundError as exc:
            raise BagError(f"missing file: {exc}", path=self.path) from None
        except Exception as exc:  # rosbags raises many types (AnyReaderError, ReaderError, YAML, apsw, ...)
            raise BagError(f"cannot read this bag: {exc}", path=self.path) from None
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
            out[c.topic] = TopicInfo(c.topic, c.msgtype, count, c.msgtype in known)
        return [out[k] for k in sorted(out)]

    def messages(self, topics: set[str] | None = None) -> Iterator[tuple[str, str, int, bytes]]:
        """Yield ``(topic, msgtype, bag time ns, raw bytes)`` in time order, optionally for some topics only."""
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        try:
            for conn, ns, raw in self._reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, ns, raw
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"cannot read this bag's messages: {exc}", path=self.path) from None

    def deserialize(self, raw: bytes, msgtype: str) -> Any:
        """Deserialize with rosbags (CDR or ROS 1); a BagError naming the type when it is unknown or corrupt."""
        try:
            return self._reader.deserialize(raw, msgtype)
        except Exception as exc:
            raise BagError(f"cannot decode a {msgtype} message: {exc}", path=self.path) from None
