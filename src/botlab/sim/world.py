"""Grid worlds for the simulated MBot: a boolean wall grid with an origin and a resolution.

A world is the ground truth the simulator drives in and the lidar sees. Cell (x, y) covers
[origin + x*res, origin + (x+1)*res) in both axes, stored ``walls[y, x]`` (as
:class:`botlab.maps.grid.OccupancyGrid`); everything outside the grid is wall.

A world read from a lab ``.map`` (or a PNG / PGM / ROS YAML map) takes only the known-free cells
(log-odds < 0) as free and everything else, unknown included, as wall: a SLAM map has holes in
its walls and unknown space around them, and this closes the world around the robot.

The ground-truth helpers (:meth:`World.is_free`, :meth:`World.distance_to_wall`,
:meth:`World.reachable`, :meth:`World.to_occupancy_grid`) are what coverage and map-accuracy
scores compare against.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple
from functools import cached_property
from pathlib import Path

import numpy as np
from numba import njit
from scipy import ndimage

from botlab.errors import BotlabError
from botlab.maps.files import load_grid
from botlab.maps.grid import OccupancyGrid, cell_to_world, world_to_cell


class WorldError(BotlabError):
    """A world cannot be built or placed into (bad file, spec or start)."""


@dataclass(frozen=True, eq=False)
class World:
    """Walls on a grid (``walls[y, x]``, True = wall), metres, a start pose (x, y, theta), and
    optionally a ``tour``: waypoints (x, y) of a drive round the world from the start, clear of
    walls (built-in worlds have one; ``botlab sim --drive tour`` follows it)."""

    walls: np.ndarray
    origin_x: float
    origin_y: float
    resolution: float
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "world"
    tour: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        walls = np.ascontiguousarray(self.walls, dtype=bool)
        if walls.ndim != 2 or walls.size == 0:
            raise WorldError(f"world {self.name}: walls must be a non-empty 2-D grid")
        if not self.resolution > 0:
            raise WorldError(f"world {self.name}: resolution must be positive")
        walls.setflags(write=False)
        object.__setattr__(self, "walls", walls)
        object.__setattr__(self, "start", tuple(float(v) for v in self.start))
        object.__setattr__(self, "tour", tuple((float(x), float(y)) for x, y in self.tour))

    # ----- construction ---------------------------------------------------------------------

    @classmethod
    def from_grid(cls, grid: OccupancyGrid, name: str = "map",
                  start: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> "World":
        """Known-free cells (log-odds < 0) are free; occupied and unknown cells are wall."""
        return cls(grid.cells >= 0, grid.origin_x, grid.origin_y, grid.meters_per_cell, start, name)

    @classmethod
    def from_file(cls, path: str | Path) -> "World":
        """A world from a ``.map``, ``.png``, ``.pgm`` or ROS ``.yaml`` map (start at the origin)."""
        path = Path(path)
        return cls.from_grid(load_grid(path), name=path.stem)

    def with_start(self, x: float, y: float, theta: float) -> "World":
        return dataclasses.replace(self, start=(x, y, theta))

    # ----- geometry -------------------------------------------------------------------------

    @property
    def width(self) -> int:
        return self.walls.shape[1]

    @property
    def height(self) -> int:
        return self.walls.shape[0]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the grid in metres."""
        return (self.origin_x, self.origin_x + self.width * self.resolution,
                self.origin_y, self.origin_y + self.height * self.resolution)

    def world_to_cell(self, x, y):
        """Metres -> integer cell (x, y) (:func:`botlab.maps.grid.world_to_cell`; points left of
        the origin fall outside)."""
        return world_to_cell(np.asarray(x, dtype=float), np.asarray(y, dtype=float),
                             float(self.origin_x), float(self.origin_y), float(self.resolution))

    def cell_to_world(self, cx, cy):
        """Cell (x, y) -> metres of the cell's centre."""
        return cell_to_world(cx, cy, self.origin_x, self.origin_y, self.resolution)

    def is_free(self, x, y):
        """Whether the point(s) lie in a free cell (outside the grid is wall)."""
        cx, cy = self.world_to_cell(x, y)
        cx, cy = np.asarray(cx), np.asarray(cy)
        inside = (cx >= 0) & (cx < self.width) & (cy >= 0) & (cy < self.height)
        free = np.zeros(cx.shape, bool)
        free[inside] = ~self.walls[cy[inside], cx[inside]]
        return bool(free) if free.ndim == 0 else free

    @cached_property
    def distance_grid(self) -> np.ndarray:
        """Per cell, metres from the cell's centre to the nearest wall cell's nearest edge point
        (0 in wall cells), to within half a cell; the grid's border counts as wall."""
        padded = np.pad(~self.walls, 1, constant_values=False)
        d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        # d is centre-to-centre in cells; the nearest wall cell's edge is about half a cell nearer.
        out = np.where(self.walls, 0.0, np.maximum(d - 0.5, 0.0) * self.resolution).astype(np.float64)
        out.setflags(write=False)
        return out

    def distance_to_wall(self, x, y):
        """Metres from the point(s) to the nearest wall, to within one cell (0 inside walls);
        see :func:`disc_is_free` for the exact test the robot's collisions use."""
        cx, cy = self.world_to_cell(x, y)
        cx, cy = np.asarray(cx), np.asarray(cy)
        inside = (cx >= 0) & (cx < self.width) & (cy >= 0) & (cy < self.height)
        out = np.zeros(cx.shape)
        out[inside] = self.distance_grid[cy[inside], cx[inside]]
        return float(out) if out.ndim == 0 else out

    @cached_property
    def clearance_bound(self) -> np.ndarray:
        """Per cell, a lower bound (m) on the distance from ANY point of the cell to any wall
        cell: the centre-to-centre distance minus a cell diagonal. The collision kernel does the
        exact disc test only where this bound is below the robot's radius."""
        padded = np.pad(~self.walls, 1, constant_values=False)
        d = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
        out = np.maximum(d - math.sqrt(2.0), 0.0) * self.resolution
        out[self.walls] = 0.0
        out = np.ascontiguousarray(out, dtype=np.float64)
        out.setflags(write=False)
        return out

    @cached_property
    def wall_normals(self) -> np.ndarray:
        """Unit normals (nx, ny) per cell, shape (h, w, 2), pointing out of walls into free
        space, from the gradient of the blurred wall mask: a diagonal wall drawn as a staircase
        of cells gets the normal of the wall, not of the step. (0, 0) where undefined."""
        soft = ndimage.gaussian_filter(self.walls.astype(np.float64), sigma=1.5, mode="nearest")
        gy = -ndimage.sobel(soft, axis=0)
        gx = -ndimage.sobel(soft, axis=1)
        norm = np.hypot(gx, gy)
        ok = norm > 1e-6
        n = np.zeros((*self.walls.shape, 2))
        n[ok, 0] = gx[ok] / norm[ok]
        n[ok, 1] = gy[ok] / norm[ok]
        n.setflags(write=False)
        return n

    @cached_property
    def arrays(self) -> "WorldArrays":
        """The world as the simulator's kernels take it (read-only arrays, floats)."""
        walls = self.walls.astype(np.uint8)
        walls.setflags(write=False)
        return WorldArrays(walls, self.clearance_bound, self.wall_normals, float(self.origin_x),
                           float(self.origin_y), float(self.resolution))

    def disc_is_free(self, x: float, y: float, radius: float) -> bool:
        """Exactly whether a disc of ``radius`` m centred at (x, y) overlaps no wall cell
        (touching counts as free)."""
        return bool(disc_is_free(self.arrays, float(x), float(y), float(radius)))

    def place(self, x: float, y: float, radius: float) -> tuple[float, float]:
        """(x, y) if a disc of ``radius`` fits there, else the nearest cell centre where one fits
        with a margin of a cell; :class:`WorldError` when the disc fits nowhere."""
        if self.disc_is_free(x, y, radius):
            return float(x), float(y)
        ok = self.distance_grid >= radius + self.resolution
        if not ok.any():
            raise WorldError(f"world {self.name}: no free place for a robot of radius {radius:g} m")
        ys, xs = np.nonzero(ok)
        wx, wy = self.cell_to_world(xs, ys)
        i = int(np.argmin((wx - x) ** 2 + (wy - y) ** 2))
        return float(wx[i]), float(wy[i])

    def reachable(self, radius: float = 0.0, start: tuple[float, float] | None = None) -> np.ndarray:
        """Free cells whose centre a disc of ``radius`` can reach from ``start`` (default the
        world's start) moving through cells whose centre is at least ``radius`` from walls. A
        start whose own cell is not such a cell (a robot put down against a wall) starts from the
        nearest one within a cell."""
        sx, sy = self.start[:2] if start is None else start
        passable = ~self.walls if radius <= 0 else self.distance_grid >= radius
        cx, cy = self.world_to_cell(sx, sy)
        if not (0 <= cx < self.width and 0 <= cy < self.height) or self.walls[cy, cx]:
            return np.zeros_like(passable)
        if not passable[cy, cx]:
            dist, (iy, ix) = ndimage.distance_transform_edt(~passable, return_indices=True)
            if dist[cy, cx] > 1.5:
                return np.zeros_like(passable)
            cx, cy = ix[cy, cx], iy[cy, cx]
        labels, _ = ndimage.label(passable)
        return labels == labels[cy, cx]

    def to_occupancy_grid(self, visible_only: bool = True, free: int = -127,
                          occupied: int = 127) -> OccupancyGrid:
        """The ground truth as an occupancy grid of the world's size and resolution.

        ``visible_only``: free cells reachable from the start are ``free``, wall cells touching
        them (8-neighbours) are ``occupied``, everything else unknown (0), which is what a perfect
        map made by driving the world would hold. Otherwise every free cell is free and every wall
        cell occupied."""
        if visible_only:
            seen = self.reachable()
            wall = ndimage.binary_dilation(seen, structure=np.ones((3, 3), bool)) & self.walls
        else:
            seen, wall = ~self.walls, self.walls
        cells = np.zeros(self.walls.shape, np.int8)
        cells[seen] = free
        cells[wall] = occupied
        return OccupancyGrid(self.origin_x, self.origin_y, self.resolution, cells)


