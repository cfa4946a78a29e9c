"""Frontiers: free cells beside unknown ones, grouped, short ones dropped."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.planning.frontiers import find_frontiers, frontier_mask
from botlab.maps.grid import OccupancyGrid


def test_a_room_open_on_one_side():
    cells = np.zeros((40, 40), np.int8)
    cells[5:25, 5:25] = -100          # known free room
    cells[5:25, 4] = 100              # walls left, bottom, top
    cells[4, 4:26] = 100
    cells[25, 4:26] = 100             # the right side (x = 25) stays unknown: one frontier
    grid = OccupancyGrid(0.0, 0.0, 0.05, cells)
    fronts = find_frontiers(grid, 0.35)
    assert len(fronts) == 1
    f = fronts[0]
    assert set(f.cells[:, 0].tolist()) == {24} and len(f.cells) == 20
    assert f.length == 20 * 0.05
    assert abs(f.centroid[0] - 24.5 * 0.05) < 1e-9 and abs(f.centroid[1] - 15.0 * 0.05) < 1e-9  # mean of the cell centres of rows 5..24


def test_short_frontiers_are_dropped():
    cells = np.full((20, 20), -50, np.int8)
    cells[10, 10:16] = 0              # 6 unknown cells: frontier cells around them
    grid = OccupancyGrid(0.0, 0.0, 0.05, cells)
    assert find_frontiers(grid, 0.35)  # ring of 16 cells = 0.8 m
    assert find_frontiers(grid, 2.0) == []


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_frontier_cells_are_free_and_touch_unknown(seed):
    rng = np.random.default_rng(seed)
    cells = rng.choice(np.array([-100, 0, 100], np.int8), size=(30, 30), p=[0.5, 0.3, 0.2])
    mask = frontier_mask(cells)
    ys, xs = np.nonzero(mask)
    for x, y in zip(xs, ys):
        assert cells[y, x] < 0
        neigh = [cells[y + dy, x + dx] for dx, dy in ((1, 0), (-1, 0), (0, 1), (0, -1))
                 if 0 <= x + dx < 30 and 0 <= y + dy < 30]
        assert 0 in neigh
    grid = OccupancyGrid(0.0, 0.0, 0.05, cells)
    total = sum(len(f.cells) for f in find_frontiers(grid, 0.0))
    assert total == mask.sum()
