"""Occupancy-grid mapping (the lab's ``Mapping``): integrate a moving laser scan into int8 log-odds.

Per ray (Thrun, Probabilistic Robotics, table 9.1, with the lab's integer odds): the cells the
ray crosses, found by Bresenham's line algorithm from the origin cell to the end cell, lose
``miss_odds``; the end cell gains ``hit_odds``. Log-odds saturate in [-127, 127]. Rays shorter
than ``min_range`` are dropped (they hit the robot or are invalid zeros); rays longer than
``max_range`` mark free space only up to ``max_range`` and mark no hit.

``hit_gap`` (``[slam] hit_gap``; 0 is the lab's rule) leaves the cells just before a hit
unmarked: with range noise the hits on a surface fall on both sides of a cell edge, and a ray
that lands in the farther cell would otherwise mark the nearer one free, which thins walls
seen at a grazing angle and moves them away from the robot.

An isolated return is not mapped (``[slam] outlier_tolerance``; 0 is the lab's rule): a ray
whose range differs by more than the tolerance plus 5 % of its range from both rays beside it
in the turn is a spurious return (a lidar's mixed pixel, a reflection). One such hit in free
space takes several rays crossing the cell to erase, and one too long crosses a wall and marks
the far side free. A real obstacle so thin that one ray alone sees it is lost with them, and so
are rays that graze a wall at more than about 75 degrees of incidence.

A ray stops at a cell the map is sure is a wall (``[slam] wall_odds``; 0 is the lab's rule):
it marks nothing beyond it and no hit. A ray that would cross a wall (a spurious long return,
or a pose a little off at a wall's end) then cannot carve the wall open or mark the far side
free; a wall once that sure stays, which suits the lab's static mazes.

World -> cell uses ``floor`` here: it is the lab's truncation for every point inside the grid,
and it keeps a ray end just outside the grid from being folded onto the border cell.
"""

from __future__ import annotations

import math
from collections import deque
from typing import NamedTuple

import numpy as np
from numba import njit

from botlab.slam.moving_laser_scan import MovingLaserScan
from botlab.maps.grid import OccupancyGrid

LOG_ODDS_MAX = 127
LOG_ODDS_MIN = -127
RELATIVE_TOLERANCE = 0.05  # of a ray's range, added to outlier_tolerance (range noise grows with range)


class LogOddsGrid(NamedTuple):
    """The map as the kernel takes it: int8 log-odds ``cells`` (rows y) and their geometry."""

    cells: np.ndarray
    origin_x: float
    origin_y: float
    cells_per_meter: float


