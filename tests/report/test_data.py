"""The report's data: versions newest first with sizes, growth and motion, quarantine beside the kept version,
stale pieces, the store's own state."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from mapkeeper.report import collect
from mapkeeper.store.guards import GROWTH_GUARDED
from tests.helpers import REPO
from tests.report.conftest import History


def test_versions_newest_first_with_sizes_growth_and_motion(history: History) -> None:
    r = collect(history.store, robot="rosorin")
    stamps = [v.stamp for v in history.store.versions()]
    assert [v.stamp for v in r.versions] == stamps
    assert [v.why for v in r.versions] == ["after a drive", "remap", "after a drive", "after a drive", "first map"]
    newest, remap, second, first_save, first = r.versions
    assert newest.kept and not any(v.kept for v in r.versions[1:])
    assert (first_save.posegraph_bytes, first_save.data_bytes) == (44_000, 6_000)
    assert first_save.graph_bytes == 50_000 and first.graph_bytes == 46_000
    assert (first_save.growth_vs, first_save.growth_bytes) == (first.stamp, 4_000)
    assert (first_save.driven_m, first_save.turned_rad) == (2.0, 1.0)
    assert first_save.growth_per_m == 2_000.0
    assert first_save.allowed_bytes == 1_048_576 + 2 * 262_144 + 131_072  # slack + per metre + per radian
    assert second.growth_bytes == 3_000 and second.growth_vs == first_save.stamp
    assert first.growth_vs is None and first.growth_bytes is None and first.growth_per_m is None
    assert remap.why not in GROWTH_GUARDED and remap.allowed_bytes is None and remap.growth_per_m is None
    assert [v.new_identity for v in r.versions] == [False, True, False, False, True]
    assert remap.identity.startswith("room_new@") and first.identity.startswith("room_20260928@")
    assert all(v.verified and v.image == "room_live.yaml" for v in r.versions)
    assert newest.image_bytes > 0


def test_the_refused_save_sits_beside_the_version_it_would_have_replaced(history: History) -> None:
    r = collect(history.store, robot="rosorin")
    [q] = r.quarantine
    assert q.reason == history.refused.reason == "graph grew too much"
    assert "0.00 m driven and 2.50 rad turned" in q.detail
    assert q.would_replace == history.saves[1].stamp and q.would_replace_in_history
    assert (q.why, q.driven_m, q.turned_rad) == ("after a drive", 0.0, 2.5)
    assert q.graph_bytes == 4_006_000 and q.growth_bytes == 4_006_000 - 53_000
    assert q.image == "room_live.yaml"


def test_pieces_made_for_the_first_map_are_stale_after_the_remap(history: History) -> None:
    r = collect(history.store, robot="rosorin")
    by_kind = {p.kind: p for p in r.pieces}
    assert set(by_kind) == {"keepout", "home", "last"}
    assert by_kind["keepout"].identity == by_kind["home"].identity == history.first.identity
    assert by_kind["last"].identity == history.remap.identity and by_kind["last"].pose == (0.1, 0.2, 1.0)
    assert [p.name for p in r.stale] == ["room_live_keepout.yaml", "home_pose.json"]
    assert r.to_json()["stale"] == ["room_live_keepout.yaml", "home_pose.json"]
    # drawn where they fit: the mask and home on the first map's versions, the last pose on the remap's
    assert by_kind["keepout"].fits(history.first.identity, kept=False)
    assert not by_kind["keepout"].fits(history.remap.identity, kept=True)


def test_a_corrupt_version_is_not_verified_and_the_state_says_so(history: History) -> None:
    victim = history.saves[0].path / "room.data"
    victim.chmod(0o644)
    raw = bytearray(victim.read_bytes())
    raw[10] ^= 0xFF
    victim.write_bytes(bytes(raw))
    r = collect(history.store, robot="rosorin")
    bad = next(v for v in r.versions if v.stamp == history.saves[0].stamp)
    assert not bad.verified and bad.problems == [
        f"history/{bad.stamp}/room.data: corrupt: sha256 {bad.problems[0].split('sha256 ')[1]}"
    ]
    assert all(v.verified for v in r.versions if v is not bad)
    assert not r.state.verify_ok and r.state.verify_problems == bad.problems


def test_the_store_state_names_the_lock_holder_and_the_free_disk(history: History) -> None:
    r = collect(history.store, robot="rosorin")
    assert r.state.lock_holder is None and r.state.lock_note.startswith("free")
    assert r.state.free_bytes is not None and 0 < r.state.free_bytes <= (r.state.total_bytes or 0)
    assert (r.state.kept, r.state.identity) == (history.saves[-1].stamp, history.remap.identity)
    holder = subprocess.Popen(
        [sys.executable, "-m", "tests.store.holder", str(history.store.root), "the supervisor", "0"],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        held = collect(history.store, robot="rosorin").state
        assert held.lock_holder is not None and held.lock_holder.startswith(f"the supervisor (pid {holder.pid}, since ")
        assert held.lock_note == "held now"
    finally:
        holder.communicate("\n", timeout=30)
    assert collect(history.store, robot="rosorin").state.lock_holder is None


def test_json_document_holds_the_same_data_without_pictures(history: History, tmp_path: Path) -> None:
    doc = collect(history.store, robot="rosorin").to_json()
    assert doc["format"] == "mapkeeper-map-report/1"
    assert [v["stamp"] for v in doc["versions"]] == [v.stamp for v in history.store.versions()]
    assert {"verified", "growth_per_m", "allowed_bytes", "driven_m", "identity"} <= set(doc["versions"][0])
    assert "path" not in doc["versions"][0] and "path" not in doc["quarantine"][0]
    assert doc["state"]["source"] == "store" and doc["state"]["robot"] == "rosorin"
    assert doc["growth_guard"]["bytes_per_metre"] == 262_144


CLAIM = """
import sys
from pathlib import Path
from tests.store.storekit import make_store
store = make_store(Path(sys.argv[1]))
store.claim_supervisor("mapkeeper supervise --spec robot.yaml")
print("claimed", flush=True)
sys.stdin.readline()
"""


def test_the_store_state_names_the_running_supervisor_only_while_it_runs(history: History) -> None:
    assert collect(history.store, robot="rosorin").state.supervisor is None
    sup = subprocess.Popen(
        [sys.executable, "-c", CLAIM, str(history.store.root)],
        cwd=REPO,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert sup.stdout is not None and sup.stdout.readline().strip() == "claimed"
        state = collect(history.store, robot="rosorin").state
        assert state.supervisor is not None and state.supervisor.startswith(f"pid {sup.pid} (user ")
        assert "command 'mapkeeper supervise --spec robot.yaml'" in state.supervisor
    finally:
        sup.communicate("\n", timeout=30)
    assert collect(history.store, robot="rosorin").state.supervisor is None
    # a killed supervisor leaves its record behind: its pid is gone, so nobody is named
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], check=True, capture_output=True, text=True
    )
    record = {
        "pid": int(dead.stdout),
        "user": "robot",
        "command": "mapkeeper supervise",
        "since": "2026-01-01T00:00:00Z",
    }
    history.store.folder.supervisor_lock_file.write_text(json.dumps(record), encoding="utf-8")
    assert history.store.supervisor_holder() is not None
    assert collect(history.store, robot="rosorin").state.supervisor is None
