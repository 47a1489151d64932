"""Fuzz of bundle import (issue 14, "A fuzz suite that keeps it so"; the store's part).

Every case starts from a bundle `maps export` really wrote and breaks it: hostile values, names and
shapes in the index and the manifests (names reaching outside, with the outside file's real sha256),
or truncated, flipped and inflated tar bytes. It runs `mapkeeper maps import` through the CLI's own
entry point into a copy of a store (one that keeps a map, or an empty one), then `maps verify`.

Each case must end with exit 0, 1 or 2 and no traceback (exit 2: one `error:` line); on failure nothing
may change, in the store or outside it (a private file beside the store keeps its mode, owner, links
and content); and whenever `verify` says ok, the kept map must be whole, checked here independently of
the store's code: ``current`` is ``checkout/<stamp>``, and every file of that version's manifest is at
its kept name, a link resolving inside the store, with the manifest's sha256.

Cases run in forked children with a deadline and a memory limit (as tests/fuzz/test_fuzz_maps.py) and
are derandomized: FUZZ_EXAMPLES per test, three tests (see README).
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import io
import json
import os
import shutil
import subprocess
import tarfile
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from tests.fuzz.forked import in_child, run_cli_here
from tests.store.bundlekit import exported, snapshot_tree
from tests.store.storekit import ORIGINAL, fake_systemctl, make_store, write_first_map, write_spec

pytestmark = pytest.mark.fuzz

CASE_DEADLINE_S = 60.0  # a case imports and verifies a small store: a few seconds at most, even under load
FUZZ_EXAMPLES = int(os.environ.get("MAPKEEPER_FUZZ_EXAMPLES", "100"))
FUZZ = settings(
    max_examples=FUZZ_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.function_scoped_fixture],
)
INDEX = "mapkeeper-bundle.json"


class Base:
    """Made once: the exported bundle, two settled target stores (keeping a map, empty) and a spec."""

    def __init__(self, tmp: Path) -> None:
        ex = exported(tmp / "src")  # a first map + one save, exported
        self.bundle = ex.bundle.read_bytes()
        self.kept_stamp = ex.kept
        self.stamps = sorted(v.stamp for v in ex.store.versions())
        ex.store.close()
        self.targets = {"keeping": tmp / "keeping", "empty": tmp / "empty"}
        for name, root in self.targets.items():
            root.mkdir()
            s = make_store(root, live_formats=("pgm", "png"))
            if name == "keeping":
                write_first_map(root, graph=30_000)
                assert s.install_first(ORIGINAL)
            with s.writer("settle"):
                pass
            s.close()
        self.spec = write_spec(tmp / "robot.yaml", tmp / "keeping")
        self.systemctl = fake_systemctl(tmp, active=False)


@pytest.fixture(scope="module")
def base() -> Iterator[Base]:
    tmp_path = Path(tempfile.mkdtemp(prefix="mk-fuzz-bundle-"))
    (tmp_path / "src").mkdir()
    try:
        yield Base(tmp_path)
    finally:
        shutil.rmtree(tmp_path, ignore_errors=True)


# --- one case ------------------------------------------------------------------------------------


def kept_whole(maps: Path) -> bool:
    """The kept map is whole, judged without the store's code (see the module docstring)."""
    current = maps / ".mapkeeper" / "current"
    if not current.is_symlink():
        return False
    target = str(current.readlink())
    stamp = target.removeprefix("checkout/")
    if target != f"checkout/{stamp}" or "/" in stamp or stamp in ("", ".", ".."):
        return False
    try:
        files = json.loads((maps / "history" / stamp / "manifest.json").read_text())["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    real = maps.resolve()
    for name, entry in files.items():
        p = maps / name
        if not p.is_symlink() or not p.is_file() or real not in p.resolve().parents:
            return False
        if hashlib.sha256(p.read_bytes()).hexdigest() != entry["sha256"]:
            return False
    return True


def _case(base: Base, target: str, bundle: bytes, mutate: Any) -> list[tuple[str, int]]:
    with tempfile.TemporaryDirectory(prefix="mk-fuzz-case-") as tmp:
        t = Path(tmp)
        maps = t / "maps"
        subprocess.run(["cp", "-a", str(base.targets[target]), str(maps)], check=True)  # keeps hard links
        outside = t / "outside"
        outside.mkdir()
        secret = outside / "secret"
        secret.write_bytes(b"private\n")
        secret.chmod(0o600)
        data = mutate(bundle, secret, maps)
        (t / "b.tar").write_bytes(data)
        before = snapshot_tree(maps, outside)
        os.environ["MAPKEEPER_SYSTEMCTL"] = str(base.systemctl)
        args = ["maps", "import", str(t / "b.tar"), "--spec", str(base.spec), "--maps-dir", str(maps)]
        code, _, err = run_cli_here([*args, *(["--replace"] if target == "keeping" else [])])
        assert code in (0, 1, 2), (code, err)
        assert "Traceback" not in err, err
        if code == 2:
            lines = [ln for ln in err.strip().splitlines() if not ln.startswith("warning: ")]
            assert len(lines) == 1 and lines[0].startswith("error: "), err
        if code != 0:
            assert snapshot_tree(maps, outside) == before, "a failed import changed something"
        assert snapshot_tree(outside) == {k: v for k, v in before.items() if k.startswith(str(outside))}
        assert secret.read_bytes() == b"private\n"
        vcode, vout, verr = run_cli_here(
            ["maps", "verify", "--spec", str(base.spec), "--maps-dir", str(maps), "--json"]
        )
        assert vcode in (0, 1) and "Traceback" not in verr, (vcode, verr)
        doc = json.loads(vout)
        has_versions = bool(doc["versions"])
        if doc["ok"] and has_versions:
            assert kept_whole(maps), "verify says ok, but the kept map is not whole"
        return [("import", code), ("verify", vcode)]


def run_case(base: Base, target: str, bundle: bytes, mutate: Any) -> None:
    results = in_child(lambda: _case(base, target, bundle, mutate), deadline_s=CASE_DEADLINE_S)
    assert isinstance(results, list)
    for name, code in results:
        event(f"{name}: exit {code}")


# --- mutations -----------------------------------------------------------------------------------

HOSTILE_NAMES = [
    "OUTSIDE-ABS", "OUTSIDE-REL", "../../x", "..", ".", "", "a/b", "/etc/passwd", "room.posegraph", ".mapkeeper",
    "history", "quarantine", "manifest.json", "x\x00y", "x\ry", "x\n", "\u202eroom", "a" * 300, "room.data",
    "room_live.yaml", "-rf", "~", "$(id)",
]  # fmt: skip
LEAVES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=30),
    st.sampled_from(HOSTILE_NAMES),
    st.just("0" * 64),
)
JSON_VALUES = st.recursive(
    LEAVES, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=8), c, max_size=3), max_leaves=8
)
INDEX_KEYS = ["format", "kept", "extras", "versions", "identity", "spec_hash", "created", "source", "other"]
MANIFEST_KEYS = ["format", "stamp", "seq", "files", "why", "identity", "previous", "created", "note", "driven_m"]