class Beams(NamedTuple):
    """Rays to integrate, map frame (float64): origins ``x``, ``y`` (m), headings ``theta``
    (rad) and ``ranges`` (m)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    ranges: np.ndarray


class OddsRule(NamedTuple):
    """How a ray changes the cells it crosses (see the module docstring); ``wall_odds`` above
    127 when no cell stops a ray."""

    hit_odds: int
    miss_odds: int
    min_range: float
    max_range: float
    hit_gap: int
    wall_odds: int


@njit(cache=True)
def _integrate(grid, beams, rule):
    cells, origin_x, origin_y, cells_per_meter = grid.cells, grid.origin_x, grid.origin_y, grid.cells_per_meter
    rx, ry, rtheta, ranges = beams.x, beams.y, beams.theta, beams.ranges
    hit_odds, miss_odds, hit_gap, wall_odds = rule.hit_odds, rule.miss_odds, rule.hit_gap, rule.wall_odds
    min_range, max_range = rule.min_range, rule.max_range
    height, width = cells.shape
    flat = cells.reshape(-1)
    for k in range(ranges.size):
        r = ranges[k]
        if not (r >= min_range):  # also drops NaN
            continue
        is_hit = r <= max_range
        if not is_hit:
            r = max_range
        fx0 = (rx[k] - origin_x) * cells_per_meter
        fy0 = (ry[k] - origin_y) * cells_per_meter
        x0 = int(math.floor(fx0))
        y0 = int(math.floor(fy0))
        x1 = int(math.floor(fx0 + r * math.cos(rtheta[k]) * cells_per_meter))
        y1 = int(math.floor(fy0 + r * math.sin(rtheta[k]) * cells_per_meter))
        # Bresenham along the major axis: ``major`` cells from the origin, the end cell excluded
        # (and, for a hit, the ``hit_gap`` cells before it).
        adx = abs(x1 - x0)
        ady = abs(y1 - y0)
        sx = 1 if x1 >= x0 else -1
        sy = 1 if y1 >= y0 else -1
        if adx >= ady:
            major, minor, step_major, step_minor = adx, ady, sx, sy * width
            mx, my, nx, ny = sx, 0, 0, sy
        else:
            major, minor, step_major, step_minor = ady, adx, sy * width, sx
            mx, my, nx, ny = 0, sy, sx, 0
        err = 2 * minor - major
        free = major - min(hit_gap, major) if is_hit else major
        inside = (0 <= x0 < width and 0 <= y0 < height and 0 <= x1 < width and 0 <= y1 < height)
        blocked = False
        if inside:  # the line stays in the endpoints' bounding box: no per-cell checks
            idx = y0 * width + x0
            for _ in range(free):
                if flat[idx] >= wall_odds:
                    blocked = True
                    break
                v = np.int16(flat[idx]) - miss_odds
                flat[idx] = max(v, LOG_ODDS_MIN)
                up = np.int64(err > 0)
                idx += step_major + up * step_minor
                err += 2 * minor - up * (2 * major)
        else:
            x, y = x0, y0
            for _ in range(free):
                if 0 <= x < width and 0 <= y < height:
                    if cells[y, x] >= wall_odds:
                        blocked = True
                        break
                    v = np.int16(cells[y, x]) - miss_odds
                    cells[y, x] = max(v, LOG_ODDS_MIN)
                if err > 0:
                    x += nx
                    y += ny
                    err -= 2 * major
                err += 2 * minor
                x += mx
                y += my
        if is_hit and not blocked and 0 <= x1 < width and 0 <= y1 < height:
            v = np.int16(cells[y1, x1]) + hit_odds
            cells[y1, x1] = min(v, LOG_ODDS_MAX)


def integrate_rays(grid: OccupancyGrid, x, y, theta, ranges, hit_odds: int, miss_odds: int,
                   min_range: float, max_range: float, hit_gap: int = 0, wall_odds: int = 0) -> None:
    """Integrate rays given by origin (m), heading (rad) and range (m), map frame, in place;
    the ``hit_gap`` cells just before a hit are not marked free, and a ray that meets a cell of
    at least ``wall_odds`` (1-127; 0: none) stops there, marking no hit."""
    f64 = np.float64
    _integrate(LogOddsGrid(grid.cells, f64(grid.origin_x), f64(grid.origin_y), f64(grid.cells_per_meter)),
               Beams(np.ascontiguousarray(x, f64), np.ascontiguousarray(y, f64),
                     np.ascontiguousarray(theta, f64), np.ascontiguousarray(ranges, f64)),
               OddsRule(int(hit_odds), int(miss_odds), f64(min_range), f64(max_range), int(hit_gap),
                        int(wall_odds) if wall_odds > 0 else LOG_ODDS_MAX + 1))


def isolated_returns(ranges: np.ndarray, tolerance: float) -> np.ndarray:
    """Which rays (in turn order) are isolated returns: a range that differs by more than
    ``tolerance + RELATIVE_TOLERANCE * range`` from both neighbouring rays (the turn wraps
    round; a neighbour with no return, 0, differs)."""
    r = np.asarray(ranges, dtype=np.float64)
    if r.size < 3 or tolerance <= 0:
        return np.zeros(r.size, dtype=bool)
    tol = tolerance + RELATIVE_TOLERANCE * r
    return (r > 0) & (np.abs(r - np.roll(r, 1)) > tol) & (np.abs(r - np.roll(r, -1)) > tol)


class Mapping:
    """Log-odds mapping with the lab's parameters (``[slam]`` hit_odds, miss_odds,
    min_laser_distance, max_laser_distance) and botlab's hit_gap and outlier_tolerance."""

    def __init__(self, hit_odds: int = 3, miss_odds: int = 1, min_range: float = 0.15,
                 max_range: float = 5.0, hit_gap: int = 0, outlier_tolerance: float = 0.0,
                 wall_odds: int = 0) -> None:
        self.hit_gap = int(hit_gap)
        self.wall_odds = int(wall_odds)
        self.outlier_tolerance = float(outlier_tolerance)
        self.hit_odds = int(hit_odds)
        self.miss_odds = int(miss_odds)
        self.min_range = float(min_range)
        self.max_range = float(max_range)

    @classmethod
    def from_config(cls, slam) -> "Mapping":
        return cls(slam.hit_odds, slam.miss_odds, slam.min_laser_distance, slam.max_laser_distance,
                   slam.hit_gap, slam.outlier_tolerance, slam.wall_odds)

    def footprint(self, scan: MovingLaserScan) -> tuple[float, float, float, float] | None:
        """The world box (x_min, y_min, x_max, y_max, m) holding every cell :meth:`update`
        may change for the map-frame ``scan`` (ray origins and ends, capped at max_range);
        None when no ray is long enough to be mapped."""
        r = scan.ranges
        use = r >= self.min_range
        if not use.any():
            return None
        d = np.minimum(r[use], self.max_range)
        ox, oy, th = scan.x[use], scan.y[use], scan.theta[use]
        ex, ey = ox + d * np.cos(th), oy + d * np.sin(th)
        return (float(min(ox.min(), ex.min())), float(min(oy.min(), ey.min())),
                float(max(ox.max(), ex.max())), float(max(oy.max(), ey.max())))

    def update(self, grid: OccupancyGrid, scan: MovingLaserScan) -> None:
        """Integrate a map-frame moving laser scan into ``grid`` (in place), isolated returns
        dropped."""
        ranges = scan.ranges
        outliers = isolated_returns(ranges, self.outlier_tolerance)
        if outliers.any():
            ranges = np.where(outliers, 0.0, ranges)  # below min_range: not integrated
        integrate_rays(grid, scan.x, scan.y, scan.theta, ranges, self.hit_odds,
                       self.miss_odds, self.min_range, self.max_range, self.hit_gap, self.wall_odds)


