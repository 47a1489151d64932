"""Fuzz the bag reader (`bag check`, `bag map`): every case ends in exit 0, 1 or 2, never a traceback or a hang.

Inputs (issue 14, "A fuzz suite that keeps it so"):

- real bags from ../shared/data (ROS 1, rosbag2 sqlite3 / mcap, zstd) truncated at any offset, with
  bytes flipped or overwritten by huge length words, as bare storage files and as rosbag2 folders;
- a generated drive whose CDR messages get their length fields (and any other word) inflated, or
  are cut short, in the sqlite rows;
- hostile topic names and types (control characters, escapes, path tricks, huge strings, a known
  type on the wrong topic) in the sqlite topics table and metadata.yaml, and hostile message
  definitions and payloads in MCAP.

Each case runs `mapkeeper.cli.main` in-process (a traceback there is an exception escaping main) with
a per-case alarm (a hang raises a BaseException no ``except Exception`` can swallow). A refusal
(exit 2) must be one ``error:`` line and leave nothing written; ``--json`` output must be one JSON
document. The cases are fixed (derandomized) so CI is stable; MAPKEEPER_FUZZ_RANDOM=1 explores new
ones, MAPKEEPER_FUZZ_SCALE=N runs N times as many and MAPKEEPER_FUZZ_EXAMPLES=N exactly N per test.
The number of cases tried is printed at the end.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import shutil
import signal
import sqlite3
import struct
import tempfile
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from types import FrameType

import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from mapkeeper.cli import main
from tests.fuzz.forked import print_cases
from tests.helpers import SHARED

pytestmark = pytest.mark.fuzz

CASE_TIMEOUT_S = 30.0  # one bag check of these small bags takes well under a second
SCALE = max(1, int(os.environ.get("MAPKEEPER_FUZZ_SCALE", "1")))
EXAMPLES = int(os.environ.get("MAPKEEPER_FUZZ_EXAMPLES", "0"))  # per test, as the other fuzz suites take it
RANDOM = os.environ.get("MAPKEEPER_FUZZ_RANDOM", "") not in ("", "0")
TRIED: Counter[str] = Counter()


def _settings(examples: int) -> settings:
    return settings(
        max_examples=EXAMPLES or examples * SCALE,
        deadline=None,
        database=None,
        derandomize=not RANDOM,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture, HealthCheck.data_too_large],
    )


# the real bags, read in place; each entry: (label, storage file, its rosbag2 folder or None)
REAL = [
    ("ros1", "data/ros1/fuse_turtlebot3.bag", None),
    ("talker-db3", "data/bags/rosbag2-humble_talker/talker.db3", "data/bags/rosbag2-humble_talker"),
    (
        "corridor-db3",
        "data/bags/comprobo22_macfirst_floor_take_2/macfirst_floor_take_2_0.db3",
        "data/bags/comprobo22_macfirst_floor_take_2",
    ),
    (
        "map-mcap",
        "data/bags/derived_ir2121_slam_toolbox_map_topic/bag.mcap",
        "data/bags/derived_ir2121_slam_toolbox_map_topic",
    ),
    (
        "fuse-mcap",
        "data/bags/fuse_turtlebot3-converted_mcap_zstd/fuse_turtlebot3-converted_mcap_zstd.mcap",
        "data/bags/fuse_turtlebot3-converted_mcap_zstd",
    ),
    (
        "fuse-db3-zstd",
        "data/bags/fuse_turtlebot3-converted_db3_zstd/fuse_turtlebot3-converted_db3_zstd.db3.zstd",
        "data/bags/fuse_turtlebot3-converted_db3_zstd",
    ),
]
HUGE_WORDS = [0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 30_000_000, 0x01000000, 65_536]


@pytest.fixture(scope="module")
def real_bytes() -> dict[str, bytes]:
    """Each real storage file's bytes (skips when ../shared is absent, fails in CI)."""
    from tests.helpers import shared_path

    return {label: shared_path(rel).read_bytes() for label, rel, _folder in REAL}


@pytest.fixture(scope="module", autouse=True)
def _report_cases(request: pytest.FixtureRequest) -> Iterator[None]:
    """Print how many cases ran (past pytest's capture, so it shows in every run)."""
    yield
    print_cases(request, "bag fuzz", TRIED)


