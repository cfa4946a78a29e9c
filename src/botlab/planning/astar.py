"""A* over the obstacle distance grid: 8-connected, with a clearance and an obstacle cost.

The search (Hart, Nilsson & Raphael 1968) runs over grid cells in a compiled kernel with a
binary heap (with decrease-key, so each cell is in it at most once). A cell is passable when its obstacle distance ``d`` (metres, see
:mod:`botlab.planning.obstacle_distance_grid`) is more than the clearance ``c`` (the larger of
the robot radius and ``[planner].min_distance_to_obstacle``). A step of length ``L`` (one cell
or sqrt(2) cells, in metres) into a cell costs

    L * (1 + ((D - d) / (D - c)) ** p)      when d < D,  else  L,

with ``D = [planner].max_distance_with_cost`` and ``p = [planner].cost_exponent``: twice the
length at the clearance, falling to the plain length at ``D``. Every step costs at least its
length, so the octile distance (in metres) is an admissible and consistent heuristic and the
path found is a cheapest one. A diagonal step needs both cells it passes between to be passable
(no cutting a wall's corner).

After the search the cell path is simplified: from each kept waypoint the path jumps to the
farthest later turn that a straight segment reaches through passable cells none closer to a
wall than the cells it replaces (or farther than ``D``), so shortcuts never trade clearance for
length. The result is the path in the map frame: the start pose first, then the cell
centres of the kept waypoints, then the goal pose; each theta points to the next pose (the last
keeps the goal's theta), as an (n, 3) array (the planner node sends it as a ``robot_path_t``,
:func:`botlab.messages.path_message`). No path is a path of length 1 holding the start.

Where the octile distance is a poor guess (a wall between start and goal, a maze) the
:class:`Planner` raises it with ALT landmarks (A*, landmarks and the triangle inequality,
Goldberg & Harrelson 2005): exact costs from a few far-apart cells, computed once per map.

Two further calls serve exploration over one compiled kernel: :func:`cost_to_go` (Dijkstra
from the start over the whole grid, with the parents to extract a path to any cell) and
:func:`nearest_goal` (the cheapest path to any cell of a mask). :class:`Planner` caches the
distance grid and the search's working arrays per map version, so a search costs only the cells
it visits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy import ndimage

from botlab.config import Config, PlannerConfig
from botlab.geometry import wrap, wrap_angle
from botlab.planning.obstacle_distance_grid import (
    ObstacleDistanceGrid,
    obstacle_distances,
    update_obstacle_distances,
)
from botlab.maps.grid import OccupancyGrid, cell_coordinate, world_to_cell
from botlab.runtime.kernel_call import BoundKernel

SQRT2 = math.sqrt(2.0)
# A distance within this fraction of the clearance counts as equal to it, and so as too close:
# float32 distances of whole-cell multiples must not slip past a clearance of the same value.
_CLEARANCE_RTOL = 1e-6

_DX = np.array([1, -1, 0, 0, 1, 1, -1, -1], np.int64)
_DY = np.array([0, 0, 1, -1, 1, -1, 1, -1], np.int64)


# ----- compiled kernels ----------------------------------------------------------------------

class StepCost(NamedTuple):
    """What a step costs and which cells it may enter, as the kernels take it (metres): the cell
    size, the distance at or below which a cell is refused (:attr:`SearchParams.threshold`),
    ``D`` and ``p`` of the module docstring."""

    meters_per_cell: float
    clearance: float
    max_distance: float
    exponent: float


class SearchArrays(NamedTuple):
    """A search's per-cell arrays and its heap (:class:`Workspace`) as the kernels take them."""

    g: np.ndarray
    parent: np.ndarray
    state: np.ndarray
    hf: np.ndarray
    hh: np.ndarray
    hn: np.ndarray
    pos: np.ndarray


class PlanningMap(NamedTuple):
    """The map a plan runs on: the obstacle ``dist`` array (float32, [y, x]), the ``regions``
    of passable cells, the ALT ``landmarks`` costs (rows; none: shape (0, 0)) and the origin."""

    dist: np.ndarray
    regions: np.ndarray
    landmarks: np.ndarray
    origin_x: float
    origin_y: float