def _name(token: str, secret: Path, maps: Path) -> str:
    if token == "OUTSIDE-ABS":
        return str(secret)
    if token == "OUTSIDE-REL":  # from the version's staging folder inside .mapkeeper/import-*/history/<stamp>
        return os.path.relpath(secret, maps / ".mapkeeper" / "import-x" / "history" / "s")
    return token


def _rewrite(bundle: bytes, member: str, change: Any, add: dict[str, bytes] | None = None) -> bytes:
    out = io.BytesIO()
    with (
        tarfile.open(fileobj=io.BytesIO(bundle)) as tin,
        tarfile.open(fileobj=out, mode="w", format=tarfile.PAX_FORMAT) as tout,
    ):
        for m in tin.getmembers():
            if not m.isfile():
                tout.addfile(m)
                continue
            fh = tin.extractfile(m)
            assert fh is not None
            data = fh.read()
            if m.name == member:
                data = change(data)
            info = tarfile.TarInfo(m.name)
            info.size, info.mode = len(data), m.mode
            tout.addfile(info, io.BytesIO(data))
        for name, data in (add or {}).items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            with contextlib.suppress(ValueError, UnicodeError):
                tout.addfile(info, io.BytesIO(data))
    return out.getvalue()


@st.composite
def json_mutations(draw: st.DrawFn, base_stamps: list[str]) -> Any:
    """A mutation of the index or of one manifest: a key set, deleted, the whole document, a file entry."""
    which = draw(st.sampled_from([INDEX, *(f"history/{s}/manifest.json" for s in base_stamps)]))
    keys = INDEX_KEYS if which == INDEX else MANIFEST_KEYS
    op = draw(st.sampled_from(["set", "del", "whole", "entry", "raw"]))
    key = draw(st.sampled_from(keys))
    value = draw(JSON_VALUES)
    token = draw(st.sampled_from(HOSTILE_NAMES))
    real_sha = draw(st.booleans())
    raw = draw(st.one_of(st.binary(max_size=200), st.just(b"[" * 20000), st.just(b'{"a": ' * 5000)))
    add_member = draw(st.booleans())

    def mutate(bundle: bytes, secret: Path, maps: Path) -> bytes:
        name = _name(token, secret, maps)

        def change(data: bytes) -> bytes:
            if op == "raw":
                return raw
            doc = json.loads(data)
            if op == "set":
                doc[key] = value
            elif op == "del":
                doc.pop(key, None)
            elif op == "whole":
                doc = value
            else:
                sha = hashlib.sha256(secret.read_bytes()).hexdigest() if real_sha else "0" * 64
                field = "extras" if which == INDEX else "files"
                doc[field][name] = {"sha256": sha, "size": secret.stat().st_size}
            return json.dumps(doc, allow_nan=True).encode("utf-8", "surrogatepass")

        folder = "extras" if which == INDEX else which.rsplit("/", 1)[0]
        add = {f"{folder}/{name}": secret.read_bytes()} if add_member and op == "entry" else None
        return _rewrite(bundle, which, change, add)

    return mutate


