"""`mapkeeper maps ...` as a real process: list, verify, install-first, restore, commit-remap, export, import, stamp."""

from __future__ import annotations

import json
import tarfile
from pathlib import Path

import pytest

from mapkeeper.store import Version
from tests.helpers import REPO, run_cli, run_cli_into_closed_pipe
from tests.store.storekit import (
    ORIGINAL,
    fake_systemctl,
    graph_bytes,
    make_store,
    save,
    sha256,
    write_first_map,
    write_image,
    write_spec,
)


@pytest.fixture
def robot(tmp_path: Path) -> tuple[Path, Path, dict[str, str]]:
    """A maps folder with the first map, a spec pointing at it, and a systemctl that says navigation is stopped."""
    maps = tmp_path / "maps"
    maps.mkdir()
    write_first_map(maps)
    spec = write_spec(tmp_path / "robot.yaml", maps)
    env = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(tmp_path, active=False))}
    return maps, spec, env


def test_install_first_list_verify(robot: tuple[Path, Path, dict[str, str]]) -> None:
    maps, spec, env = robot
    r = run_cli("maps", "install-first", "--spec", spec, env=env)
    assert r.code == 0, r.err
    assert f"kept graph installed from {ORIGINAL}" in r.out
    r = run_cli("maps", "install-first", "--spec", spec, env=env)
    assert r.code == 0 and r.out.startswith(f"kept graph exists: {maps / 'room.posegraph'}")
    r = run_cli("maps", "list", "--spec", spec, "--json", env=env)
    doc = json.loads(r.out)
    assert r.code == 0 and len(doc["versions"]) == 1 and doc["versions"][0]["why"] == "first map"
    assert doc["versions"][0]["problems"] == [] and doc["versions"][0]["identity"].startswith(ORIGINAL)
    assert {"room_live.png", "room_live.pgm"} <= set(doc["versions"][0]["files"])  # live_formats [pgm, png]
    r = run_cli("maps", "list", "--spec", spec, env={**env, "COLUMNS": "200"})
    assert r.code == 0 and "first map" in r.out and "ok" in r.out
    r = run_cli("maps", "verify", "--spec", spec, env=env)
    assert r.code == 0 and "1 version(s) checked against their manifests: ok" in r.out


def test_install_first_missing_first_map(tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    spec = write_spec(tmp_path / "robot.yaml", maps)
    r = run_cli("maps", "install-first", "--spec", spec)
    assert r.code == 2 and "no first map: room_20260928.posegraph is missing" in r.err
    assert "Traceback" not in r.err


def _first_then_a_save(maps: Path, *, graph: int, seed: int) -> Version:
    """Install the first map, save once after it; return the first version."""
    s = make_store(maps, live_formats=("pgm", "png"))
    s.install_first(ORIGINAL)
    first = s.kept_version()
    assert first is not None
    save(s, graph=graph, seed=seed)
    return first


def test_verify_finds_a_flipped_byte_and_restore_refuses(robot: tuple[Path, Path, dict[str, str]]) -> None:
    maps, spec, env = robot
    first = _first_then_a_save(maps, graph=41_000, seed=2)
    victim = first.path / "room.data"
    victim.chmod(0o644)
    raw = bytearray(victim.read_bytes())
    raw[100] ^= 0xFF
    victim.write_bytes(bytes(raw))
    r = run_cli("maps", "verify", "--spec", spec, "--json", env=env)
    assert r.code == 1
    problems = json.loads(r.out)["problems"]
    assert problems == [
        {"where": f"history/{first.stamp}/room.data", "kind": "corrupt", "detail": problems[0]["detail"]}
    ]
    r = run_cli("maps", "restore", first.stamp, "--spec", spec, env=env)
    assert r.code == 2 and "fails verification" in r.err


def test_restore_prints_checksums_and_refuses_while_navigating(robot: tuple[Path, Path, dict[str, str]]) -> None:
    maps, spec, env = robot
    first = _first_then_a_save(maps, graph=45_000, seed=3)
    on = maps.parent / "on"
    on.mkdir()
    active = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(on, active=True))}
    r = run_cli("maps", "restore", first.stamp, "--spec", spec, env=active)
    assert r.code == 2 and "rosorin-nav is active" in r.err and "sudo systemctl stop rosorin-nav" in r.err
    r = run_cli("maps", "restore", first.stamp, "--spec", spec, env=env)
    assert r.code == 0, r.err
    assert f"restored {first.stamp} as the kept map" in r.out
    lines = r.out.splitlines()
    header = next(i for i, ln in enumerate(lines) if ln.startswith("file "))
    assert lines[header - 1].startswith("sha256 (first 12 hex digits) of the kept files now and in the manifest")
    assert lines[header].split() == ["file", "kept", "now", first.stamp, "check"]
    line = next(ln for ln in lines if ln.startswith("room.posegraph"))
    digest = sha256(maps / f"{ORIGINAL}.posegraph")[:12]
    assert line.split()[1:] == [digest, digest, "equal"]
    # the columns line up under their heads
    assert line.index(digest) == lines[header].index("kept now")
    assert line.index(digest, line.index(digest) + 1) == lines[header].index(first.stamp)
    assert line.index("equal") == lines[header].index("check")
    assert sha256(maps / "room.posegraph") == sha256(maps / f"{ORIGINAL}.posegraph")