@njit(cache=True)
def _search(dist, cost, starts, goal, goal_mask, lm, ws, gen):
    """A* from the flat cells ``starts`` (cost 0 each) over ``dist`` with the :class:`StepCost`
    ``cost``, in the :class:`SearchArrays` ``ws`` stamped ``gen``. It stops at ``goal`` when ``goal >= 0``,
    else at the first cell settled with ``goal_mask`` set (Dijkstra) when a mask is given, else
    it settles every reachable cell. Returns (the cell it stopped at or -1, cells expanded).

    Toward a goal the heuristic is the octile distance, raised by the landmark bound
    ``lm[j, goal] - lm[j, n]`` for each row ``j`` of ``lm`` (costs from landmarks, see
    ``Planner``): both are lower bounds of the cost to the goal and consistent, so is their max.

    ``state`` is ``2 * gen`` for cells whose ``g`` and ``parent`` are set in this search and
    ``2 * gen + 1`` for settled ones, so nothing needs clearing between searches. The open set
    is a binary heap with decrease-key (``hf`` f, ``hh`` h, ``hn`` cell, ``pos`` each cell's slot),
    ordered by f and, on equal f, by the smaller h (the deeper cell); it holds each cell once,
    so its arrays need one slot per cell."""
    mpc, clear, max_d, expo = cost.meters_per_cell, cost.clearance, cost.max_distance, cost.exponent
    g, parent, state, hf, hh, hn, pos = ws.g, ws.parent, ws.state, ws.hf, ws.hh, ws.hn, ws.pos
    h, w = dist.shape
    use_mask = goal_mask.size == h * w
    gx = goal % w if goal >= 0 else 0
    gy = goal // w if goal >= 0 else 0
    span = max_d - clear
    diag = SQRT2 * mpc
    octile_k = (SQRT2 - 1.0) * mpc
    op = 2 * gen
    done = op + 1
    n_lm = lm.shape[0] if goal >= 0 else 0
    lm_goal = np.empty(n_lm)
    for j in range(n_lm):
        lm_goal[j] = lm[j, goal]
    size = 0
    for start in starts:
        if state[start] == op:
            continue
        g[start] = 0.0
        parent[start] = -1
        state[start] = op
        # every start has f = h; a Dijkstra's starts all have 0, so the heap order holds
        hf[size] = 0.0
        hh[size] = 0.0
        hn[size] = start
        pos[start] = size
        size += 1
    expanded = 0
    while size > 0:
        c = hn[0]
        size -= 1
        if size > 0:
            # move the last entry to the root and sift it down
            f0 = hf[size]
            h0 = hh[size]
            n0 = hn[size]
            i = 0
            while True:
                child = 2 * i + 1
                if child >= size:
                    break
                if child + 1 < size and (hf[child + 1] < hf[child] or (
                        hf[child + 1] == hf[child] and hh[child + 1] < hh[child])):
                    child += 1
                if hf[child] < f0 or (hf[child] == f0 and hh[child] < h0):
                    hf[i] = hf[child]
                    hh[i] = hh[child]
                    hn[i] = hn[child]
                    pos[hn[i]] = i
                    i = child
                else:
                    break
            hf[i] = f0
            hh[i] = h0
            hn[i] = n0
            pos[n0] = i
        state[c] = done
        expanded += 1
        if c == goal or (use_mask and goal_mask[c]):
            return c, expanded
        cx = c % w
        cy = c // w
        gc = g[c]
        for k in range(8):
            nx = cx + _DX[k]
            ny = cy + _DY[k]
            if nx < 0 or ny < 0 or nx >= w or ny >= h:
                continue
            nb = ny * w + nx
            st = state[nb]
            if st == done:
                continue
            d = dist[ny, nx]
            if d <= clear:
                continue
            if k >= 4:
                if dist[cy, nx] <= clear or dist[ny, cx] <= clear:
                    continue
                step = diag
            else:
                step = mpc
            if d < max_d:
                r = (max_d - d) / span
                # pow() would be most of a step's time; the usual exponents 1 and 2 skip it
                if expo == 2.0:
                    r = r * r
                elif expo != 1.0:
                    r = r ** expo
                step *= 1.0 + r
            ng = gc + step
            if st != op:
                hv = 0.0
                if goal >= 0:
                    ax = abs(nx - gx)
                    ay = abs(ny - gy)
                    hv = max(ax, ay) * mpc + min(ax, ay) * octile_k
                    for j in range(n_lm):
                        v = lm_goal[j] - lm[j, nb]
                        if v > hv:
                            hv = v
                i = size
                size += 1
            elif ng < g[nb]:
                i = pos[nb]
                hv = hh[i]
            else:
                continue
            g[nb] = ng
            parent[nb] = c
            state[nb] = op
            # sift up from slot i (a new last slot, or the cell's own after a decrease)
            f = ng + hv
            while i > 0:
                up = (i - 1) >> 1
                if f < hf[up] or (f == hf[up] and hv < hh[up]):
                    hf[i] = hf[up]
                    hh[i] = hh[up]
                    hn[i] = hn[up]
                    pos[hn[i]] = i
                    i = up
                else:
                    break
            hf[i] = f
            hh[i] = hv
            hn[i] = nb
            pos[nb] = i
    return -1, expanded


@njit(cache=True)
def _trace(parent, end):
    """Flat cells from the search's start to ``end`` along ``parent``."""
    n = 1
    c = end
    while parent[c] >= 0:
        c = parent[c]
        n += 1
    out = np.empty(n, np.int64)
    c = end
    for i in range(n - 1, -1, -1):
        out[i] = c
        c = parent[c]
    return out


@njit(cache=True)
def _farthest(score, labels, n_labels):
    """Per label 1..n_labels, the flat cell of the largest finite ``score`` (-1 for none)."""
    best = np.full(n_labels + 1, -np.inf)
    arg = np.full(n_labels + 1, -1, np.int64)
    for c in range(score.size):
        r = labels[c]
        if r > 0 and score[c] < np.inf and score[c] > best[r]:
            best[r] = score[c]
            arg[r] = c
    return arg[1:]


@njit(cache=True)
def _segment_clear(dist, x0, y0, x1, y1, floor, skip_first=False):
    """Whether every cell that the segment between the centres of cells (x0, y0) and (x1, y1)
    touches (a supercover: both cells where it passes a corner) has distance >= ``floor``,
    the first cell excepted when ``skip_first``."""
    nx = abs(x1 - x0)
    ny = abs(y1 - y0)
    sx = 1 if x1 > x0 else -1
    sy = 1 if y1 > y0 else -1
    x = x0
    y = y0
    if dist[y, x] < floor and not skip_first:
        return False
    ix = 0
    iy = 0
    while ix < nx or iy < ny:
        e = (1 + 2 * ix) * ny - (1 + 2 * iy) * nx
        if e == 0:
            if dist[y, x + sx] < floor or dist[y + sy, x] < floor:
                return False
            x += sx
            y += sy
            ix += 1
            iy += 1
        elif e < 0:
            x += sx
            ix += 1
        else:
            y += sy
            iy += 1
        if dist[y, x] < floor:
            return False
    return True


