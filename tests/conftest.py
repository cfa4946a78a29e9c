"""Shared fixtures: the lab's data folder (tests skip where it is absent) and a headless plot backend."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")
os.environ.setdefault("MPLBACKEND", "Agg")

REPO = Path(__file__).resolve().parents[1]
DATA = REPO.parent / "shared" / "data" / "botlab"


@pytest.fixture
def data_dir() -> Path:
    """``../shared/data/botlab`` beside the repository, or skip."""
    if not DATA.is_dir():
        pytest.skip("the lab's data (../shared/data/botlab) is not present")
    return DATA
