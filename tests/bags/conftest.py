"""Generated bags shared by the bag tests (each written once per session)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from tests.bags.bagwriter import Drive, write_drive

MakeBag = Callable[..., Path]


@pytest.fixture(scope="session")
def make_bag(tmp_path_factory: pytest.TempPathFactory) -> MakeBag:
    """``make_bag(name, **Drive fields)``: a generated drive bag, cached by name for the session."""
    cache: dict[str, Path] = {}

    def make(name: str, **fields: object) -> Path:
        if name not in cache:
            cache[name] = write_drive(tmp_path_factory.mktemp("bags") / name, Drive(**fields))  # type: ignore[arg-type]
        return cache[name]

    return make
