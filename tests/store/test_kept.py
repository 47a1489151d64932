"""The kept map must be whole, or the store says so: lost and foreign pointers (14.1, 14.5), writes
through the kept names (10.9).

Each symptom the issues list is checked through the CLI, as an operator or a playbook sees it.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest

from mapkeeper.store import MapStore
from tests.helpers import CliResult, need_root, need_tool, run_cli
from tests.store.storekit import (
    ORIGINAL,
    fake_systemctl,
    graph_bytes,
    make_store,
    save,
    sha256,
    write_first_map,
    write_spec,
)

ROBOT_UID = 4242


class Robot:
    """A maps folder with a first map installed and one save, a spec, and the CLI pointed at it."""

    def __init__(self, tmp: Path, owner: int | None = None) -> None:
        self.tmp = tmp
        self.maps = tmp / "maps"
        self.maps.mkdir()
        write_first_map(self.maps)
        if owner is not None:  # run as root, the store hands what it makes to the folder's owner
            for p in (self.maps, *self.maps.iterdir()):
                os.chown(p, owner, owner)
        self.spec = write_spec(tmp / "robot.yaml", self.maps)
        self.env = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(tmp, active=False))}
        s = self.store()
        assert s.install_first(ORIGINAL)
        self.first = s.kept_version()
        self.saved = save(s, graph=41_000, seed=3)
        s.tidy_wait()

    def store(self) -> MapStore:
        return make_store(self.maps, live_formats=("pgm", "png"))

    def cli(self, *args: str | Path) -> CliResult:
        return run_cli("maps", *args, "--spec", self.spec, env=self.env)

    def verify(self) -> dict[str, object]:
        r = self.cli("verify", "--json")
        doc: dict[str, object] = json.loads(r.out)
        assert r.code == (0 if doc["ok"] else 1), r.err
        return doc

    def history_sums(self) -> dict[str, str]:
        """sha256 of every file of every version (what must never change)."""
        return {
            str(p.relative_to(self.maps)): sha256(p) for p in sorted((self.maps / "history").rglob("*")) if p.is_file()
        }


@pytest.fixture
def robot(tmp_path: Path) -> Robot:
    return Robot(tmp_path)


def _problems(doc: dict[str, object]) -> list[str]:
    return [f"{p['where']}: {p['kind']}: {p['detail']}" for p in doc["problems"]]  # type: ignore[attr-defined]


def _copy_dropping_links(src: Path, dest: Path) -> None:
    """Copy a folder the way a tool without symlink support does (a FAT stick, rsync --no-links)."""
    for dirpath, _, filenames in os.walk(src):
        d = Path(dirpath)
        (dest / d.relative_to(src)).mkdir(parents=True, exist_ok=True)
        for n in filenames:
            if not (d / n).is_symlink():
                shutil.copy2(d / n, dest / d.relative_to(src) / n)


def _lose_current(robot: Robot, how: str) -> None:
    if how == "deleted":
        (robot.maps / ".mapkeeper" / "current").unlink()
    elif how == "copy-dropping-links":
        copy = robot.tmp / "copy"
        _copy_dropping_links(robot.maps, copy)
        shutil.rmtree(robot.maps)
        copy.rename(robot.maps)
    else:  # scp -r / cp -rL: every link followed, current and the kept names become plain copies
        copy = robot.tmp / "copy"
        shutil.copytree(robot.maps, copy, symlinks=False)
        shutil.rmtree(robot.maps)
        copy.rename(robot.maps)


@pytest.mark.parametrize("how", ["deleted", "copy-dropping-links", "copy-following-links"])
def test_a_lost_current_recovers_the_kept_map_from_history(robot: Robot, how: str) -> None:
    """14.1: every symptom of the report, for each way the pointer gets lost."""
    kept = robot.saved
    sums = robot.history_sums()
    _lose_current(robot, how)
    # verify must not say ok while the kept names dangle or are missing
    doc = robot.verify()
    assert doc["ok"] is False, doc
    assert any(p.startswith(".mapkeeper/current:") for p in _problems(doc)), _problems(doc)
    # list still shows both versions (never "no versions yet")
    r = robot.cli("list", "--json")
    assert r.code == 0 and {v["stamp"] for v in json.loads(r.out)["versions"]} == {robot.first.stamp, kept.stamp}  # type: ignore[union-attr]
    assert "no versions yet" not in robot.cli("list").out
    # the next writer (install-first here) recovers the newest verified version and quarantines nothing
    r = robot.cli("install-first")
    assert r.code == 0, r.err
    assert "kept graph exists" in r.out and f"the kept map is history/{kept.stamp} again" in r.err, (r.out, r.err)
    q = robot.maps / "history" / "quarantine"
    assert not q.exists() or not any(q.iterdir()), list(q.iterdir())
    for name in ("room.posegraph", "room.data", "room_live.yaml", "room_live.pgm", "room_live.png"):
        assert sha256(robot.maps / name) == kept.files[name].sha256, name
    doc = robot.verify()
    assert doc["ok"] is True, _problems(doc)
    assert robot.history_sums() == sums
    # restore of that stamp (and of the first) works
    r = robot.cli("restore", robot.first.stamp)  # type: ignore[union-attr]
    assert r.code == 0, r.err
    assert sha256(robot.maps / "room.posegraph") == robot.first.files["room.posegraph"].sha256  # type: ignore[union-attr]
    assert robot.verify()["ok"] is True


def test_a_lost_current_before_any_save_is_recovered_by_the_save(robot: Robot) -> None:
    """The supervisor's next save is the writer that meets the lost pointer: it must keep its map."""
    (robot.maps / ".mapkeeper" / "current").unlink()
    s = robot.store()
    v = save(s, graph=41_500, seed=4)
    assert v.previous == robot.saved.stamp and v.identity == robot.saved.identity
    assert {robot.first.stamp, robot.saved.stamp, v.stamp} <= {x.stamp for x in s.versions()}  # type: ignore[union-attr]
    assert s.verify() == []


