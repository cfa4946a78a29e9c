"""The one world <-> cell rule that every grid in botlab uses, and grids that grow keeping every cell in its place."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from botlab.maps import OccupancyGrid, cell_to_world, world_to_cell
from botlab.planning.obstacle_distance_grid import ObstacleDistanceGrid
from botlab.sim.world import World

coord = st.floats(min_value=-20, max_value=20, allow_nan=False)
res = st.sampled_from([0.025, 0.05, 0.1])


@given(coord, coord, res)
def test_a_point_lies_in_the_cell_it_maps_to(x, y, mpc):
    cx, cy = world_to_cell(x, y, -10.0, -5.0, mpc)
    wx, wy = cell_to_world(cx, cy, -10.0, -5.0, mpc)
    # the cell's centre is within half a cell (plus rounding) of the point
    assert abs(wx - x) <= mpc / 2 + 1e-9 and abs(wy - y) <= mpc / 2 + 1e-9


def test_floor_puts_points_left_of_the_origin_outside():
    assert world_to_cell(-0.01, -0.01, 0.0, 0.0, 0.05) == (-1, -1)
    assert world_to_cell(0.0, 0.049, 0.0, 0.0, 0.05) == (0, 0)
    cx, cy = world_to_cell(np.array([-0.01, 0.06]), np.array([0.0, 0.11]), 0.0, 0.0, 0.05)
    assert cx.tolist() == [-1, 1] and cy.tolist() == [0, 2]


def test_float32_arguments_give_the_labs_float32_cell():
    f = np.float32
    # the lab's A* test poses on a -7.5 origin: in float32 -7.45 lands in cell 1, in float64 in 0
    assert world_to_cell(f(-0.05), f(-7.45), f(-7.5), f(-7.5), f(0.05)) == (149, 1)
    assert world_to_cell(-0.05, -7.45, -7.5, -7.5, 0.05) == (149, 0)


@given(coord, coord)
def test_every_grid_type_converts_alike(x, y):
    grid = OccupancyGrid.empty(40, 30, 0.05, -1.0, -0.5)
    world = World.from_grid(grid)
    dg = ObstacleDistanceGrid.from_grid(grid)
    expect = world_to_cell(x, y, -1.0, -0.5, 0.05)
    assert grid.world_to_cell(x, y) == expect
    assert world.world_to_cell(x, y) == expect
    assert dg.world_to_cell(x, y) == expect


@given(st.integers(1, 40), st.integers(1, 40), st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 4),
       st.floats(0, 4), st.integers(1, 30), st.integers(0, 2**31))
def test_a_growing_grid_keeps_every_cell_where_it_was(w, h, x, y, bw, bh, block, seed):
    grid = OccupancyGrid.empty(w, h, 0.05, -0.3, -0.2)
    grid.cells[:] = np.random.default_rng(seed).integers(-127, 128, grid.cells.shape)
    before = grid.copy()
    shift = grid.grow_to_cover(x, y, x + bw, y + bh, block)
    assert grid.in_grid(*grid.world_to_cell(x, y)) and grid.in_grid(*grid.world_to_cell(x + bw, y + bh))
    if shift is None:
        assert np.array_equal(grid.cells, before.cells) and grid.origin_x == before.origin_x
        return
    dx, dy = shift
    assert (grid.width - w) % block == 0 and (grid.height - h) % block == 0 and dx % block == 0
    assert np.array_equal(grid.cells[dy:dy + h, dx:dx + w], before.cells)
    assert np.count_nonzero(grid.cells) == np.count_nonzero(before.cells)
    # the old cells are where they were in the world
    assert grid.origin_x + dx * 0.05 == pytest.approx(before.origin_x)
    assert grid.origin_y + dy * 0.05 == pytest.approx(before.origin_y)


def test_a_grid_does_not_grow_past_its_cell_limit():
    # a pose kilometres off (a hostile odometry message within the bus's 1000 km bound) asked
    # the SLAM's grid for 1.8e10 cells (67 GiB of likelihood field): it stays as it is
    g = OccupancyGrid.empty(10, 10, 0.05, 0.0, 0.0)
    g.cells[3, 4] = 50
    assert g.grow_to_cover(0.0, 0.0, 5000.0, 5000.0) is None  # 1e10 cells
    assert g.cells.shape == (10, 10) and g.cells[3, 4] == 50 and (g.origin_x, g.origin_y) == (0.0, 0.0)
    assert g.grow_to_cover(0.0, 0.0, 0.6, 0.2, max_cells=400) is None  # 100 x 10 > 400
    assert g.grow_to_cover(0.0, 0.0, 0.6, 0.2) == (0, 0) and g.width == 110