class WorldArrays(NamedTuple):
    """A world for the kernels: ``walls`` (h, w) uint8, ``clearance`` (:attr:`World.clearance_bound`),
    ``normals`` (:attr:`World.wall_normals`), the grid's origin and cell size (m)."""

    walls: np.ndarray
    clearance: np.ndarray
    normals: np.ndarray
    ox: float
    oy: float
    res: float


@njit(cache=True)
def disc_is_free(world, x, y, r) -> bool:
    """Exact disc-vs-grid test: no wall cell (a closed square) strictly closer than ``r`` to
    (x, y) in ``world`` (:class:`WorldArrays`); outside the grid is wall. The clearance bound
    skips the exact search away from walls."""
    walls, clearance, ox, oy, res = world.walls, world.clearance, world.ox, world.oy, world.res
    h, w = walls.shape
    fx = (x - ox) / res
    fy = (y - oy) / res
    cx = int(math.floor(fx))
    cy = int(math.floor(fy))
    if cx < 0 or cy < 0 or cx >= w or cy >= h:
        return False
    if clearance[cy, cx] >= r:
        return True
    k = int(math.ceil(r / res)) + 1
    r2 = (r / res) ** 2
    for j in range(cy - k, cy + k + 1):
        # distance from the point to the row's band [j, j+1)
        dy = 0.0
        if fy < j:
            dy = j - fy
        elif fy > j + 1:
            dy = fy - (j + 1)
        if dy * dy >= r2:
            continue
        for i in range(cx - k, cx + k + 1):
            if 0 <= i < w and 0 <= j < h and walls[j, i] == 0:
                continue
            dx = 0.0
            if fx < i:
                dx = i - fx
            elif fx > i + 1:
                dx = fx - (i + 1)
            if dx * dx + dy * dy < r2:
                return False
    return True


