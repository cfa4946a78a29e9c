"""Fixtures of the simulator's tests."""

from __future__ import annotations

import pytest
from sim_geometry import room_world

from botlab.sim.world import World


@pytest.fixture(scope="session")
def room() -> World:
    return room_world()