class MapUndo:
    """What the scans of the last ``horizon`` s overwrote, so that they can be taken back: per
    scan, a copy of the cells of the box it reached, taken before it was mapped. Taken back
    newest first, every cell returns to its value before the oldest scan kept."""

    def __init__(self, horizon: float) -> None:
        self.horizon_us = horizon * 1e6
        self._saved: deque[tuple[int, list[int], np.ndarray]] = deque()  # utime, [x0, y0], cells

    def __len__(self) -> int:
        return len(self._saved)

    def before(self, grid: OccupancyGrid, utime: int, box: tuple[int, int, int, int]) -> None:
        """Keep the cells of ``box`` (x0, y0, x1, y1 cells, end exclusive) before a scan at
        ``utime`` (us) is mapped there; forget what is older than the horizon."""
        if self.horizon_us <= 0:
            return
        x0, y0 = max(box[0], 0), max(box[1], 0)
        x1, y1 = min(box[2], grid.width), min(box[3], grid.height)
        if x0 < x1 and y0 < y1:
            self._saved.append((int(utime), [x0, y0], grid.cells[y0:y1, x0:x1].copy()))
        while self._saved and self._saved[0][0] < utime - self.horizon_us:
            self._saved.popleft()

    def moved(self, shift: tuple[int, int]) -> None:
        """The grid grew: its old cells moved by ``shift`` (dx, dy) cells."""
        for _, corner, _ in self._saved:
            corner[0] += shift[0]
            corner[1] += shift[1]

    def take_back(self, grid: OccupancyGrid) -> tuple[int, int, int, int] | None:
        """Restore every kept box, newest first, and forget them; the box of cells restored."""
        box = None
        while self._saved:
            _, (x0, y0), cells = self._saved.pop()
            h, w = cells.shape
            grid.cells[y0:y0 + h, x0:x0 + w] = cells
            b = (x0, y0, x0 + w, y0 + h)
            box = b if box is None else (min(box[0], b[0]), min(box[1], b[1]), max(box[2], b[2]), max(box[3], b[3]))
        return box