def test_no_version_verifies_then_nothing_is_kept_and_verify_says_so(robot: Robot) -> None:
    (robot.maps / ".mapkeeper" / "current").unlink()
    for v in (robot.first, robot.saved):
        obj = v.path / "room.posegraph"  # type: ignore[union-attr]
        obj.chmod(0o644)
        with obj.open("r+b") as fh:
            fh.write(b"\0")
    s = robot.store()
    with s.writer("test"):
        pass
    assert any("no version of history/ verifies" in w for w in s.warnings), s.warnings
    assert s.kept_version() is None
    q = robot.maps / "history" / "quarantine"
    assert not q.exists() or not any(q.iterdir())
    problems = [p.format() for p in s.verify()]
    assert any("room.posegraph: missing: dangling link" in p for p in problems), problems


@pytest.mark.parametrize("how", ["outside", "absolute-inside", "into-history-missing"])
def test_current_pointing_outside_the_store_fails_verify(robot: Robot, how: str) -> None:
    """14.5: `ln -sfn /elsewhere/<stamp> .mapkeeper/current` must not verify ok."""
    current = robot.maps / ".mapkeeper" / "current"
    stamp = robot.saved.stamp
    if how == "outside":
        elsewhere = robot.tmp / "elsewhere" / stamp
        shutil.copytree(robot.maps / ".mapkeeper" / "checkout" / stamp, elsewhere)
        for p in elsewhere.iterdir():
            p.chmod(0o644)
        (elsewhere / "room.posegraph").write_bytes(b"someone else's graph")
        target = str(elsewhere)
    elif how == "absolute-inside":
        target = str(robot.maps / ".mapkeeper" / "checkout" / stamp)
    else:
        target = "../history/20990101_000000"
    tmp = current.with_name("current.tmp")
    tmp.symlink_to(target)
    tmp.replace(current)
    doc = robot.verify()
    assert doc["ok"] is False
    assert any(p.startswith(".mapkeeper/current: ") for p in _problems(doc)), _problems(doc)
    s = robot.store()
    assert s.kept_version() is None  # an outside pointer names no kept version
    with s.writer("test"):
        pass
    assert str(current.readlink()) == f"checkout/{stamp}" and s.verify() == []
    assert sha256(robot.maps / "room.posegraph") == robot.saved.files["room.posegraph"].sha256


