"""`mapkeeper maps report` as a real process: the page, --json, --from-bundle, bad input (exit 2, nothing written)."""

from __future__ import annotations

import io
import json
import os
import tarfile
from pathlib import Path

import pytest

from tests.helpers import run_cli
from tests.report.conftest import History


def tree(root: Path) -> dict[str, tuple[int, int]]:
    """Every path below ``root`` with its size and mtime: what a reader must leave as it was."""
    out: dict[str, tuple[int, int]] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            st = p.lstat()
            out[str(p.relative_to(root))] = (st.st_size, st.st_mtime_ns)
    return out


def test_the_page_and_the_json_from_a_maps_folder(history: History, tmp_path: Path) -> None:
    before = tree(history.store.root)
    out = tmp_path / "new" / "folder" / "report.html"
    r = run_cli("maps", "report", "--spec", history.spec, "-o", out)
    assert r.code == 0, r.err
    assert r.out.startswith(f"wrote {out} (") and "5 version(s), 1 refused save(s), store ok" in r.out
    assert "room_live_keepout.yaml was made for room_20260928@" in r.err and "not for the kept map" in r.err
    html = out.read_text(encoding="utf-8")
    assert html.startswith("<!DOCTYPE html>") and "rosorin: map history" in html
    assert html.count('class="row version') == 5
    r = run_cli("maps", "report", "--spec", history.spec, "--json")
    assert r.code == 0, r.err
    doc = json.loads(r.out)  # exactly one document on stdout
    listed = json.loads(run_cli("maps", "list", "--spec", history.spec, "--json").out)
    assert [v["stamp"] for v in doc["versions"]] == [v["stamp"] for v in listed["versions"]]
    assert doc["quarantine"][0]["reason"] == "graph grew too much"
    assert doc["stale"] == ["room_live_keepout.yaml", "home_pose.json"]
    assert tree(history.store.root) == before, "the report only reads the store"


def test_from_a_bundle_without_restoring_it(history: History, tmp_path: Path) -> None:
    bundle = tmp_path / "backup" / "maps.tar"
    assert run_cli("maps", "export", "--spec", history.spec, "-o", bundle).code == 0
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = {"TMPDIR": str(temp)}
    before = tree(history.store.root)
    out = bundle.with_name("report.html")
    r = run_cli("maps", "report", "--spec", history.spec, "--from-bundle", bundle, "-o", out, "--json", env=env)
    assert r.code == 0, r.err
    doc = json.loads(r.out)
    assert doc["state"]["source"] == "bundle" and doc["state"]["root"] == str(bundle)
    assert doc["state"]["bundle"]["kept"] == history.saves[-1].stamp
    assert doc["state"]["free_bytes"] is None and doc["state"]["lock_holder"] is None
    assert [v["stamp"] for v in doc["versions"]] == [v.stamp for v in history.store.versions()]
    assert all(v["verified"] for v in doc["versions"]) and doc["quarantine"] == []
    assert doc["stale"] == ["room_live_keepout.yaml", "home_pose.json"], "the extras travel in the bundle"
    html = out.read_text(encoding="utf-8")
    assert "backup bundle" in html and "carries the versions only" in html and html.count('class="thumb"') == 5
    assert list(temp.iterdir()) == [], "the temporary folder is gone"
    assert sorted(p.name for p in bundle.parent.iterdir()) == ["maps.tar", "report.html"]
    assert tree(history.store.root) == before


def _rewrite(bundle: Path, dest: Path, change: dict[str, bytes]) -> None:
    with tarfile.open(bundle) as src, tarfile.open(dest, "w") as dst:
        for m in src:
            data = src.extractfile(m).read() if m.isfile() else None  # type: ignore[union-attr]
            for name, body in change.items():
                if m.name.endswith(name) and data is not None:
                    data = body
                    m.size = len(body)
            dst.addfile(m, io.BytesIO(data) if data is not None else None)
        for name, body in change.items():
            if name.startswith("../"):
                info = tarfile.TarInfo(name)
                info.size = len(body)
                dst.addfile(info, io.BytesIO(body))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"room.data": b"flipped"}, "refusing the bundle, nothing was changed: history/"),
        ({"../escape.txt": b"x"}, "unexpected member '../escape.txt': it leaves the bundle"),
    ],
)
def test_a_bad_bundle_is_refused_by_the_bundle_checks(
    history: History, tmp_path: Path, change: dict[str, bytes], message: str
) -> None:
    good = tmp_path / "maps.tar"
    assert run_cli("maps", "export", "--spec", history.spec, "-o", good).code == 0
    bad = tmp_path / "bad.tar"
    _rewrite(good, bad, change)
    temp = tmp_path / "tmp"
    temp.mkdir()
    out = tmp_path / "out" / "report.html"
    r = run_cli("maps", "report", "--spec", history.spec, "--from-bundle", bad, "-o", out, env={"TMPDIR": str(temp)})
    assert r.code == 2 and message in r.err and "Traceback" not in r.err
    assert not out.parent.exists() and list(temp.iterdir()) == []
    assert not (tmp_path / "escape.txt").exists()


def test_bad_input_is_exit_2_and_writes_nothing(history: History, tmp_path: Path) -> None:
    r = run_cli("maps", "report", "--spec", history.spec)
    assert r.code == 2 and "give -o FILE.html (the page) and/or --json (the data)" in r.err
    r = run_cli(
        "maps", "report", "--spec", history.spec, "--json", "--from-bundle", tmp_path / "x.tar", "--maps-dir", tmp_path
    )
    assert r.code == 2 and "give one of them" in r.err
    r = run_cli("maps", "report", "--spec", history.spec, "-o", tmp_path)
    assert r.code == 2 and "is a folder" in r.err
    r = run_cli("maps", "report", "--spec", history.spec, "--from-bundle", tmp_path / "none.tar", "--json")
    assert r.code == 2 and json.loads(r.out)["ok"] is False and "no such bundle" in r.err
    r = run_cli("maps", "report", "--spec", history.spec, "--maps-dir", tmp_path / "gone", "-o", tmp_path / "r.html")
    assert r.code == 2 and "no map store here" in r.err and not (tmp_path / "r.html").exists()
    assert "Traceback" not in r.err
