"""Shared fixtures: a synthetic arena."""

from __future__ import annotations

import pytest

from botlab.maps.grid import OccupancyGrid
from botlab.slam.synthetic import arena_grid


@pytest.fixture(scope="session")
def arena() -> OccupancyGrid:
    return arena_grid()
