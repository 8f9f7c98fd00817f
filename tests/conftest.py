"""Shared fixtures: the third-party data sets carried by the repository (``data/``)."""

from __future__ import annotations

from pathlib import Path

import pytest

from app.resources import default_datasets_dir

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def datasets() -> Path:
    """The carried data folder (``data/`` of the checkout, one folder per source)."""
    return default_datasets_dir()