def test_commit_remap_warns_about_mask_and_home_pose(robot: tuple[Path, Path, dict[str, str]]) -> None:
    maps, spec, env = robot
    assert run_cli("maps", "install-first", "--spec", spec, env=env).code == 0
    mask = maps / "room_live_keepout.yaml"
    mask.write_text("image: room_live_keepout.pgm\n")
    (maps / "home_pose.json").write_text("{}\n")
    r = run_cli("maps", "stamp", mask, maps / "home_pose.json", "--spec", spec, env=env)
    assert r.code == 0 and "stamped as made for room_20260928@" in r.out
    remap = maps.parent / "remap"
    remap.mkdir()
    (remap / "fresh.posegraph").write_bytes(graph_bytes(30_000, 9))
    (remap / "fresh.data").write_bytes(graph_bytes(4_000, 10))
    write_image(remap / "fresh")
    r = run_cli("maps", "commit-remap", remap, "--spec", spec, env=env)
    assert r.code == 0, r.err
    assert "identity fresh@" in r.out
    assert f"{mask} was made for room_20260928@" in r.err and "no longer fits" in r.err
    r = run_cli("maps", "stamp", "--check", mask, "--spec", spec, env=env)
    assert r.code == 1 and "made for map room_20260928@" in r.err
    assert len(make_store(maps).versions()) == 2


def test_export_import_round_trip(robot: tuple[Path, Path, dict[str, str]], tmp_path: Path) -> None:
    maps, spec, env = robot
    s = make_store(maps, live_formats=("pgm", "png"))
    s.install_first(ORIGINAL)
    for i in range(3):
        save(s, graph=41_000 + i, seed=i)
    (maps / "home_pose.json").write_text('{"x": 1.0}\n')
    s.stamp_identity(maps / "home_pose.json")
    bundle = tmp_path / "backup.tar"
    r = run_cli("maps", "export", "-o", bundle, "--spec", spec, "--json", env=env)
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert len(doc["versions"]) == 4 and "home_pose.json" in doc["extras"] and f"{ORIGINAL}.posegraph" in doc["extras"]
    with tarfile.open(bundle) as tar:
        names = tar.getnames()
        assert "mapkeeper-bundle.json" in names and f"history/{doc['kept']}/manifest.json" in names
    # a fresh robot: empty maps folder
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    spec2 = write_spec(tmp_path / "fresh.yaml", fresh)
    r = run_cli("maps", "import", bundle, "--spec", spec2, env=env)
    assert r.code == 0, r.err
    assert sha256(fresh / "room.posegraph") == sha256(maps / "room.posegraph")
    assert sha256(fresh / f"{ORIGINAL}.posegraph") == sha256(maps / f"{ORIGINAL}.posegraph")
    f = make_store(fresh)
    assert f.kept_version().stamp == doc["kept"] and f.verify() == []  # type: ignore[union-attr]
    assert f.check_identity(fresh / "home_pose.json") == s.identity()
    # the store keeps a map now: a second import needs --replace; identical versions are skipped
    r = run_cli("maps", "import", bundle, "--spec", spec2, env=env)
    assert r.code == 2 and "--replace" in r.err
    r = run_cli("maps", "import", bundle, "--spec", spec2, "--replace", "--json", env=env)
    assert r.code == 0, r.err
    assert json.loads(r.out)["added"] == [] and len(json.loads(r.out)["skipped"]) == 4