@st.composite
def byte_mutations(draw: st.DrawFn) -> Any:
    """Truncated, flipped or inflated tar bytes (and gzip of them, cut short)."""
    op = draw(st.sampled_from(["truncate", "flip", "insert", "append", "gzip-cut", "huge-member", "dup-member"]))
    where = draw(st.floats(min_value=0.0, max_value=1.0))
    junk = draw(st.binary(min_size=1, max_size=600))
    flips = draw(st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=12))
    size = draw(st.sampled_from([1 << 20, 1 << 34, 1 << 40, 1 << 62, 10**20]))

    def mutate(bundle: bytes, secret: Path, maps: Path) -> bytes:
        n = len(bundle)
        at = int(where * n)
        if op == "truncate":
            return bundle[:at]
        if op == "flip":
            b = bytearray(bundle)
            for pos, val in flips:
                b[min(n - 1, int(pos * n))] = val
            return bytes(b)
        if op == "insert":
            return bundle[:at] + junk + bundle[at:]
        if op == "append":
            return bundle + junk
        if op == "gzip-cut":
            z = gzip.compress(bundle)
            return z[: max(1, int(where * len(z)))]
        if op == "huge-member":
            info = tarfile.TarInfo("extras/huge")
            with contextlib.suppress(ValueError):
                info.size = size
                return bundle[: n - 1024 * 2] + info.tobuf(tarfile.PAX_FORMAT) + junk
            return bundle
        with tarfile.open(fileobj=io.BytesIO(bundle)) as tin:  # a member twice (the second differs)
            m = next(x for x in tin.getmembers() if x.isfile())
        return _rewrite(bundle, "", lambda d: d, add={m.name: junk})

    return mutate


@st.composite
def name_mutations(draw: st.DrawFn) -> Any:
    """Members with hostile names, links and types added to a good bundle."""
    token = draw(st.sampled_from(HOSTILE_NAMES))
    top = draw(st.sampled_from(["", "history/", "extras/", "history/20990101_000000/"]))
    kind = draw(st.sampled_from([tarfile.REGTYPE, tarfile.SYMTYPE, tarfile.LNKTYPE, tarfile.FIFOTYPE, tarfile.DIRTYPE]))
    link = draw(st.sampled_from(HOSTILE_NAMES))

    def mutate(bundle: bytes, secret: Path, maps: Path) -> bytes:
        out = io.BytesIO()
        with tarfile.open(fileobj=io.BytesIO(bundle)) as tin, tarfile.open(fileobj=out, mode="w") as tout:
            for m in tin.getmembers():
                tout.addfile(m, tin.extractfile(m) if m.isfile() else None)
            info = tarfile.TarInfo(top + _name(token, secret, maps))
            info.type = kind
            info.linkname = _name(link, secret, maps)
            data = secret.read_bytes() if kind == tarfile.REGTYPE else b""
            info.size = len(data)
            with contextlib.suppress(ValueError, UnicodeError):
                tout.addfile(info, io.BytesIO(data))
        return out.getvalue()

    return mutate


TARGETS = st.sampled_from(["keeping", "empty"])


@FUZZ
@given(target=TARGETS, data=st.data())
def test_hostile_index_and_manifests(base: Base, target: str, data: st.DataObject) -> None:
    run_case(base, target, base.bundle, data.draw(json_mutations(base.stamps)))


@FUZZ
@given(target=TARGETS, mutate=byte_mutations())
def test_truncated_flipped_inflated_bundles(base: Base, target: str, mutate: Any) -> None:
    run_case(base, target, base.bundle, mutate)


@FUZZ
@given(target=TARGETS, mutate=name_mutations())
def test_hostile_member_names_links_and_types(base: Base, target: str, mutate: Any) -> None:
    run_case(base, target, base.bundle, mutate)