def test_a_stale_or_dangling_live_link_fails_verify(robot: Robot) -> None:
    """A live name the kept version does not have (or a link that resolves nowhere) is not whole."""
    s = robot.store()
    (robot.maps / "room_live.png").unlink()
    (robot.maps / "room_live.png").symlink_to(".mapkeeper/current/room_live.gone.png")
    problems = [p.format() for p in s.verify()]
    assert any(p.startswith("room_live.png: mismatched") for p in problems), problems
    (robot.maps / "room_live.png").unlink()
    (robot.maps / "room_live.png").symlink_to(".mapkeeper/current/room_live.png")
    (robot.maps / ".mapkeeper" / "checkout" / robot.saved.stamp / "room_live.png").unlink()
    problems = [p.format() for p in s.verify()]
    assert any(p.startswith("room_live.png: missing") for p in problems), problems


def test_an_old_layout_store_is_named_and_upgraded_by_the_next_writer(robot: Robot) -> None:
    """Stores made before the kept copy point ``current`` into history itself: named, then moved."""
    current = robot.maps / ".mapkeeper" / "current"
    tmp = current.with_name("current.tmp")
    tmp.symlink_to(f"../history/{robot.saved.stamp}")
    tmp.replace(current)
    shutil.rmtree(robot.maps / ".mapkeeper" / "checkout")
    s = robot.store()
    assert s.kept_version() == robot.saved
    problems = [p.format() for p in s.verify()]
    assert any("the layout before the kept copy" in p for p in problems), problems
    with s.writer("test"):
        pass
    assert str(current.readlink()) == f"checkout/{robot.saved.stamp}" and s.verify() == []


# ---------------------------------------------------------------------------------------------- 10.9


@pytest.mark.parametrize("keep_times", [True, False])
def test_a_copied_folder_is_not_taken_for_a_write_through(robot: Robot, keep_times: bool) -> None:
    """cp -a / rsync -a (or a copy that drops mtimes) of a whole folder: the kept copy is still the store's."""
    copy = robot.tmp / "copy"
    subprocess.run(["cp", "-a" if keep_times else "-rP", str(robot.maps), str(copy)], check=True)
    s = make_store(copy, live_formats=("pgm", "png"))
    assert s.verify() == []
    with s.writer("test"):
        pass
    assert s.warnings == [] and not (copy / ".mapkeeper" / "replaced").exists()
    assert s.verify() == []


@pytest.fixture
def robot_user_store() -> Iterator[Robot]:
    """A robot folder owned by the robot's user (uid 4242) in a folder that user can reach."""
    need_root()
    need_tool("setpriv")
    top = Path(tempfile.mkdtemp(dir="/var/tmp", prefix="mapkeeper_robot_"))
    try:
        top.chmod(0o755)
        yield Robot(top, owner=ROBOT_UID)
    finally:
        shutil.rmtree(top, ignore_errors=True)


def _as_robot_user(*argv: str | Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["setpriv", f"--reuid={ROBOT_UID}", f"--regid={ROBOT_UID}", "--clear-groups", *map(str, argv)],
        capture_output=True,
        text=True,
        check=False,
    )


def _shared_object_versions(robot: Robot) -> None:
    """Make the two versions share the graph's object (an unchanged save), as the report found them."""
    s = robot.store()
    v1 = save(s, graph=42_000, seed=9)
    v2 = save(s, graph=42_000, seed=9)
    s.tidy_wait()
    assert v1.files["room.posegraph"] == v2.files["room.posegraph"]
    assert (v1.path / "room.posegraph").samefile(v2.path / "room.posegraph")
    robot.saved = v2


