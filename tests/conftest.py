"""Shared fixtures: where the third-party data lives (``../shared/data`` beside the checkout)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO_ROOT.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of the read-only third-party data folder; skips nothing: the data is part of the workplace."""
    assert SHARED_DATA.is_dir(), f"third-party data not found at {SHARED_DATA}"
    return SHARED_DATA
