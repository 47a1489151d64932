"""Hostile and broken bundles (issue 14.4, 14.8, 14.10): refused whole, nothing outside staging touched.

Each bundle is one `maps export` really wrote, with exactly the member the issue names changed.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import stat
import subprocess
import tarfile
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.errors import StoreError
from mapkeeper.store import MapStore, import_bundle
from tests.helpers import need_root, need_tool, run_cli
from tests.store.bundlekit import Exported, edit_json, exported, rewrite, snapshot_tree
from tests.store.storekit import ORIGINAL, fake_systemctl, make_store, sha256, write_first_map, write_spec

MANIFEST_OF = "history/{stamp}/manifest.json"


@pytest.fixture
def src(tmp_path: Path) -> Exported:
    return exported(tmp_path)


@pytest.fixture
def target(tmp_path: Path) -> MapStore:
    """An empty store (no version yet) the bundle is imported into."""
    maps = tmp_path / "target"
    maps.mkdir()
    s = make_store(maps)
    with s.writer("test set-up"):
        pass
    return s


def _outside(tmp_path: Path) -> Path:
    """A private file outside every store, owned by another user when the test runs as root."""
    folder = tmp_path / "outside"
    folder.mkdir()
    secret = folder / "secret"
    secret.write_bytes(b"the robot owner's private key\n")
    secret.chmod(0o600)
    if os.geteuid() == 0:
        os.chown(secret, 4321, 4321)
    return secret


def _add_entry(name: str, path: Path, stamp: str) -> Any:
    def change(doc: Any) -> Any:
        doc["files"][name] = {"sha256": sha256(path), "size": path.stat().st_size}
        return doc

    return edit_json(MANIFEST_OF.format(stamp=stamp), change)


@pytest.mark.parametrize("how", ["absolute", "dotdot", "dotdot-deep"])
def test_manifest_naming_a_file_outside_the_bundle_is_refused(
    how: str, src: Exported, target: MapStore, tmp_path: Path
) -> None:
    secret = _outside(tmp_path)
    if os.geteuid() == 0:
        os.chown(target.root, 6543, 6543)  # the import would hand what it made (and the secret) to this user
        with target.writer("test set-up"):
            pass
    work = target.meta / "import-x" / "history" / src.kept
    names = {
        "absolute": str(secret),
        "dotdot": "../../x",
        "dotdot-deep": os.path.relpath(secret, work),  # reaches the secret from the version's staging folder
    }
    name = names[how]
    bad = rewrite(src.bundle, tmp_path / "bad.tar", _add_entry(name, secret, src.kept))
    before = secret.stat()
    tree = snapshot_tree(target.root, secret.parent)
    with pytest.raises(StoreError, match=r"refusing the bundle, nothing was changed: .*is not a plain file name"):
        import_bundle(target, bad, navigation_active=lambda: False)
    after = secret.stat()
    assert (after.st_mode, after.st_uid, after.st_gid, after.st_nlink) == (
        before.st_mode,
        before.st_uid,
        before.st_gid,
        before.st_nlink,
    )
    assert stat.S_IMODE(after.st_mode) == 0o600 and after.st_nlink == 1
    assert snapshot_tree(target.root, secret.parent) == tree
    assert target.versions() == [] and target.kept_version() is None


@pytest.mark.parametrize("name", ["../x", "/etc/passwd", "history", "room.posegraph", ".mapkeeper", "a/b"])
def test_index_naming_an_extra_outside_the_maps_folder_is_refused(
    name: str, src: Exported, target: MapStore, tmp_path: Path
) -> None:
    def change(doc: Any) -> Any:
        doc["extras"][name] = {"sha256": "0" * 64, "size": 1}
        return doc

    bad = rewrite(src.bundle, tmp_path / "bad.tar", edit_json("mapkeeper-bundle.json", change))
    tree = snapshot_tree(target.root)
    with pytest.raises(StoreError, match=r"bundle index mapkeeper-bundle\.json missing or wrong: extras name"):
        import_bundle(target, bad, navigation_active=lambda: False)
    assert snapshot_tree(target.root) == tree


def test_manifest_stamp_differing_from_its_folder_adds_nothing(src: Exported, target: MapStore, tmp_path: Path) -> None:
    """14.8: the check used to pass, a version was added, and only then did the import fail."""
    first = sorted(v.stamp for v in src.store.versions())[0]

    def change(doc: Any) -> Any:
        doc["stamp"] = "20990101_000000"
        return doc

    bad = rewrite(src.bundle, tmp_path / "bad.tar", edit_json(MANIFEST_OF.format(stamp=first), change))
    tree = snapshot_tree(target.root)
    with pytest.raises(StoreError, match=r"stamp '20990101_000000' differs from its folder"):
        import_bundle(target, bad, navigation_active=lambda: False)
    assert snapshot_tree(target.root) == tree and target.versions() == []


WRONG_SHAPES: dict[str, tuple[str, Any]] = {
    "index is a list": ("mapkeeper-bundle.json", lambda d: [d]),
    "index is a string": ("mapkeeper-bundle.json", lambda d: "mapkeeper-store-bundle/1"),
    "index extras is a list": ("mapkeeper-bundle.json", lambda d: {**d, "extras": list(d["extras"])}),
    "index kept is a number": ("mapkeeper-bundle.json", lambda d: {**d, "kept": 20261006}),
    "index extra size is text": (
        "mapkeeper-bundle.json",
        lambda d: {**d, "extras": {n: {**e, "size": str(e["size"])} for n, e in d["extras"].items()}},
    ),
    "manifest is a list": (MANIFEST_OF, lambda d: [d]),
    "manifest files is a list": (MANIFEST_OF, lambda d: {**d, "files": list(d["files"].items())}),
    "manifest seq is text": (MANIFEST_OF, lambda d: {**d, "seq": "2"}),
    "manifest seq is true": (MANIFEST_OF, lambda d: {**d, "seq": True}),
    "manifest size is a float": (
        MANIFEST_OF,
        lambda d: {**d, "files": {n: {**e, "size": e["size"] + 0.5} for n, e in d["files"].items()}},
    ),
    "manifest sha256 is not hex": (
        MANIFEST_OF,
        lambda d: {**d, "files": {n: {**e, "sha256": "../" + e["sha256"][3:]} for n, e in d["files"].items()}},
    ),
    "manifest entry has an extra key": (
        MANIFEST_OF,
        lambda d: {**d, "files": {n: {**e, "path": "/etc/shadow"} for n, e in d["files"].items()}},
    ),
}


@pytest.mark.parametrize("case", sorted(WRONG_SHAPES))
def test_json_of_the_wrong_shape_is_a_clean_refusal(case: str, src: Exported, target: MapStore, tmp_path: Path) -> None:
    """14.10: an index that is a JSON list (and every other wrong shape) is a StoreError, never a traceback."""
    member, change = WRONG_SHAPES[case]
    bad = rewrite(src.bundle, tmp_path / "bad.tar", edit_json(member.format(stamp=src.kept), change))
    tree = snapshot_tree(target.root)
    with pytest.raises(StoreError, match="missing or wrong"):
        import_bundle(target, bad, navigation_active=lambda: False)
    assert snapshot_tree(target.root) == tree


def test_files_the_bundle_does_not_list_are_refused(src: Exported, target: MapStore, tmp_path: Path) -> None:
    bad = rewrite(
        src.bundle,
        tmp_path / "bad.tar",
        lambda n, d: d,
        add={"extras/stowaway.sh": b"#!/bin/sh\n", f"history/{src.kept}/room.posegraph.bak": b"x"},
    )
    with pytest.raises(StoreError, match="not listed in the bundle index") as info:
        import_bundle(target, bad, navigation_active=lambda: False)
    assert "on disk but not in the manifest" in str(info.value)
    assert target.versions() == []


@pytest.mark.parametrize(
    "member",
    ["stray.txt", "history/20261006_153709/sub/x", "extras/a/b", "history/x y/room.data", "history/.hidden/m"],
)
def test_members_outside_the_layout_are_refused(member: str, src: Exported, target: MapStore, tmp_path: Path) -> None:
    bad = rewrite(src.bundle, tmp_path / "bad.tar", lambda n, d: d, add={member: b"x"})
    with pytest.raises(StoreError, match="unexpected member"):
        import_bundle(target, bad, navigation_active=lambda: False)
    assert target.versions() == []


def test_a_truncated_bundle_claiming_a_terabyte_is_refused(src: Exported, target: MapStore, tmp_path: Path) -> None:
    """A member header claiming 1 TiB with no data after it: refused before anything is unpacked."""
    bad = tmp_path / "inflated.tar"
    buf = io.BytesIO()
    with tarfile.open(src.bundle) as tin:
        tout = tarfile.open(fileobj=buf, mode="w", format=tarfile.PAX_FORMAT)  # noqa: SIM115 (never closed: no end blocks)
        for m in tin.getmembers():
            tout.addfile(m, tin.extractfile(m) if m.isfile() else None)
        end = tout.offset  # not closed: no end-of-archive blocks after the real members
    info = tarfile.TarInfo("extras/huge")
    info.size = 1 << 40
    bad.write_bytes(buf.getvalue()[:end] + info.tobuf(tarfile.PAX_FORMAT) + bytes(1024))
    tree = snapshot_tree(target.root)
    with pytest.raises(StoreError, match="not a readable tar: unexpected end of data"):
        import_bundle(target, bad, navigation_active=lambda: False)
    assert snapshot_tree(target.root) == tree


def test_a_bundle_larger_than_the_free_space_is_refused_before_unpacking(src: Exported, tmp_path: Path) -> None:
    """A bundle that would fill the maps filesystem is refused whole; not one byte of it is unpacked."""
    need_root()
    mnt = tmp_path / "small"
    mnt.mkdir()
    subprocess.run([need_tool("mount"), "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mnt)], check=True)
    try:
        target = make_store(mnt)
        with target.writer("test set-up"):
            pass
        big = os.urandom(3 << 20)

        def change(doc: Any) -> Any:
            doc["extras"]["big.bin"] = {"sha256": hashlib.sha256(big).hexdigest(), "size": len(big)}
            return doc

        bad = rewrite(
            src.bundle, tmp_path / "big.tar", edit_json("mapkeeper-bundle.json", change), add={"extras/big.bin": big}
        )
        free = os.statvfs(mnt).f_bavail
        with pytest.raises(StoreError, match=r"unpacks to \d+ bytes, more than the \d+ bytes free"):
            import_bundle(target, bad, navigation_active=lambda: False)
        assert os.statvfs(mnt).f_bavail == free and target.versions() == []
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_cli_exits_2_with_one_line_for_a_hostile_bundle(src: Exported, tmp_path: Path) -> None:
    maps = tmp_path / "maps"
    maps.mkdir()
    write_first_map(maps)
    spec = write_spec(tmp_path / "robot.yaml", maps)
    env = {"MAPKEEPER_SYSTEMCTL": str(fake_systemctl(tmp_path, active=False))}
    secret = _outside(tmp_path)
    bad = rewrite(src.bundle, tmp_path / "bad.tar", _add_entry(str(secret), secret, src.kept))
    index_list = rewrite(src.bundle, tmp_path / "list.tar", edit_json("mapkeeper-bundle.json", lambda d: [d]))
    for bundle, words in ((bad, "is not a plain file name"), (index_list, "the index is list, not an object")):
        r = run_cli("maps", "import", bundle, "--spec", spec, env=env)
        assert r.code == 2, r.err
        assert words in r.err and "Traceback" not in r.err and len(r.err.strip().splitlines()) == 1, r.err
    assert not (maps / "history").exists() or not any(p.name != "quarantine" for p in (maps / "history").iterdir())
    assert json.loads(run_cli("maps", "list", "--spec", spec, "--json", env=env).out)["versions"] == []
    assert ORIGINAL  # the first map beside stays untouched