class CaseHang(BaseException):
    """A case ran past CASE_TIMEOUT_S (BaseException: the reader's ``except Exception`` cannot hide it)."""


@contextlib.contextmanager
def _deadline(seconds: float) -> Iterator[None]:
    def expire(_sig: int, _frame: FrameType | None) -> None:
        raise CaseHang(f"no answer within {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _run(kind: str, *args: str | Path, written: Path | None = None) -> int:
    """Run one CLI case in-process and hold it to the rules; return its exit code."""
    TRIED[kind] += 1
    out, err = io.StringIO(), io.StringIO()
    argv = [str(a) for a in args]
    with _deadline(CASE_TIMEOUT_S), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    stderr = err.getvalue()
    assert code in (0, 1, 2), (argv, code, stderr)
    assert "Traceback" not in stderr, stderr
    if code == 2:
        lines = stderr.strip("\n").split("\n")
        assert len(lines) == 1 and lines[0].startswith("error: ") and len(lines[0]) > len("error: "), stderr
        if written is not None:
            assert not list(written.parent.glob(f"{written.name}.*")), "a refused export wrote files"
    elif "--json" in argv:
        json.loads(out.getvalue())  # exactly one document
    return code


@contextlib.contextmanager
def _scratch() -> Iterator[Path]:
    folder = Path(tempfile.mkdtemp(prefix="mapkeeper-fuzz-"))
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _place(folder: Path, label: str, data: bytes, as_folder: bool) -> Path:
    """Write ``data`` as the real bag ``label``'s storage file: bare, or inside a copy of its rosbag2 folder."""
    _label, rel, bag_folder = next(r for r in REAL if r[0] == label)
    name = Path(rel).name
    if as_folder and bag_folder is not None:
        bag = folder / "bag"
        bag.mkdir()
        shutil.copy(SHARED / bag_folder / "metadata.yaml", bag / "metadata.yaml")
        (bag / name).write_bytes(data)
        return bag
    if name.endswith(".zstd"):  # rosbags reads a compressed storage file only through its folder
        name = name.removesuffix(".zstd")
    target = folder / name
    target.write_bytes(data)
    return target


# --- real bags, truncated, flipped, inflated ------------------------------------------------------------

labels = st.sampled_from([r[0] for r in REAL])
fraction = st.floats(0.0, 1.0, allow_nan=False)
offset = st.one_of(st.integers(0, 8192), fraction)  # a byte count, or a share of the file
words = st.one_of(st.sampled_from(HUGE_WORDS), st.integers(0, 2**32 - 1))
word_edit = st.tuples(st.sampled_from(["any", "length"]), fraction, words)  # which words, where, new value


@_settings(60)
@given(label=labels, cut=offset, as_folder=st.booleans(), as_json=st.booleans())
def test_truncated_real_bags(
    real_bytes: dict[str, bytes], label: str, cut: float, as_folder: bool, as_json: bool
) -> None:
    data = real_bytes[label]
    at = cut if isinstance(cut, int) else int(cut * len(data))
    with _scratch() as folder:
        bag = _place(folder, label, data[: min(at, len(data))], as_folder)
        _run("truncated", "bag", "check", bag, *(["--json"] if as_json else []))


byte_edit = st.one_of(
    st.integers(0, 255).map(lambda b: bytes([b])), st.sampled_from(HUGE_WORDS).map(struct.Struct("<I").pack)
)


@_settings(80)
@given(label=labels, edits=st.lists(st.tuples(fraction, byte_edit), min_size=1, max_size=12), as_folder=st.booleans())
def test_flipped_and_inflated_real_bags(
    real_bytes: dict[str, bytes], label: str, edits: list[tuple[float, bytes]], as_folder: bool
) -> None:
    data = bytearray(real_bytes[label])
    for where, value in edits:
        at = min(int(where * len(data)), len(data) - len(value))
        data[at : at + len(value)] = value
    with _scratch() as folder:
        bag = _place(folder, label, bytes(data), as_folder)
        _run("flipped", "bag", "check", bag, "--json")


# --- a generated drive with its CDR inflated -------------------------------------------------------------

DRIVE_TOPICS = ["/scan", "/odom", "/tf", "/tf_static", "/rosorin_board_driver/state", "/battery_state"]


@pytest.fixture(scope="module")
def drive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 3 s drive with every message type the checks read (sqlite3, Humble)."""
    from tests.bags.bagwriter import Drive, write_drive

    return write_drive(
        tmp_path_factory.mktemp("fuzz") / "drive",
        Drive(duration_s=3.0, plugged=[(1.0, 2.0)], plugged_via="both", frames=("map", "odom", "base_footprint")),
    )


def _length_words(raw: bytes) -> list[int]:
    """Offsets of aligned words that look like CDR lengths or counts (1 .. message size)."""
    return [p for p in range(4, len(raw) - 3, 4) if 0 < struct.unpack_from("<I", raw, p)[0] <= len(raw)]


def _overwrite(raw: bytes, edit: tuple[str, float, int]) -> bytes:
    """``raw`` with one aligned word set to a new value: any word, or one that looks like a length."""
    kind, where, value = edit
    data = bytearray(raw)
    offsets = _length_words(raw) if kind == "length" else list(range(0, len(raw) - 3, 4))
    if offsets:
        struct.pack_into("<I", data, offsets[min(int(where * len(offsets)), len(offsets) - 1)], value)
    return bytes(data)


@_settings(100)
@given(topic=st.sampled_from(DRIVE_TOPICS), pick=fraction, edit=word_edit, cut=st.one_of(st.none(), fraction))
def test_inflated_cdr_fields(
    drive: Path, topic: str, pick: float, edit: tuple[str, float, int], cut: float | None
) -> None:
    with _scratch() as folder:
        bag = folder / "drive"
        shutil.copytree(drive, bag)
        with contextlib.closing(sqlite3.connect(next(bag.glob("*.db3")))) as con, con:
            rows = con.execute(
                "SELECT messages.id, data FROM messages JOIN topics ON topic_id = topics.id WHERE name = ?", (topic,)
            ).fetchall()
            rid, raw = rows[min(int(pick * len(rows)), len(rows) - 1)]
            data = _overwrite(raw, edit)
            if cut is not None:
                data = data[: int(cut * len(data))]
            con.execute("UPDATE messages SET data = ? WHERE id = ?", (data, rid))
        _run("cdr", "bag", "check", bag, "--json")


# --- hostile strings in topic names and types -----------------------------------------------------------

SPECIALS = [
    "",
    "/",
    "\r",
    "\n",
    "\x00",
    "/tf",
    "/tf_static",
    "/scan\n",
    "/odom\rExecStartPre=+/tmp/x",
    "\x1b[31mred\x1b[0m",
    "../../etc/passwd",
    "${HOME}",
    "%s%n",
    "'\"",
    "a" * 5000,
    "sensor_msgs/msg/LaserScan",
    "nav_msgs/msg/Odometry",
    "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/OccupancyGrid",
    "std_msgs/msg/String",
    "sensor_msgs/msg/BatteryState",
    "std_msgs/String",
    "pkg/srv/X_Event",
    "*/msg/*",
    "ünïcødé/msg/Ťype",
]
hostile = st.one_of(
    st.sampled_from(SPECIALS),
    st.text(st.characters(exclude_categories=["Cs"]), max_size=64),
    st.tuples(st.sampled_from(SPECIALS), st.text(max_size=8).filter(lambda s: "\x00" not in s)).map("".join),
)


@_settings(80)
@given(
    renames=st.lists(st.tuples(st.sampled_from(DRIVE_TOPICS), hostile, hostile), min_size=1, max_size=3),
    in_metadata=st.booleans(),
    as_json=st.booleans(),
)
def test_hostile_topic_names_and_types(
    drive: Path, renames: list[tuple[str, str, str]], in_metadata: bool, as_json: bool
) -> None:
    with _scratch() as folder:
        bag = folder / "drive"
        shutil.copytree(drive, bag)
        db = next(bag.glob("*.db3"))
        meta_path = bag / "metadata.yaml"
        meta = yaml.safe_load(meta_path.read_text())
        topics = meta["rosbag2_bagfile_information"]["topics_with_message_count"]
        with contextlib.closing(sqlite3.connect(db)) as con, con:
            for old, name, msgtype in renames:
                con.execute("UPDATE topics SET name = ?, type = ? WHERE name = ?", (name, msgtype, old))
                for entry in topics:
                    if in_metadata and entry["topic_metadata"]["name"] == old:
                        entry["topic_metadata"].update(name=name, type=msgtype)
        meta_path.write_text(yaml.safe_dump(meta))
        target = bag if in_metadata else db  # a bare .db3 is read from its own topics table
        _run("names", "bag", "check", target, *(["--json"] if as_json else []))


@_settings(60)
@given(
    topic=hostile,
    msgtype=hostile,
    msgdef=st.one_of(st.sampled_from(["", "int64 a\n---\nint64 b\n", "float32[] ranges\n"]), st.text(max_size=200)),
    payloads=st.lists(st.binary(max_size=64), min_size=1, max_size=3),
)
def test_hostile_definitions_and_payloads_in_mcap(topic: str, msgtype: str, msgdef: str, payloads: list[bytes]) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from tests.bags.bagwriter import START_NS, typestore

    ts = typestore()
    with _scratch() as folder:
        bag = folder / "bag"
        try:
            with Writer(bag, version=8, storage_plugin=StoragePlugin.MCAP) as writer:
                ok = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
                odd = writer.add_connection(topic, msgtype, msgdef=msgdef, rihs01="RIHS01_" + "0" * 64)
                hello = ts.serialize_cdr(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String")
                writer.write(ok, START_NS, bytes(hello))
                for k, payload in enumerate(payloads):
                    writer.write(odd, START_NS + k + 1, payload)
        except Exception:  # the writer refuses some names (duplicates, ...): not a reader case
            assume(False)
        _run("mcap-defs", "bag", "check", bag, "--json")


# --- bag map on broken grids -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def map_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A sqlite bag with two small OccupancyGrids on /map."""
    import numpy as np

    from tests.bags.bagwriter import START_NS, occupancy_grid, write_map_bag

    grids = [
        (START_NS + k * 10**9, occupancy_grid(np.full((6, 7), k * 50, np.int8), 0.05, (-1.0, 2.0, 0.3), START_NS))
        for k in range(2)
    ]
    return write_map_bag(tmp_path_factory.mktemp("fuzz") / "map", grids)


@_settings(60)
@given(
    edits=st.lists(word_edit, min_size=1, max_size=4),
    at=st.sampled_from(["last", "0", "0.5", "1e10"]),
    image=st.sampled_from(["pgm", "png"]),
)
def test_bag_map_on_inflated_grids(map_bag: Path, edits: list[tuple[str, float, int]], at: str, image: str) -> None:
    from mapkeeper.maps import load_map

    with _scratch() as folder:
        bag = folder / "map"
        shutil.copytree(map_bag, bag)
        with contextlib.closing(sqlite3.connect(next(bag.glob("*.db3")))) as con, con:
            for rid, raw in con.execute("SELECT id, data FROM messages").fetchall():
                data = bytes(raw)
                for edit in edits:
                    data = _overwrite(data, edit)
                con.execute("UPDATE messages SET data = ? WHERE id = ?", (data, rid))
        out = folder / "out" / "m"
        out.parent.mkdir()
        code = _run("map", "bag", "map", bag, "--at", at, "--format", image, "-o", out, written=out)
        if code == 0:
            load_map(out.with_suffix(".yaml"))  # what it wrote, map_server can load


@_settings(40)
@given(cut=offset, flips=st.lists(st.tuples(fraction, st.integers(0, 255)), max_size=6))
def test_bag_map_on_a_broken_real_map_bag(
    real_bytes: dict[str, bytes], cut: float, flips: list[tuple[float, int]]
) -> None:
    data = bytearray(real_bytes["map-mcap"])
    for where, value in flips:
        data[min(int(where * len(data)), len(data) - 1)] = value
    at = cut if isinstance(cut, int) else int(cut * len(data))
    with _scratch() as folder:
        bag = _place(folder, "map-mcap", bytes(data[:at]), as_folder=True)
        out = folder / "m"
        _run("map-real", "bag", "map", bag, "-o", out, written=out)
