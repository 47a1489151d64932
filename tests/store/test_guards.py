"""The save guards as one list of small named functions, and the probe the store is handed."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from mapkeeper.errors import StoreError
from mapkeeper.store import GuardRefused, MapStore
from mapkeeper.store import guards as g
from tests.store.storekit import ORIGINAL, make_store, stage_save, write_first_map


def test_every_guard_is_a_small_named_function_listed_once() -> None:
    assert len(set(g.GUARDS)) == len(g.GUARDS)
    for guard in g.GUARDS:
        assert inspect.isfunction(guard) and guard.__doc__, guard
        assert guard.__name__ in g.__all__
        assert len(inspect.getsource(guard).splitlines()) <= 30, f"{guard.__name__} is not small"


def test_a_new_guard_in_the_list_refuses_every_kind_of_save(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The first map and a drive's save run the same list: a guard added there refuses both."""
    write_first_map(tmp_path)
    seen: list[str] = []

    def no_saves_today(s: g.StagedSave) -> g.Refusal | None:
        seen.append(s.why)
        return g.Refusal("not today", "a test guard refuses every save")

    stock = g.GUARDS
    monkeypatch.setattr(g, "GUARDS", (*stock, no_saves_today))
    s = make_store(tmp_path)
    with pytest.raises(GuardRefused, match=r"save refused \(not today\)"):
        s.install_first(ORIGINAL)
    assert s.kept_version() is None
    monkeypatch.setattr(g, "GUARDS", stock)
    assert s.install_first(ORIGINAL)
    monkeypatch.setattr(g, "GUARDS", (*stock, no_saves_today))
    with pytest.raises(GuardRefused) as exc, s.begin_save("after a drive") as txn:
        stage_save(txn, graph=40_500, seed=3)
        txn.commit(driven_m=1.0, turned_rad=0.0)
    assert exc.value.reason == "not today" and exc.value.quarantine is not None
    assert (exc.value.quarantine / "REASON.txt").read_text(encoding="utf-8").startswith("not today: ")
    assert seen == ["first map", "after a drive"]


def test_the_navigation_probe_is_handed_in(tmp_path: Path) -> None:
    write_first_map(tmp_path)
    calls: list[int] = []

    def running() -> bool:
        calls.append(1)
        return True

    s = make_store(tmp_path, navigation_unit="rosorin-nav", navigation_probe=running)
    assert s.install_first(ORIGINAL)
    v = s.kept_version()
    assert v is not None
    with pytest.raises(StoreError, match=r"rosorin-nav is active.*sudo systemctl stop rosorin-nav"):
        s.restore(v.stamp)
    assert calls == [1]
    assert MapStore(tmp_path, original=ORIGINAL, navigation_probe=running).navigation_active() is False, (
        "no navigation unit in the spec: nothing to ask"
    )
