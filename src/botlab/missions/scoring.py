"""Scores of a map against the world it was made in (the simulator's ground truth).

- **coverage**: the share of the cells the robot's centre can reach from the start, keeping at
  least its radius from every wall, that the map is confident are free (log-odds at most
  ``-EXPLORED_LOG_ODDS``: a room glimpsed through a door by a few rays does not count);
- **map accuracy**: the share of the map's known cells whose state matches the world: a free cell
  matches where the world has free space inside it, an occupied cell where a wall lies within one
  map cell of it (walls are thin; a wall drawn one cell off still counts).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from botlab.sim.world import World
from botlab.maps.grid import EXPLORED_LOG_ODDS, OccupancyGrid


@dataclass(frozen=True)
class MapScore:
    coverage: float
    accuracy: float
    reachable_cells: int
    known_cells: int

    def as_dict(self) -> dict:
        """The summary's fields (named for what each compares with the world)."""
        return {"coverage": round(self.coverage, 4), "explored_log_odds": -EXPLORED_LOG_ODDS,
                "reachable_cells": self.reachable_cells, "map_accuracy": round(self.accuracy, 4),
                "known_cells": self.known_cells}


def coverage(grid: OccupancyGrid, world: World, robot_radius: float) -> tuple[float, int]:
    """Share of the robot-reachable world cells that ``grid`` is confident are free (log-odds
    at most ``-EXPLORED_LOG_ODDS``), and how many cells are reachable."""
    target = world.reachable(radius=robot_radius)
    ys, xs = np.nonzero(target)
    if len(xs) == 0:
        return 0.0, 0
    wx, wy = world.cell_to_world(xs, ys)
    cx, cy = grid.world_to_cell(wx, wy)
    inside = grid.in_grid(cx, cy)
    known_free = np.zeros(len(xs), bool)
    known_free[inside] = grid.cells[cy[inside], cx[inside]] <= -EXPLORED_LOG_ODDS
    return float(known_free.mean()), int(len(xs))


def _world_on_map_cells(grid: OccupancyGrid, world: World) -> tuple[np.ndarray, np.ndarray]:
    """Per map cell: whether any world free space and any world wall lies inside it, sampled on
    a sub-grid at least as fine as the world's."""
    k = max(1, math.ceil(grid.meters_per_cell / world.resolution - 1e-9))
    offs = (np.arange(k) + 0.5) / k * grid.meters_per_cell
    ys, xs = np.mgrid[0:grid.height, 0:grid.width]
    any_free = np.zeros(grid.cells.shape, bool)
    any_wall = np.zeros(grid.cells.shape, bool)
    for oy in offs:
        for ox in offs:
            free = world.is_free(grid.origin_x + xs * grid.meters_per_cell + ox,
                                 grid.origin_y + ys * grid.meters_per_cell + oy)
            any_free |= free
            any_wall |= ~free
    return any_free, any_wall


def accuracy(grid: OccupancyGrid, world: World) -> tuple[float, int]:
    """Share of the known cells of ``grid`` that agree with ``world`` (walls within one cell)."""
    known = grid.cells != 0
    n = int(known.sum())
    if n == 0:
        return 0.0, 0
    any_free, any_wall = _world_on_map_cells(grid, world)
    near_wall = ndimage.binary_dilation(any_wall, structure=np.ones((3, 3), bool))
    ok = np.where(grid.cells > 0, near_wall, any_free)
    return float(ok[known].mean()), n


def score_map(grid: OccupancyGrid, world: World, robot_radius: float) -> MapScore:
    cov, reachable = coverage(grid, world, robot_radius)
    acc, known = accuracy(grid, world)
    return MapScore(cov, acc, reachable, known)
