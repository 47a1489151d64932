"""Fixtures of the generator tests: the seed robot rendered once, specs patched from it."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from mapkeeper.render import render
from mapkeeper.schema import LoadedSpec, load_spec
from tests.schema.patching import SEED_SPEC, patched_spec_text


@pytest.fixture(scope="session")
def seed_loaded() -> LoadedSpec:
    """specs/rosorin.yaml, loaded."""
    return load_spec(SEED_SPEC)


@pytest.fixture(scope="session")
def seed_files(seed_loaded: LoadedSpec) -> dict[str, str]:
    """Every file rendered for specs/rosorin.yaml."""
    return render(seed_loaded)


@pytest.fixture
def spec_with(tmp_path: Path) -> Callable[[dict[str, Any]], LoadedSpec]:
    """Load the seed spec with a patch merged in (written to tmp_path/robot.yaml)."""

    def make(patch: dict[str, Any]) -> LoadedSpec:
        path = tmp_path / "robot.yaml"
        path.write_text(patched_spec_text(patch), encoding="utf-8")
        return load_spec(path)

    return make