def _write_through_checks(robot: Robot, before: dict[str, str]) -> None:
    """History unchanged; verify names the kept file; the next save repairs it and keeps the written one."""
    assert robot.history_sums() == before
    doc = robot.verify()
    assert doc["ok"] is False
    assert any(p.startswith("room.posegraph: corrupt: was written through") for p in _problems(doc)), _problems(doc)
    s = robot.store()
    v = save(s, graph=42_100, seed=10)
    assert sha256(robot.maps / "room.posegraph") == v.files["room.posegraph"].sha256
    assert any("written through its name" in w for w in s.warnings), s.warnings
    written = list((robot.maps / ".mapkeeper" / "replaced").rglob("room.posegraph"))
    assert written and written[0].read_bytes() == b"an operator's graph\n"
    assert s.verify() == []
    older = {k: v for k, v in robot.history_sums().items() if k in before}
    assert older == {k: v for k, v in before.items() if k in older}


def test_root_writing_through_the_kept_name_never_changes_history(robot: Robot) -> None:
    """10.9 as root: `sudo cp new.posegraph ~/maps/room.posegraph` follows the links and writes in place."""
    need_root()
    _shared_object_versions(robot)
    before = robot.history_sums()
    new = robot.tmp / "new.posegraph"
    new.write_bytes(b"an operator's graph\n")
    subprocess.run(["cp", str(new), str(robot.maps / "room.posegraph")], check=True)
    assert (robot.maps / "room.posegraph").is_symlink()  # cp wrote through the link, as the report found
    _write_through_checks(robot, before)


def test_root_write_through_is_repaired_by_restore(robot: Robot) -> None:
    need_root()
    before = robot.history_sums()
    (robot.tmp / "new.yaml").write_text("image: elsewhere.pgm\n")
    subprocess.run(["cp", str(robot.tmp / "new.yaml"), str(robot.maps / "room_live.yaml")], check=True)
    assert robot.history_sums() == before
    doc = robot.verify()
    assert any(p.startswith("room_live.yaml: corrupt: was written through") for p in _problems(doc)), _problems(doc)
    r = robot.cli("restore", robot.saved.stamp)
    assert r.code == 0, r.err
    assert "written through its name" in r.err
    assert sha256(robot.maps / "room_live.yaml") == robot.saved.files["room_live.yaml"].sha256
    assert robot.verify()["ok"] is True and robot.history_sums().items() >= before.items()


@pytest.mark.parametrize("force", [False, True])
def test_the_robot_user_writing_through_the_kept_name_never_changes_history(
    robot_user_store: Robot, force: bool
) -> None:
    """10.9 as the robot's user: a plain cp is refused (0444); cp -f replaces the link itself."""
    robot = robot_user_store
    assert (robot.maps / ".mapkeeper" / "checkout").stat().st_uid == ROBOT_UID
    before = robot.history_sums()
    new = robot.tmp / "new.posegraph"
    new.write_bytes(b"an operator's graph\n")
    new.chmod(0o644)
    r = _as_robot_user("cp", *(["-f"] if force else []), new, robot.maps / "room.posegraph")
    assert robot.history_sums() == before
    s = robot.store()
    if not force:
        assert r.returncode != 0 and "Permission denied" in r.stderr, r
        assert s.verify() == []
        return
    assert r.returncode == 0, r.stderr
    assert not (robot.maps / "room.posegraph").is_symlink()  # cp -f unlinked the link and wrote a file
    problems = [p.format() for p in s.verify()]
    assert any(p.startswith("room.posegraph: mismatched: is not the store's link") for p in problems), problems
    v = save(s, graph=42_100, seed=10)
    assert (robot.maps / "room.posegraph").is_symlink()
    assert sha256(robot.maps / "room.posegraph") == v.files["room.posegraph"].sha256
    aside = list((robot.maps / ".mapkeeper" / "replaced").rglob("room.posegraph"))
    assert aside and aside[0].read_bytes() == b"an operator's graph\n"
    assert s.verify() == [] and {k: robot.history_sums()[k] for k in before} == before


def test_kept_names_load_by_base_name_as_slam_toolbox_does(robot: Robot) -> None:
    """map_file_name is the base path: <root>/room + .posegraph / .data open plain files of the kept copy."""
    base = str(robot.maps / "room")
    for suffix, seed, size in ((".posegraph", 3, 41_000), (".data", 1003, 6_000)):
        with open(base + suffix, "rb") as fh:  # noqa: PTH123 (exactly the open slam_toolbox does)
            assert fh.read() == graph_bytes(size, seed)
