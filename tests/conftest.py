"""Shared fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers import REPO


@pytest.fixture
def repo() -> Path:
    """The checkout's root."""
    return REPO


@pytest.fixture
def rosorin_spec() -> Path:
    """The seed robot's spec."""
    return REPO / "specs" / "rosorin.yaml"
