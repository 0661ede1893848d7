"""Shared fixtures: where the real data lives, and the finite-difference Jacobian check."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def data_root() -> Path:
    """HUMANPRED_DATA, defaulting to ../shared/data beside the project root."""
    return Path(os.environ.get("HUMANPRED_DATA", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The shared data folder. Missing data skips locally but fails under CI=true."""
    root = data_root()
    _require((root / "hdm05_reach").is_dir(), f"shared data not found at {root} (set HUMANPRED_DATA)")
    return root


def _require(present: bool, msg: str) -> None:
    """Skip locally, fail under CI=true, when data is missing."""
    if not present:
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(msg)
        pytest.skip(msg)


@pytest.fixture(scope="session")
def hdm05_dir(shared_data: Path) -> Path:
    return shared_data / "hdm05_reach"


@pytest.fixture(scope="session")
def hdm05_more_dir(shared_data: Path) -> Path:
    """../shared/data/hdm05_more: eight more HDM05 classes (whole motions), skeletons in asf/."""
    root = shared_data / "hdm05_more"
    _require((root / "asf").is_dir(), f"hdm05_more not found at {root} (set HUMANPRED_DATA)")
    return root
