"""The lab's obstacle_distance_grid_test (unknown, obstacle and free-space distances), and
where the exact transform and the 8-neighbour brushfire differ."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.planning.obstacle_distance_grid import ObstacleDistanceGrid, obstacle_distances
from botlab.maps.grid import OccupancyGrid

SIDE = 25
LOW, HIGH = 1, SIDE - 2  # the wall rows and columns


def _lab_grid() -> OccupancyGrid:
    """25 x 25 cells of 0.1 m: unknown border ring, walls (+50) in rows/columns 1 and 23, free
    (-50) inside, as the lab's ``generate_grid``."""
    grid = OccupancyGrid.empty(SIDE, SIDE, 0.1, 0.0, 0.0)
    y, x = np.mgrid[0:SIDE, 0:SIDE]
    wall = (x == LOW) | (x == HIGH) | (y == LOW) | (y == HIGH)
    inside = (x > LOW) & (x < HIGH) & (y > LOW) & (y < HIGH)
    grid.cells[wall] = 50
    grid.cells[inside] = -50
    return grid


def test_unknown_distances():
    grid = _lab_grid()
    d = ObstacleDistanceGrid.from_grid(grid)
    unknown = grid.cells == 0
    assert unknown.sum() == 88
    assert np.all(d.distances[unknown] == 0.0)


def test_obstacle_distances():
    grid = _lab_grid()
    d = ObstacleDistanceGrid.from_grid(grid)
    walls = grid.cells > 0
    assert walls.sum() == 96
    assert np.all(d.distances[walls] == 0.0)


def test_free_space_distances():
    grid = _lab_grid()
    d = ObstacleDistanceGrid.from_grid(grid)
    checked = 0
    for cy in range(SIDE):
        for cx in range(SIDE):
            if grid.cells[cy, cx] < 0:
                # the nearest obstacle is the nearest of the four straight walls (lab's rule)
                expected = min(cx - LOW, HIGH - cx, cy - LOW, HIGH - cy) * grid.meters_per_cell
                assert abs(d(cx, cy) - expected) < 1e-4, (cx, cy)
                checked += 1
    assert checked == (HIGH - LOW - 1) ** 2


def test_neighbour_distances_are_one_and_root_two_cells():
    cells = np.full((9, 9), -10, np.int8)
    cells[4, 4] = 10
    d = obstacle_distances(cells, 0.05) / 0.05
    assert d[4, 5] == pytest.approx(1.0) and d[3, 4] == pytest.approx(1.0)
    assert d[5, 5] == pytest.approx(np.sqrt(2), abs=1e-6)
    # where the brushfire would say 1 + 1.414, the exact transform gives sqrt(5)
    assert d[5, 6] == pytest.approx(np.sqrt(5), abs=1e-6)


def test_unknown_as_free_when_configured():
    grid = _lab_grid()
    d = ObstacleDistanceGrid.from_grid(grid, unknown_is_obstacle=False)
    assert d(0, 12) == pytest.approx(0.1)  # the unknown ring is a cell away from the wall
    assert d(12, 12) == pytest.approx(1.1)


def test_beyond_the_map_is_unknown():
    free = np.full((4, 5), -5, np.int8)
    d = obstacle_distances(free, 0.05) / 0.05
    assert d[0, 0] == pytest.approx(1.0) and d[1, 2] == pytest.approx(2.0)
    assert np.isinf(obstacle_distances(free, 0.05, unknown_is_obstacle=False)).all()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.02, 0.2))
def test_matches_brute_force_nearest_obstacle(seed, mpc):
    rng = np.random.default_rng(seed)
    cells = rng.choice(np.array([-20, 0, 20], np.int8), size=(11, 13), p=[0.8, 0.1, 0.1])
    cells[0, 0] = 20
    for unknown_is_obstacle in (True, False):
        d = obstacle_distances(cells, mpc, unknown_is_obstacle)
        # brute force over the map and, when unknown is an obstacle, the unknown ring around it
        ring = np.pad(np.zeros(cells.shape, bool), 1, constant_values=unknown_is_obstacle)
        ring[1:-1, 1:-1] = cells >= 0 if unknown_is_obstacle else cells > 0
        oy, ox = np.nonzero(ring)
        y, x = np.mgrid[1:12, 1:14]
        brute = np.sqrt((x[..., None] - ox) ** 2 + (y[..., None] - oy) ** 2).min(-1) * mpc
        assert np.allclose(d, brute, atol=1e-5)
