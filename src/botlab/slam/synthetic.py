"""Synthetic arenas and ideal lidar scans of them, for the SLAM tests and benchmarks.

``arena_grid`` draws walls and box obstacles into an occupancy grid (occupied +100, free -100);
``cast_rays`` follows rays from a pose by grid traversal (:mod:`botlab.maps.raycast`) to the
first occupied cell, and ends them on the line through that cell's centre: a map built from scans puts each surface inside the cells its rays hit, so
synthetic surfaces run through cell centres, not along cell edges. ``synthetic_scan`` makes a
:class:`~botlab.slam.moving_laser_scan.LidarScan` of them as the robot's ``lidar_t`` would carry
it (float32 ranges and clockwise angles); ``botlab.messages.lidar_msg_of`` puts one on the wire.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from botlab.messages import lidar_ccw_angles, lidar_cw_angles
from botlab.maps.grid import OccupancyGrid
from botlab.maps.raycast import WallGrid, first_wall
from botlab.messages import LidarScan

OCCUPIED = 100
FREE = -100


def arena_grid(width: int = 200, height: int = 200, meters_per_cell: float = 0.05,
               origin=(-5.0, -5.0), walls=(-2.0, -1.5, 2.5, 2.0),
               boxes=((0.15, 0.35, 0.45, 0.65), (-1.2, -0.9, -0.8, -0.3), (1.5, -1.2, 1.7, -0.2),
                      (-1.6, 1.0, -0.6, 1.2))) -> OccupancyGrid:
    """A rectangular arena ``walls`` (x0, y0, x1, y1, m) one cell thick, free inside, with box
    obstacles (x0, y0, x1, y1); outside the arena unknown. Asymmetric by default, so that a
    pose can be told from its scan."""
    grid = OccupancyGrid.empty(width, height, meters_per_cell, origin[0], origin[1])
    cx, cy = grid.cell_to_world(np.arange(width), np.arange(height))
    X, Y = np.meshgrid(cx, cy)
    x0, y0, x1, y1 = walls
    inside = (X > x0) & (X < x1) & (Y > y0) & (Y < y1)
    grid.cells[inside] = FREE
    h = meters_per_cell
    ring = (X > x0 - h) & (X < x1 + h) & (Y > y0 - h) & (Y < y1 + h) & ~inside
    grid.cells[ring] = OCCUPIED
    for bx0, by0, bx1, by1 in boxes:
        grid.cells[(X >= bx0) & (X <= bx1) & (Y >= by0) & (Y <= by1)] = OCCUPIED
    return grid


@njit(cache=True)
def _cast(grid, x, y, angles, max_range, out):
    for k in range(angles.size):
        hit, _, _, _, _, td = first_wall(grid, x, y, angles[k], max_range, False)
        # end on the centre line of the cell hit, across the axis the ray entered it by
        out[k] = max_range if hit < 0.0 else min(max_range, (hit + 0.5 * td) * grid.res)


def cast_rays(grid: OccupancyGrid, pose, angles, max_range: float = 12.0) -> np.ndarray:
    """Ranges (m) of rays from ``pose`` (x, y, theta) at robot-frame ``angles`` (rad, CCW) to
    the centre line of the first occupied cell; ``max_range`` where none is met."""
    a = np.asarray(angles, dtype=np.float64) + float(pose[2])
    out = np.empty(a.size)
    walls = WallGrid(grid.cells > 0, float(grid.origin_x), float(grid.origin_y), float(grid.meters_per_cell))
    _cast(walls, float(pose[0]), float(pose[1]), a, float(max_range), out)
    return out


def synthetic_scan(grid: OccupancyGrid, pose, num_rays: int = 290, utime: int = 0,
                   period_us: int = 150_000, noise: float = 0.0,
                   rng: np.random.Generator | None = None) -> LidarScan:
    """One lidar turn of ``grid`` from a fixed ``pose``: ``num_rays`` rays evenly spread
    counter-clockwise from the robot's x axis, ray ``k`` at ``utime + k * (period_us //
    num_rays)``, ranges with Gaussian ``noise`` (m), rounded to float32 as on the wire."""
    angles = np.arange(num_rays) * (2 * math.pi / num_rays)
    ranges = cast_rays(grid, pose, angles)
    if noise > 0:
        ranges = ranges + noise * (rng or np.random.default_rng(0)).standard_normal(num_rays)
    times = int(utime) + np.arange(num_rays, dtype=np.int64) * (period_us // num_rays)
    if num_rays == 0 or times[0] == times[-1]:
        times = np.full(num_rays, int(utime), dtype=np.int64)
    wire = lidar_cw_angles(angles).astype(np.float32).astype(np.float64)
    return LidarScan(int(utime), ranges.astype(np.float32).astype(np.float64),
                     np.atleast_1d(lidar_ccw_angles(wire)), times)
