"""Obstacle distance grid: per cell, the distance in metres to the nearest obstacle cell.

An obstacle is a cell with log-odds > 0; with ``unknown_is_obstacle`` (the lab's choice, and
the default ``[planner].unknown_is_obstacle``) unknown cells (log-odds exactly 0) count as
obstacles too, so a plan never crosses space the robot has not seen. Obstacle cells have
distance 0. Distances are between cell centres, as in the lab's ``ObstacleDistanceGrid``: a
free cell beside a wall is one cell (``meters_per_cell``) away from it.

Definition followed: the exact Euclidean distance transform (``scipy.ndimage
.distance_transform_edt``), not the lab's 8-neighbour brushfire (steps of 1 and 1.414 cells).
The two agree wherever the nearest obstacle lies along a row, a column or a diagonal, which
includes every cell of the lab's three distance-grid tests (square walls). They differ off
those lines: at an offset of (2, 1) cells the brushfire gives 1 + 1.414 = 2.414 cells where the
true distance is sqrt(5) = 2.236. The brushfire only ever over-estimates (by up to about 8 %),
and an over-estimate of clearance would let A* put the robot's disc closer to a wall than its
radius; the exact transform is the one that keeps the lab's own safety check (no occupied cell
within the robot radius of a pose) true.

Cells outside the map are unknown, so with ``unknown_is_obstacle`` they are obstacles too and a
cell on the map's edge is one cell from an obstacle: a gap between a wall and the map's edge is
as narrow as it looks (the 2018 lab's narrow-constriction case, a 0.1 m gap at the edge, must
have no path for a 0.15 m robot). Without ``unknown_is_obstacle`` a map with no occupied cell
has infinite distances.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from botlab.maps.grid import OccupancyGrid, cell_to_world, world_to_cell


def obstacle_mask(cells: np.ndarray, unknown_is_obstacle: bool = True) -> np.ndarray:
    """Boolean (height, width) mask of obstacle cells of an int8 log-odds array."""
    return cells >= 0 if unknown_is_obstacle else cells > 0


def obstacle_distances(cells: np.ndarray, meters_per_cell: float,
                       unknown_is_obstacle: bool = True) -> np.ndarray:
    """Float32 (height, width) distance in metres from each cell centre to the nearest
    obstacle cell centre (0 on obstacles, ``inf`` everywhere when there is none)."""
    blocked = obstacle_mask(np.asarray(cells), unknown_is_obstacle)
    if unknown_is_obstacle:
        # beyond the map is unknown too: a one-cell ring of obstacles around it
        blocked = np.pad(blocked, 1, constant_values=True)
    elif not blocked.any():
        return np.full(blocked.shape, np.inf, dtype=np.float32)
    dist = ndimage.distance_transform_edt(~blocked, sampling=meters_per_cell)
    if unknown_is_obstacle:
        dist = dist[1:-1, 1:-1]
    return dist.astype(np.float32)


def update_obstacle_distances(dist: np.ndarray, cells: np.ndarray, changed: np.ndarray, meters_per_cell: float,
                              reach: float, unknown_is_obstacle: bool = True) -> tuple[slice, slice]:
    """Bring ``dist`` (from :func:`obstacle_distances` of an earlier map) up to date with
    ``cells`` where the boolean mask ``changed`` marks the cells that differ, in place, exactly
    up to ``reach`` metres: a cell farther than ``reach`` from every changed cell keeps its
    distance, and in the window round the changes (their bounding box grown by ``reach``,
    recomputed over a margin of another ``reach``) distances beyond ``reach`` read ``reach``.
    Below ``reach`` every distance is the exact one, so a planner comparing distances only with
    thresholds up to ``reach`` plans as on a full rebuild. Returns the window (rows, columns)."""
    h, w = cells.shape
    rows = np.flatnonzero(changed.any(axis=1))
    cols = np.flatnonzero(changed.any(axis=0))
    r = int(math.ceil(reach / meters_per_cell)) + 1
    y0, y1 = max(rows[0] - r, 0), min(rows[-1] + r + 1, h)
    x0, x1 = max(cols[0] - r, 0), min(cols[-1] + r + 1, w)
    cy0, cy1, cx0, cx1 = max(y0 - r, 0), min(y1 + r, h), max(x0 - r, 0), min(x1 + r, w)
    blocked = obstacle_mask(cells[cy0:cy1, cx0:cx1], unknown_is_obstacle)
    if unknown_is_obstacle:  # beyond the map's edge is unknown: a ring of obstacles there only
        blocked = np.pad(blocked, ((int(cy0 == 0), int(cy1 == h)), (int(cx0 == 0), int(cx1 == w))),
                         constant_values=True)
    oy, ox = int(unknown_is_obstacle and cy0 == 0), int(unknown_is_obstacle and cx0 == 0)
    if blocked.any():
        local = ndimage.distance_transform_edt(~blocked, sampling=meters_per_cell)
    else:
        local = np.full(blocked.shape, np.inf)
    inner = local[oy + y0 - cy0:oy + y1 - cy0, ox + x0 - cx0:ox + x1 - cx0]
    dist[y0:y1, x0:x1] = np.minimum(inner, reach)
    return slice(y0, y1), slice(x0, x1)


@dataclass(frozen=True)
class ObstacleDistanceGrid:
    """Distances (float32 metres, index ``[y, x]``) over the same cells as an occupancy grid."""

    origin_x: float
    origin_y: float
    meters_per_cell: float
    distances: np.ndarray = field(repr=False)

    @classmethod
    def from_grid(cls, grid: OccupancyGrid, unknown_is_obstacle: bool = True) -> "ObstacleDistanceGrid":
        """The lab's ``ObstacleDistanceGrid::setDistances(map)``."""
        return cls(grid.origin_x, grid.origin_y, grid.meters_per_cell,
                   obstacle_distances(grid.cells, grid.meters_per_cell, unknown_is_obstacle))

    @property
    def width(self) -> int:
        return self.distances.shape[1]

    @property
    def height(self) -> int:
        return self.distances.shape[0]

    def __call__(self, cx: int, cy: int) -> float:
        """Distance in metres at cell (x, y), as the lab's ``distances(x, y)``."""
        return float(self.distances[cy, cx])

    def in_grid(self, cx: int, cy: int) -> bool:
        return 0 <= cx < self.width and 0 <= cy < self.height

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """World metres -> cell (:func:`botlab.maps.grid.world_to_cell`)."""
        return world_to_cell(float(x), float(y), float(self.origin_x), float(self.origin_y),
                             float(self.meters_per_cell))

    def cell_to_world(self, cx: float, cy: float) -> tuple[float, float]:
        """Cell -> world metres of its centre."""
        return cell_to_world(cx, cy, self.origin_x, self.origin_y, self.meters_per_cell)