def test_import_refuses_a_tampered_bundle_and_changes_nothing(
    robot: tuple[Path, Path, dict[str, str]], tmp_path: Path
) -> None:
    maps, spec, env = robot
    s = make_store(maps)
    s.install_first(ORIGINAL)
    bundle = tmp_path / "backup.tar"
    assert run_cli("maps", "export", "-o", bundle, "--spec", spec, env=env).code == 0
    raw = bytearray(bundle.read_bytes())
    graph = graph_bytes(40_000, 1)
    at = raw.find(graph[:64])
    assert at > 0
    raw[at + 1000] ^= 0x01  # one flipped bit inside the stored graph
    bad = tmp_path / "bad.tar"
    bad.write_bytes(bytes(raw))
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    spec2 = write_spec(tmp_path / "fresh.yaml", fresh)
    r = run_cli("maps", "import", bad, "--spec", spec2, env=env)
    assert r.code == 2 and "refusing the bundle, nothing was changed" in r.err and "corrupt" in r.err
    assert not (fresh / "room.posegraph").exists() and not (fresh / f"{ORIGINAL}.posegraph").exists()
    assert make_store(fresh).versions() == []


def test_maps_dir_overrides_the_specs_directory(tmp_path: Path) -> None:
    """`--maps-dir` points the store commands at a copy of a robot's store (as `supervise` does)."""
    r = run_cli("maps", "list", "--spec", REPO / "specs" / "rosorin.yaml", "--maps-dir", tmp_path, "--json")
    assert r.code == 0, r.err
    assert str(tmp_path.resolve()) in r.out


@pytest.mark.parametrize("verb", ["list", "verify"])
@pytest.mark.parametrize("kind", ["missing", "file"])
def test_a_store_that_is_not_there_is_bad_input_naming_the_path(verb: str, kind: str, tmp_path: Path) -> None:
    """Issue 13.4: a mistyped --maps-dir answered "0 version(s) checked: ok" with exit 0."""
    where = tmp_path / "nonexistent"
    if kind == "file":
        where.write_text("not a folder\n", encoding="utf-8")
    spec = REPO / "specs" / "rosorin.yaml"
    r = run_cli("maps", verb, "--spec", spec, "--maps-dir", where)
    assert r.code == 2, r.out + r.err
    assert f"{where}: no map store here" in r.err and "--maps-dir" in r.err
    assert ("is a file" in r.err) == (kind == "file")
    assert "ok" not in r.out and "Traceback" not in r.err
    r = run_cli("maps", verb, "--spec", write_spec(tmp_path / "robot.yaml", where), "--json")
    assert r.code == 2
    [error] = json.loads(r.out)["errors"]
    assert error["file"] == str(where) and "maps.directory of" in error["message"]


@pytest.mark.parametrize("columns", [80, 60, 40, 20])
def test_list_never_cuts_a_stamp(robot: tuple[Path, Path, dict[str, str]], columns: int) -> None:
    """Issue 13.6: on an 80-column terminal the table cut the stamp that `maps restore STAMP` needs."""
    maps, spec, env = robot
    _first_then_a_save(maps, graph=41_000, seed=2)
    versions = make_store(maps).versions()
    r = run_cli("maps", "list", "--spec", spec, env={**env, "COLUMNS": str(columns)})
    assert r.code == 0, r.err
    words = [ln.split() for ln in r.out.splitlines()]
    for v in versions:
        assert any(v.stamp in w for w in words), f"{v.stamp} whole on a line at {columns} columns:\n{r.out}"
        assert any(v.identity in w for w in words), "nothing else is cut either"
    assert "…" not in r.out


def test_list_into_a_closed_pipe_ends_quietly(robot: tuple[Path, Path, dict[str, str]]) -> None:
    """The table is drawn by rich, which turns a broken pipe into its own exit 1 unless the CLI's boundary gets it."""
    maps, spec, env = robot
    _first_then_a_save(maps, graph=41_000, seed=2)
    for columns in ("200", "40"):  # the rich table, and the records that replace it on a narrow terminal
        r = run_cli_into_closed_pipe("maps", "list", "--spec", spec, env={**env, "COLUMNS": columns})
        assert r.code == 141 and "Traceback" not in r.err and "Exception ignored" not in r.err, r.err