# ----- drawing worlds from shapes -------------------------------------------------------------

def _segment_distance(px: np.ndarray, py: np.ndarray, a: tuple[float, float],
                      b: tuple[float, float]) -> np.ndarray:
    ax, ay = a
    bx, by = b
    vx, vy = bx - ax, by - ay
    t = np.clip(((px - ax) * vx + (py - ay) * vy) / (vx * vx + vy * vy), 0.0, 1.0)
    return np.hypot(px - (ax + t * vx), py - (ay + t * vy))


def polygon_world(outline: list[tuple[float, float]], name: str, resolution: float = 0.025,
                  wall_thickness: float = 0.05, boxes: tuple[tuple[float, float, float, float], ...] = (),
                  start: tuple[float, float, float] = (0.0, 0.0, 0.0), margin: float = 0.25,
                  tour: tuple[tuple[float, float], ...] = ()) -> World:
    """An arena: free inside the polygon ``outline`` (metres, either winding), walls of
    ``wall_thickness`` along its edges, solid outside, and solid boxes ``(x0, y0, x1, y1)``."""
    from matplotlib.path import Path as MplPath

    pts = np.asarray(outline, dtype=float)
    x0, y0 = pts.min(axis=0) - margin
    x1, y1 = pts.max(axis=0) + margin
    w = int(math.ceil((x1 - x0) / resolution))
    h = int(math.ceil((y1 - y0) / resolution))
    # snap the origin to the grid so that walls drawn at round coordinates land on cell edges
    ox = math.floor(x0 / resolution) * resolution
    oy = math.floor(y0 / resolution) * resolution
    xs = ox + (np.arange(w) + 0.5) * resolution
    ys = oy + (np.arange(h) + 0.5) * resolution
    px, py = np.meshgrid(xs, ys)
    inside = MplPath(pts).contains_points(np.c_[px.ravel(), py.ravel()]).reshape(px.shape)
    walls = ~inside
    for a, b in zip(pts, np.roll(pts, -1, axis=0)):
        walls |= _segment_distance(px, py, tuple(a), tuple(b)) < wall_thickness / 2
    for bx0, by0, bx1, by1 in boxes:
        walls |= (px >= bx0) & (px <= bx1) & (py >= by0) & (py <= by1)
    return World(walls, ox, oy, resolution, start, name, tour)
