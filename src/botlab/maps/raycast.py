"""Ray casting on a grid: the one traversal the simulated lidar, the synthetic scans and SLAM's
check for rays seen through walls use.

A grid traversal (Amanatides and Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing", 1987)
from a point along a direction, cell by cell, to the first wall cell (a nonzero entry of
``walls``, rows y, columns x, cells of ``res`` m from the origin ``(ox, oy)``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

NO_HIT = -1.0


class WallGrid(NamedTuple):
    """What a ray meets: ``walls`` (h, w; nonzero a wall), the grid's origin ``(ox, oy)`` and
    cell size ``res`` (m). Any record with these fields will do (the simulator's
    :class:`~botlab.sim.world.WorldArrays`)."""

    walls: np.ndarray
    ox: float
    oy: float
    res: float


@njit(cache=True)
def first_wall(grid, x, y, angle, max_dist, outside_is_wall):
    """Trace from (x, y) m along ``angle`` (rad, CCW) through ``grid`` (:class:`WallGrid`).
    Returns ``(t, px, py, face_x, step, td)``:
    ``t`` the distance in cells to where the ray enters the first wall cell (0 when (x, y) lies
    in one; :data:`NO_HIT` when none lies within ``max_dist`` m, or the ray leaves the grid and
    ``outside_is_wall`` is false), ``(px, py)`` the free cell it came from, ``face_x`` whether
    it crossed a vertical cell edge (x) or a horizontal one (y), ``step`` its direction along
    that axis (+-1) and ``td`` the ray's length in cells per cell along that axis."""
    walls, ox, oy, res = grid.walls, grid.ox, grid.oy, grid.res
    h, w = walls.shape
    dx = math.cos(angle)
    dy = math.sin(angle)
    fx = (x - ox) / res
    fy = (y - oy) / res
    cx = int(math.floor(fx))
    cy = int(math.floor(fy))
    if cx < 0 or cy < 0 or cx >= w or cy >= h:
        return (0.0 if outside_is_wall else NO_HIT), cx, cy, True, 0, 0.0
    if walls[cy, cx]:
        return 0.0, cx, cy, True, 0, 0.0
    inf = 1e300
    sx = 0
    tmx = inf
    tdx = inf
    if dx > 1e-12:
        sx, tmx, tdx = 1, (cx + 1 - fx) / dx, 1.0 / dx
    elif dx < -1e-12:
        sx, tmx, tdx = -1, (fx - cx) / -dx, -1.0 / dx
    sy = 0
    tmy = inf
    tdy = inf
    if dy > 1e-12:
        sy, tmy, tdy = 1, (cy + 1 - fy) / dy, 1.0 / dy
    elif dy < -1e-12:
        sy, tmy, tdy = -1, (fy - cy) / -dy, -1.0 / dy
    max_t = max_dist / res
    while True:
        px, py = cx, cy
        if tmx < tmy:
            t = tmx
            cx += sx
            tmx += tdx
            face_x = True
        else:
            t = tmy
            cy += sy
            tmy += tdy
            face_x = False
        if t > max_t:
            return NO_HIT, px, py, face_x, 0, 0.0
        outside = cx < 0 or cy < 0 or cx >= w or cy >= h
        if outside and not outside_is_wall:
            return NO_HIT, px, py, face_x, 0, 0.0
        if outside or walls[cy, cx]:
            if face_x:
                return t, px, py, True, sx, tdx
            return t, px, py, False, sy, tdy


@njit(cache=True)
def rays_through_walls(grid, x, y, theta, ranges, margin):
    """How many of the rays (origins ``x``, ``y`` m, headings ``theta`` rad, ``ranges`` m,
    arrays of one length) meet a wall cell of ``grid`` (:class:`WallGrid`) more than ``margin``
    m before their end: rays that, from where they are placed, saw through a wall."""
    count = 0
    for k in range(ranges.size):
        t = first_wall(grid, x[k], y[k], theta[k], ranges[k] - margin, False)[0]
        if t >= 0.0 and t * grid.res < ranges[k] - margin:
            count += 1
    return count
