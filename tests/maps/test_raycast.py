"""The one grid traversal: where a ray enters the first wall cell, and which rays saw through a wall."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.maps.raycast import NO_HIT, WallGrid, first_wall, rays_through_walls


def _room() -> np.ndarray:
    walls = np.zeros((20, 20), np.uint8)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = 1
    return walls


def test_a_ray_along_x_enters_the_wall_at_its_edge():
    walls = _room()
    t, px, py, face_x, step, td = first_wall(WallGrid(walls, 0.0, 0.0, 0.1), 1.05, 1.05, 0.0, 10.0, True)
    assert math.isclose(t * 0.1, 1.9 - 1.05) and (px, py) == (18, 10) and face_x and step == 1
    assert math.isclose(td, 1.0)


def test_no_hit_within_range_and_outside_the_grid():
    walls = np.zeros((10, 10), np.uint8)
    assert first_wall(WallGrid(walls, 0.0, 0.0, 0.1), 0.5, 0.5, 0.0, 0.2, True)[0] == NO_HIT
    assert first_wall(WallGrid(walls, 0.0, 0.0, 0.1), 0.5, 0.5, 0.0, 5.0, False)[0] == NO_HIT
    assert math.isclose(first_wall(WallGrid(walls, 0.0, 0.0, 0.1), 0.55, 0.5, 0.0, 5.0, True)[0] * 0.1, 0.45)
    assert first_wall(WallGrid(walls, 0.0, 0.0, 0.1), -1.0, 0.5, 0.0, 5.0, True)[0] == 0.0


@settings(deadline=None)
@given(st.floats(0.15, 1.85), st.floats(0.15, 1.85), st.floats(-math.pi, math.pi))
def test_the_hit_lies_on_the_rooms_inner_boundary(x, y, angle):
    t, *_ = first_wall(WallGrid(_room(), 0.0, 0.0, 0.1), x, y, angle, 10.0, True)
    hx, hy = x + t * 0.1 * math.cos(angle), y + t * 0.1 * math.sin(angle)
    on_edge = min(abs(hx - 0.1), abs(hx - 1.9), abs(hy - 0.1), abs(hy - 1.9))
    assert on_edge < 1e-9 and 0.1 - 1e-9 <= hx <= 1.9 + 1e-9 and 0.1 - 1e-9 <= hy <= 1.9 + 1e-9


def test_rays_that_end_past_a_wall_by_more_than_the_margin_saw_through_it():
    walls = _room()
    walls[:, 10] = 1  # a wall from x = 1.0 to 1.1 m
    grid = WallGrid(walls, 0.0, 0.0, 0.1)
    # from (0.55, 0.55) along +x the wall begins 0.45 m on
    ranges = np.array([0.45, 0.6, 0.7, 1.0])
    x, y, theta = (np.full(4, v) for v in (0.55, 0.55, 0.0))
    assert rays_through_walls(grid, x, y, theta, ranges, 0.2) == 2  # 0.7 and 1.0 m
    assert rays_through_walls(grid, x, y, theta, ranges, 0.0) == 3
    assert rays_through_walls(grid, x, y, theta, np.array([0.1]), 0.2) == 0  # shorter than the margin


@settings(deadline=None)
@given(st.lists(st.tuples(st.floats(0.15, 1.85), st.floats(0.15, 1.85), st.floats(-math.pi, math.pi)),
                min_size=1, max_size=20), st.floats(0.0, 0.5))
def test_rays_cast_in_the_same_grid_never_see_through_it(rays, margin):
    # the lidar's own rays end at the first wall: whatever the margin, none saw through one
    grid = WallGrid(_room(), 0.0, 0.0, 0.1)
    x, y, theta = (np.array(v) for v in zip(*rays))
    ranges = np.array([first_wall(grid, a, b, t, 10.0, True)[0] * 0.1 for a, b, t in rays])
    assert rays_through_walls(grid, x, y, theta, ranges, margin) == 0