@njit(cache=True)
def _simplify(path, dist, w, clear, max_d):
    """Indices into the flat cell ``path`` of the waypoints kept (see the module docstring)."""
    n = path.size
    if n <= 2:
        return np.arange(n)
    # turns: the cells where the step direction changes, and the two ends
    turns = np.empty(n, np.int64)
    m = 0
    turns[m] = 0
    m += 1
    for i in range(1, n - 1):
        if path[i] - path[i - 1] != path[i + 1] - path[i]:
            turns[m] = i
            m += 1
    turns[m] = n - 1
    m += 1
    keep = np.empty(m, np.int64)
    kept = 0
    keep[kept] = 0
    kept += 1
    a = 0
    t = 1
    while t < m:
        ax = path[a] % w
        ay = path[a] // w
        running = max_d
        best = t
        j = t
        while j < m:
            # the smallest distance of the path's cells from the anchor to turn j, capped at max_d
            for i in range(turns[j - 1], turns[j] + 1):
                c = path[i]
                dc = dist[c // w, c % w]
                if dc < running:
                    running = dc
            floor = running
            if floor <= clear:
                floor = clear * (1.0 + 1e-6)
            if _segment_clear(dist, ax, ay, path[turns[j]] % w, path[turns[j]] // w, floor):
                best = j
                j += 1
            else:
                break
        a = turns[best]
        keep[kept] = a
        kept += 1
        t = best + 1
    return keep[:kept]


@njit(cache=True)
def _poses(path, dist, cost, origin, start, goal):
    """(n, 3) poses x, y, theta of the simplified ``path`` on ``dist`` (origin (x, y) m): the
    ``start`` pose, kept cell centres, the ``goal`` pose; each theta toward the next pose, the
    last the goal's (wrapped to (-pi, pi])."""
    w = dist.shape[1]
    mpc = cost.meters_per_cell
    ox, oy = origin
    sx, sy, sth = start
    gx, gy, gth = goal
    keep = _simplify(path, dist, w, cost.clearance, cost.max_distance)
    inner = keep.size - 2 if keep.size >= 2 else 0
    n = inner + 2
    out = np.empty((n, 3))
    out[0, 0] = sx
    out[0, 1] = sy
    for i in range(inner):
        c = path[keep[i + 1]]
        out[i + 1, 0] = (c % w + 0.5) * mpc + ox
        out[i + 1, 1] = (c // w + 0.5) * mpc + oy
    out[n - 1, 0] = gx
    out[n - 1, 1] = gy
    for i in range(n - 1):
        dx = out[i + 1, 0] - out[i, 0]
        dy = out[i + 1, 1] - out[i, 1]
        th = sth if dx == 0.0 and dy == 0.0 else math.atan2(dy, dx)
        out[i, 2] = wrap(th)
    out[n - 1, 2] = wrap(gth)
    return out


@njit(cache=True)
def _cell32(x, y, ox, oy, mpc):
    """World -> cell in float32 arithmetic (see world_to_cell32)."""
    return (cell_coordinate(np.float32(x), np.float32(ox), np.float32(mpc)),
            cell_coordinate(np.float32(y), np.float32(oy), np.float32(mpc)))


@njit(cache=True)
def _end_cell(dist, x, y, ox, oy, mpc, clear):
    """The flat cell of a path end, or -1 when it lies outside the map or is not passable."""
    h, w = dist.shape
    cx, cy = _cell32(x, y, ox, oy, mpc)
    if x < ox or y < oy or cx < 0 or cy < 0 or cx >= w or cy >= h or dist[cy, cx] <= clear:
        return -1
    return cy * w + cx


@njit(cache=True)
def _plan(pmap, cost, ws, gen, start, goal):
    """Planner.plan in one compiled call on the :class:`PlanningMap` from pose ``start`` to
    pose ``goal`` (x, y, theta): returns (status, cells expanded, cost, poses, cell path);
    status 0 found, 1 bad start, 2 bad goal, 3 start and goal in separate regions, 4 no path."""
    dist, regions, ox, oy = pmap.dist, pmap.regions, pmap.origin_x, pmap.origin_y
    mpc, clear = cost.meters_per_cell, cost.clearance
    sx, sy = start[0], start[1]
    gx, gy = goal[0], goal[1]
    none = np.empty((0, 3))
    empty = np.empty(0, np.int64)
    s = _end_cell(dist, sx, sy, ox, oy, mpc, clear)
    if s < 0:
        return 1, 0, np.inf, none, empty
    t = _end_cell(dist, gx, gy, ox, oy, mpc, clear)
    if t < 0:
        return 2, 0, np.inf, none, empty
    w = dist.shape[1]
    if regions[s // w, s % w] != regions[t // w, t % w]:
        return 3, 0, np.inf, none, empty
    starts = np.empty(1, np.int64)
    starts[0] = s
    end, expanded = _search(dist, cost, starts, t, np.zeros(0, np.bool_), pmap.landmarks, ws, gen)
    if end < 0:
        return 4, expanded, np.inf, none, empty
    flat = _trace(ws.parent, end)
    poses = _poses(flat, dist, cost, (ox, oy), start, goal)
    return 0, expanded, ws.g[end], poses, flat


# ----- plain functions over arrays -----------------------------------------------------------

@dataclass(frozen=True)
class SearchParams:
    """What makes a cell passable and what a step costs (metres)."""

    clearance: float               # m; cells at this distance from an obstacle or closer are refused
    max_distance_with_cost: float  # m; cells farther than this cost only their length
    cost_exponent: float

    @classmethod
    def from_config(cls, planner: PlannerConfig, robot_radius: float | None = None) -> "SearchParams":
        """Clearance is the larger of the robot radius and ``min_distance_to_obstacle``."""
        radius = planner.robot_radius if robot_radius is None else robot_radius
        return cls(max(radius, planner.min_distance_to_obstacle), planner.max_distance_with_cost,
                   planner.cost_exponent)

    @property
    def threshold(self) -> float:
        """The distance at or below which a cell is refused (the clearance, rounding-safe)."""
        return self.clearance * (1.0 + _CLEARANCE_RTOL)

    def step_cost(self, meters_per_cell: float) -> StepCost:
        """These parameters on cells of ``meters_per_cell`` m, as the kernels take them."""
        return StepCost(float(meters_per_cell), self.threshold, float(self.max_distance_with_cost),
                        float(self.cost_exponent))


class Workspace:
    """The search's per-cell arrays and its heap, reused across searches on grids of one size."""

    def __init__(self, n_cells: int) -> None:
        self.g = np.empty(n_cells)
        self.parent = np.empty(n_cells, np.int32)
        self.state = np.zeros(n_cells, np.int32)
        self.hf = np.empty(n_cells)
        self.hh = np.empty(n_cells)
        self.hn = np.empty(n_cells, np.int32)
        self.pos = np.empty(n_cells, np.int32)
        self.gen = 0
        self.arrays = SearchArrays(self.g, self.parent, self.state, self.hf, self.hh, self.hn, self.pos)

    def search(self, dist: np.ndarray, meters_per_cell: float, params: "SearchParams",
               start: int | np.ndarray, goal: int, goal_mask: np.ndarray,
               landmarks: np.ndarray | None = None) -> tuple[int, int]:
        """Run the kernel (see ``_search``) in a fresh generation from one flat cell or many."""
        self.next_generation()
        starts = np.atleast_1d(np.asarray(start, dtype=np.int64))
        return _search(dist, params.step_cost(meters_per_cell), starts, goal, goal_mask,
                       _NO_LANDMARKS if landmarks is None else landmarks, self.arrays, self.gen)

    def next_generation(self) -> int:
        """A fresh stamp: every cell counts as unvisited without clearing ``state``."""
        self.gen += 1
        if 2 * self.gen + 1 >= 2**31:
            self.state[:] = 0
            self.gen = 1
        return self.gen

    def reached(self) -> np.ndarray:
        """Flat mask of the cells the last search gave a cost."""
        return (self.state >> 1) == self.gen


_NO_MASK = np.zeros(0, np.bool_)
_NO_LANDMARKS = np.zeros((0, 0))


def _workspace(dist: np.ndarray, ws: Workspace | None) -> Workspace:
    if ws is None or ws.g.size != dist.size:
        return Workspace(dist.size)
    return ws


def _as_dist(dist: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(dist, dtype=np.float32)


@dataclass(frozen=True)
class CellPath:
    """A search's answer: ``cells`` (n, 2) int (x, y) from start to goal, empty when none."""

    cells: np.ndarray
    cost: float      # m, weighted by the obstacle cost; inf when no path
    expanded: int    # cells taken off the heap

    @property
    def found(self) -> bool:
        return len(self.cells) > 0


def _cell_path(end: int, expanded: int, ws: Workspace, w: int) -> CellPath:
    if end < 0:
        return CellPath(np.zeros((0, 2), np.int64), math.inf, expanded)
    flat = _trace(ws.parent, end)
    return CellPath(np.stack((flat % w, flat // w), axis=1), float(ws.g[end]), expanded)


def passable(dist: np.ndarray, cell: tuple[int, int], params: SearchParams) -> bool:
    """Whether cell (x, y) is inside the grid and farther than the clearance from obstacles."""
    x, y = cell
    h, w = dist.shape
    return 0 <= x < w and 0 <= y < h and float(dist[y, x]) > params.threshold


def astar_cells(dist: np.ndarray, meters_per_cell: float, start: tuple[int, int],
                goal: tuple[int, int], params: SearchParams,
                workspace: Workspace | None = None) -> CellPath:
    """Cheapest 8-connected cell path from ``start`` to ``goal`` (cells (x, y)) over the
    obstacle distance array ``dist`` (metres, [y, x]); empty when either end is not passable
    or no path exists."""
    dist = _as_dist(dist)
    if not (passable(dist, start, params) and passable(dist, goal, params)):
        return CellPath(np.zeros((0, 2), np.int64), math.inf, 0)
    ws = _workspace(dist, workspace)
    w = dist.shape[1]
    end, expanded = ws.search(dist, meters_per_cell, params, start[1] * w + start[0],
                              goal[1] * w + goal[0], _NO_MASK)
    return _cell_path(end, expanded, ws, w)


def nearest_goal(dist: np.ndarray, meters_per_cell: float, start: tuple[int, int],
                 goals: np.ndarray, params: SearchParams,
                 workspace: Workspace | None = None) -> CellPath:
    """Cheapest cell path from ``start`` to whichever cell of the boolean (h, w) mask ``goals``
    costs least to reach (Dijkstra, stopped at the first goal settled)."""
    dist = _as_dist(dist)
    goals = np.ascontiguousarray(goals, dtype=np.bool_)
    if goals.shape != dist.shape:
        raise ValueError(f"goal mask shape {goals.shape} differs from the grid's {dist.shape}")
    if not passable(dist, start, params) or not goals.any():
        return CellPath(np.zeros((0, 2), np.int64), math.inf, 0)
    ws = _workspace(dist, workspace)
    w = dist.shape[1]
    end, expanded = ws.search(dist, meters_per_cell, params, start[1] * w + start[0], -1,
                              goals.ravel())
    return _cell_path(end, expanded, ws, w)


@dataclass(frozen=True)
class CostField:
    """Cost-to-go from one start over the whole grid (metres weighted; inf where unreachable)."""

    start: tuple[int, int]
    cost: np.ndarray = field(repr=False)    # float64 (h, w)
    parent: np.ndarray = field(repr=False)  # int32 flat parent per cell, -1 at start/unreached

    def reachable(self) -> np.ndarray:
        return np.isfinite(self.cost)

    def path_to(self, cell: tuple[int, int]) -> CellPath:
        """The cheapest cell path from the start to ``cell`` (empty when unreachable)."""
        x, y = cell
        h, w = self.cost.shape
        if not (0 <= x < w and 0 <= y < h) or not np.isfinite(self.cost[y, x]):
            return CellPath(np.zeros((0, 2), np.int64), math.inf, 0)
        flat = _trace(self.parent, y * w + x)
        return CellPath(np.stack((flat % w, flat // w), axis=1), float(self.cost[y, x]), 0)


def cost_to_go(dist: np.ndarray, meters_per_cell: float, start: tuple[int, int],
               params: SearchParams, workspace: Workspace | None = None) -> CostField:
    """Dijkstra from ``start`` over every passable cell, in one compiled call."""
    dist = _as_dist(dist)
    h, w = dist.shape
    if not passable(dist, start, params):
        return CostField(start, np.full((h, w), np.inf), np.full(h * w, -1, np.int32))
    ws = _workspace(dist, workspace)
    ws.search(dist, meters_per_cell, params, start[1] * w + start[0], -1, _NO_MASK)
    reached = ws.reached()
    cost = np.where(reached, ws.g, np.inf).reshape(h, w)
    parent = np.where(reached, ws.parent, -1).astype(np.int32)
    return CostField(start, cost, parent)


def simplify(cells: np.ndarray, dist: np.ndarray, params: SearchParams) -> np.ndarray:
    """The waypoints (rows of ``cells``) kept by the path simplification."""
    dist = _as_dist(dist)
    w = dist.shape[1]
    if len(cells) == 0:
        return cells
    flat = cells[:, 1] * w + cells[:, 0]
    keep = _simplify(flat.astype(np.int64), dist, w, params.threshold, params.max_distance_with_cost)
    return cells[keep]


def segment_clear(dist: np.ndarray, a: tuple[int, int], b: tuple[int, int], params: SearchParams,
                  skip_first: bool = False) -> bool:
    """Whether the straight segment between the centres of cells ``a`` and ``b`` touches only
    passable cells (``a`` itself excepted when ``skip_first``); False when an end is off the grid."""
    dist = _as_dist(dist)
    h, w = dist.shape
    for x, y in (a, b):
        if not (0 <= x < w and 0 <= y < h):
            return False
    return bool(_segment_clear(dist, int(a[0]), int(a[1]), int(b[0]), int(b[1]),
                               np.nextafter(np.float32(params.threshold), np.float32(np.inf)),
                               skip_first))


# ----- the planner object: poses in, poses out -----------------------------------------------

def world_to_cell32(x: float, y: float, origin_x: float, origin_y: float,
                    meters_per_cell: float) -> tuple[int, int]:
    """World metres -> cell (x, y) in float32 arithmetic: the lab's ``global_position_to_grid_cell``
    on the float32 poses of ``pose_xyt_t``. It differs from a float64 conversion only for points
    on a cell boundary (the lab's test poses -0.05 and -7.45 on a -7.5 origin are such points),
    and there it puts them where the lab does."""
    f32 = np.float32
    return world_to_cell(f32(x), f32(y), f32(origin_x), f32(origin_y), f32(meters_per_cell))


def _pose(p) -> tuple[float, float, float]:
    t = tuple(float(v) for v in p)
    return (t[0], t[1], t[2] if len(t) > 2 else 0.0)


@dataclass(eq=False)
class Plan:
    """A planning answer: the poses (the start alone when there is no path), why not, and the
    cell path the search found before simplification."""

    poses: np.ndarray          # (n, 3) x, y, theta; the first pose is the start
    utime: int = 0
    reason: str = ""           # empty when a path was found
    cost: float = math.inf     # m, weighted by the obstacle cost
    expanded: int = 0          # cells the search took off its heap
    flat: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False)
    width: int = 1

    @property
    def found(self) -> bool:
        return len(self.poses) > 1

    @property
    def cells(self) -> np.ndarray:
        """(n, 2) cells (x, y) of the search's path, start to goal."""
        return np.stack((self.flat % self.width, self.flat // self.width), axis=1)


class Planner:
    """The lab's ``MotionPlanner``: :meth:`set_map` once per map, then :meth:`plan` many times.

    ``set_map`` builds the distance grid and labels the connected regions of passable cells
    (4-connected: a diagonal step needs both orthogonal cells passable, so 8-connected moves
    reach exactly these regions); both are rebuilt only when the map's version changes (a
    caller-given version such as the SLAM map's utime, else the map's content). A start and
    goal in different regions fail at once, without a search. With ``landmarks`` > 0 the
    first ``plan`` on a map (or :meth:`prepare`) also floods the map from that many ALT
    landmarks per region, whose costs tighten the heuristic: it pays when a map is planned on
    many times (it costs ``landmarks + 1`` Dijkstra floods of the free space)."""

    def __init__(self, params: SearchParams, robot_radius: float, unknown_is_obstacle: bool = True,
                 landmarks: int = 0) -> None:
        self.params = params
        self.robot_radius = robot_radius
        self.unknown_is_obstacle = unknown_is_obstacle
        self.n_landmarks = landmarks
        self.grid: OccupancyGrid | None = None
        self.distances: ObstacleDistanceGrid | None = None
        # the map's arrays, empty until set_map (every use goes through _require_map first)
        self.regions: np.ndarray = np.zeros((0, 0), np.int32)
        self.landmarks: np.ndarray = _NO_LANDMARKS  # (k, cells) costs from the landmarks
        self._n_regions = 0
        self._landmarks_ready = True
        self._auto_landmarks = True
        self._cells: np.ndarray = np.zeros((0, 0), np.int8)  # the map the distances were made from
        self._dist: np.ndarray = np.zeros((0, 0))
        self._version: object = None
        self._ws = Workspace(0)
        self._plan = BoundKernel(_plan)  # a plan is small: numba's typing of its records was a sixth of it
        self._records: tuple[PlanningMap, StepCost, SearchArrays] | None = None
        self._records_of: tuple[object, object] = (None, None)

    @classmethod
    def from_config(cls, config: Config, robot_radius: float | None = None) -> "Planner":
        radius = config.planner.robot_radius if robot_radius is None else robot_radius
        return cls(SearchParams.from_config(config.planner, radius), radius,
                   config.planner.unknown_is_obstacle, config.planner.landmarks)

    def set_map(self, grid: OccupancyGrid, version: object = None) -> bool:
        """Use ``grid``; returns whether the distance grid changed. A map on the same cells as
        the last one (same size, origin and cell size: SLAM's growing map) is brought up to
        date where it changed (:meth:`update`), any other is built afresh."""
        key = version if version is not None else (
            grid.origin_x, grid.origin_y, grid.meters_per_cell, grid.cells.shape, hash(grid.cells.tobytes()))
        self.grid = grid
        if self.distances is not None and key == self._version:
            return False
        same_cells = (self.distances is not None and self._cells.shape == grid.cells.shape
                      and (self.distances.origin_x, self.distances.origin_y, self.distances.meters_per_cell)
                      == (grid.origin_x, grid.origin_y, grid.meters_per_cell))
        self._version = key
        if same_cells:
            return self.update(grid)
        self.distances = ObstacleDistanceGrid(
            grid.origin_x, grid.origin_y, grid.meters_per_cell,
            obstacle_distances(grid.cells, grid.meters_per_cell, self.unknown_is_obstacle))
        self._dist = self.distances.distances
        self._cells = grid.cells.copy()
        if self._ws.g.size != self._dist.size:
            self._ws = Workspace(self._dist.size)
        self._label()
        self._landmarks_ready = self.n_landmarks <= 0
        self._auto_landmarks = True
        self.landmarks = _NO_LANDMARKS
        return True

    def update(self, grid: OccupancyGrid) -> bool:
        """Bring the distance grid and regions up to date with ``grid``, on the same cells as
        the current map, where its cells changed
        (:func:`~botlab.planning.obstacle_distance_grid.update_obstacle_distances`, exact up to
        the distances the search compares), and relabel the regions. The landmark costs stay
        while no distance grew (only obstacles came: every cost rose or stayed, so the old
        landmark bounds still hold); otherwise they are dropped and plans use the octile
        heuristic until :meth:`prepare` is called, so no plan waits for the floods. Returns
        whether anything changed."""
        self._require_map()
        changed = self._cells != grid.cells
        if not changed.any():
            return False
        reach = max(self.params.max_distance_with_cost, self.params.threshold) + 2 * grid.meters_per_cell
        before = self._dist.copy() if self._landmarks_ready and self.landmarks.size else None
        rows, cols = update_obstacle_distances(self._dist, grid.cells, changed, grid.meters_per_cell, reach,
                                               self.unknown_is_obstacle)
        self._cells[rows, cols] = grid.cells[rows, cols]
        self._label()
        if before is not None and np.any(np.minimum(self._dist[rows, cols], reach)
                                         > np.minimum(before[rows, cols], reach)):
            self.landmarks = _NO_LANDMARKS
            self._landmarks_ready = False
            self._auto_landmarks = False
        return True

    def _label(self) -> None:
        self.regions, self._n_regions = ndimage.label(self._dist > self.params.threshold)

    def prepare(self) -> None:
        """Compute the landmark costs of the current map if not yet done (``plan`` does this on
        its first call on a newly built map, not after :meth:`update` dropped them; a caller
        that times plans, as the lab's harness times ``planPath`` after ``setMap``, calls it
        after :meth:`set_map`)."""
        self._require_map()
        if not self._landmarks_ready:
            self.landmarks = self._landmark_costs(self._n_regions)
            self._landmarks_ready = True

    def _landmark_costs(self, n_regions: int) -> np.ndarray:
        """ALT landmarks (Goldberg & Harrelson 2005), chosen farthest-first in every region:
        row j holds the cost from region r's j-th landmark to each cell of region r (one
        multi-source Dijkstra per row, the regions being apart). Then for cells n, t of one
        region d(L, t) <= d(L, n) + d(n, t), so ``lm[j, t] - lm[j, n]`` is a consistent lower
        bound of the cost from n to t (the step costs are directed, so only this sense holds)."""
        labels = self.regions.ravel()
        if n_regions == 0:
            return _NO_LANDMARKS
        _, first = np.unique(labels, return_index=True)
        sources = first[1:] if labels[first[0]] == 0 else first  # one seed cell per region
        rows = []
        score = self._flood(sources)
        for _ in range(self.n_landmarks):
            sources = _farthest(score, labels, n_regions)
            row = self._flood(sources[sources >= 0])
            rows.append(row)
            score = row if len(rows) == 1 else np.minimum(score, row)
        return np.stack(rows)

    def _flood(self, sources: np.ndarray) -> np.ndarray:
        """Dijkstra costs from the nearest of ``sources`` (flat cells) to every cell."""
        ws = self._ws
        ws.search(self._dist, self._require_map().meters_per_cell, self.params, sources, -1, _NO_MASK)
        return np.where(ws.reached(), ws.g, np.inf)

    def _require_map(self) -> ObstacleDistanceGrid:
        if self.distances is None:
            raise RuntimeError("Planner.set_map must be called before planning")
        return self.distances

    def _require_grid(self) -> OccupancyGrid:
        self._require_map()
        assert self.grid is not None  # set_map sets it with the distances
        return self.grid

    def check(self, x: float, y: float, what: str) -> tuple[tuple[int, int], str]:
        """The cell of world point (x, y), and why no path can end there ('' when one can)."""
        dg = self._require_map()
        cx, cy = world_to_cell32(x, y, dg.origin_x, dg.origin_y, dg.meters_per_cell)
        # int() truncates toward zero, so a point just below the origin lands in cell 0: test
        # the point itself too
        if not (0 <= cx < dg.width and 0 <= cy < dg.height) or x < dg.origin_x or y < dg.origin_y:
            return (cx, cy), (f"{what} ({x:.3f}, {y:.3f}) is outside the map "
                              f"[{dg.origin_x:g}, {dg.origin_x + dg.width * dg.meters_per_cell:g}) x "
                              f"[{dg.origin_y:g}, {dg.origin_y + dg.height * dg.meters_per_cell:g})")
        d = float(self._dist[cy, cx])
        if d > self.params.threshold:
            return (cx, cy), ""
        value = int(self._require_grid().cells[cy, cx])
        if value > 0:
            return (cx, cy), f"{what} ({x:.3f}, {y:.3f}) is in a wall (cell ({cx}, {cy}) has log-odds {value})"
        if value == 0 and self.unknown_is_obstacle:
            return (cx, cy), f"{what} ({x:.3f}, {y:.3f}) is in unknown space (cell ({cx}, {cy}))"
        return (cx, cy), (f"{what} ({x:.3f}, {y:.3f}) is {d:.3f} m from the nearest obstacle, "
                          f"within the clearance {self.params.clearance:g} m")

    def plan(self, start, goal, utime: int = 0) -> Plan:
        """Path from pose ``start`` to pose ``goal`` (each (x, y[, theta]))."""
        dg = self._require_map()
        if self._auto_landmarks:
            self.prepare()
        sx, sy, sth = _pose(start)
        gx, gy, gth = _pose(goal)
        ws = self._ws
        ws.next_generation()
        p = self.params
        records = self._plan_records(dg)
        # the records' arrays fix the types; the rest is floats and ints built here
        status, expanded, cost, poses, flat = self._plan(records, *records, ws.gen, (sx, sy, sth),
                                                         (gx, gy, gth))
        if status == 0:
            return Plan(poses, utime, "", float(cost), expanded, flat, self._dist.shape[1])
        if status == 1:
            why = self.check(sx, sy, "start")[1]
        elif status == 2:
            why = self.check(gx, gy, "goal")[1]
        elif status == 3:
            why = (f"no path from ({sx:.3f}, {sy:.3f}) to ({gx:.3f}, {gy:.3f}): no passage "
                   f"with {p.clearance:g} m clearance joins them")
        else:
            why = (f"no path from ({sx:.3f}, {sy:.3f}) to ({gx:.3f}, {gy:.3f}) with "
                   f"{p.clearance:g} m clearance")
        return self._no_path(sx, sy, sth, utime, why, expanded)

    def _plan_records(self, dg: ObstacleDistanceGrid) -> tuple[PlanningMap, StepCost, SearchArrays]:
        """The map, step cost and search arrays :func:`_plan` takes, made again only when one
        of the arrays or parameters behind them was replaced."""
        lm = self.landmarks if self._landmarks_ready else _NO_LANDMARKS
        r = self._records
        if (r is None or r[0].dist is not self._dist or r[0].regions is not self.regions
                or r[0].landmarks is not lm or r[2] is not self._ws.arrays
                or self._records_of[0] is not self.params or self._records_of[1] is not dg):
            self._records_of = (self.params, dg)
            r = self._records = (PlanningMap(self._dist, self.regions, lm, float(dg.origin_x), float(dg.origin_y)),
                                 self.params.step_cost(dg.meters_per_cell), self._ws.arrays)
        return r

    def escape_start(self, pose, radius: float) -> tuple[float, float, float] | None:
        """Where to plan from: ``pose`` itself, or, when the robot stands closer to a wall than
        the clearance (SLAM noise, a tight turn, a push), the nearest passable known-free cell
        centre within ``radius`` m; None when there is none."""
        _cell, why = self.check(pose[0], pose[1], "start")
        if not why:
            return tuple(pose)
        dg = self._require_map()
        ok = dg.distances > self.params.threshold
        if self.unknown_is_obstacle:
            ok &= self._require_grid().cells < 0
        ys, xs = np.nonzero(ok)
        if len(xs) == 0:
            return None
        wx = (xs + 0.5) * dg.meters_per_cell + dg.origin_x
        wy = (ys + 0.5) * dg.meters_per_cell + dg.origin_y
        d2 = (wx - pose[0]) ** 2 + (wy - pose[1]) ** 2
        i = int(np.argmin(d2))
        if d2[i] > radius ** 2:
            return None
        return float(wx[i]), float(wy[i]), pose[2]

    def plan_escaping(self, pose, goal, radius: float, utime: int = 0) -> Plan:
        """:meth:`plan` from :meth:`escape_start`; a path planned from an escape cell starts at
        ``pose`` (the robot first backs out of the clearance to that cell)."""
        start = self.escape_start(pose, radius)
        plan = self.plan(start if start is not None else pose, goal, utime)
        if plan.found and start is not None and start[:2] != tuple(pose[:2]):
            x, y = pose[0], pose[1]
            first = plan.poses[0]
            head = np.array([[x, y, math.atan2(first[1] - y, first[0] - x)]])
            plan = replace(plan, poses=np.concatenate([head, plan.poses]))
        return plan

    def plan_to_nearest(self, start, goals: np.ndarray, utime: int = 0) -> Plan:
        """Path from pose ``start`` to the cheapest-to-reach cell of the (h, w) boolean mask
        ``goals``, ending at that cell's centre."""
        dg = self._require_map()
        sx, sy, sth = _pose(start)
        s_cell, why = self.check(sx, sy, "start")
        if why:
            return self._no_path(sx, sy, sth, utime, why)
        goals = np.ascontiguousarray(goals, dtype=np.bool_)
        if goals.shape != self._dist.shape:
            raise ValueError(f"goal mask shape {goals.shape} differs from the grid's {self._dist.shape}")
        w = self._dist.shape[1]
        end, expanded = self._ws.search(self._dist, dg.meters_per_cell, self.params,
                                        s_cell[1] * w + s_cell[0], -1, goals.ravel())
        if end < 0:
            return self._no_path(sx, sy, sth, utime, "no goal cell is reachable", expanded)
        ex, ey = dg.cell_to_world(end % w, end // w)
        return self._finish(end, expanded, (sx, sy, sth), (ex, ey, 0.0), utime)

    def cost_to_go(self, start) -> CostField:
        """Dijkstra cost-to-go from pose ``start`` over the current map (all inf when the start
        is not passable)."""
        dg = self._require_map()
        sx, sy, _ = _pose(start)
        cell, why = self.check(sx, sy, "start")
        if why:
            h, w = self._dist.shape
            return CostField(cell, np.full((h, w), np.inf), np.full(h * w, -1, np.int32))
        return cost_to_go(self._dist, dg.meters_per_cell, cell, self.params, self._ws)

    def path_from_field(self, field_: CostField, start, goal, utime: int = 0) -> Plan:
        """The path to ``goal``'s cell read off a :meth:`cost_to_go` field taken from ``start``."""
        dg = self._require_map()
        sx, sy, sth = _pose(start)
        gx, gy, gth = _pose(goal)
        cx, cy = dg.world_to_cell(gx, gy)
        h, w = field_.cost.shape
        if not (0 <= cx < w and 0 <= cy < h) or not np.isfinite(field_.cost[cy, cx]):
            return self._no_path(sx, sy, sth, utime, f"goal ({gx:.3f}, {gy:.3f}) is not reachable")
        flat = _trace(field_.parent, cy * w + cx)
        return self._poses_plan(flat, float(field_.cost[cy, cx]), 0, (sx, sy, sth), (gx, gy, gth), utime)

    def path_blocked(self, poses: np.ndarray, from_index: int = 0) -> bool:
        """Whether the current map blocks the path ``poses`` ((n, 3) x, y, theta) from pose
        ``from_index`` on: a segment touches a cell within the clearance or leaves the map. The
        cell of the first pose checked is excepted: the robot stands there, perhaps nearer a
        wall than the clearance."""
        dg = self._require_map()
        cells = [world_to_cell32(x, y, dg.origin_x, dg.origin_y, dg.meters_per_cell)
                 for x, y in np.asarray(poses, dtype=float)[from_index:, :2].tolist()]
        return any(not segment_clear(self._dist, a, b, self.params, skip_first=(i == 0))
                   for i, (a, b) in enumerate(zip(cells[:-1], cells[1:])))

    def _finish(self, end: int, expanded: int, start, goal, utime: int) -> Plan:
        if end < 0:
            return self._no_path(start[0], start[1], start[2], utime, (
                f"no path from ({start[0]:.3f}, {start[1]:.3f}) to ({goal[0]:.3f}, {goal[1]:.3f}) "
                f"with {self.params.clearance:g} m clearance"), expanded)
        flat = _trace(self._ws.parent, end)
        return self._poses_plan(flat, float(self._ws.g[end]), expanded, start, goal, utime)

    def _poses_plan(self, flat: np.ndarray, cost: float, expanded: int, start, goal, utime: int) -> Plan:
        dg = self._require_map()
        poses = _poses(flat, self._dist, self.params.step_cost(dg.meters_per_cell),
                       (float(dg.origin_x), float(dg.origin_y)), tuple(map(float, start[:3])),
                       tuple(map(float, goal[:3])))
        return Plan(poses, utime, "", cost, expanded, flat, self._dist.shape[1])

    @staticmethod
    def _no_path(x: float, y: float, theta: float, utime: int, reason: str, expanded: int = 0) -> Plan:
        return Plan(np.array([[x, y, wrap_angle(theta)]]), utime, reason, math.inf, expanded)


def warm_up(planner: Planner | None = None) -> None:
    """Load every compiled kernel (from numba's cache, or compile it) with one small plan of
    each kind by ``planner`` (default: 0.05 m clearance, ALT landmarks), in a 2 m square room
    with a wall across most of it, so that the first real plan is not charged for it."""
    grid = OccupancyGrid.empty(40, 40, 0.05, 0.0, 0.0)
    grid.cells[:] = -100
    grid.cells[20, :28] = 100
    planner = planner or Planner(SearchParams(0.05, 0.2, 2.0), 0.05, landmarks=1)
    planner.set_map(grid)
    start, goal = (0.5, 0.5), (0.5, 1.5)
    plan = planner.plan(start, goal)
    planner.path_blocked(plan.poses)
    planner.plan_to_nearest(start, grid.cells > 50)
    planner.path_from_field(planner.cost_to_go(start), start, goal)
