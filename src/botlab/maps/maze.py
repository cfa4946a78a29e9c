"""Seeded lab-like mazes: square cells of about 0.6 m, thin walls, one connected free space.

The lab's mazes are built from floor tiles with thin walls on the tile edges. Here a maze of
``cols x rows`` cells is carved by a randomised depth-first search (the "recursive backtracker",
a spanning tree of the cell graph, so every cell is reachable), then a fraction ``loops`` of the
remaining inner walls is knocked down so that there is more than one way round, as in the lab.
The start cell is the bottom-left one; the grid's origin is placed so that its centre is at
(0, 0), where SLAM starts, and its east side is always open so that the robot starts facing +x
(the frame of SLAM's map). The tour walks the maze depth first from the start cell, through
every cell and back, along cell centres. The simulator makes worlds of these
(:func:`botlab.sim.worlds.generate_maze`); the planner tests make grids of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.errors import BotlabError

MAX_CELLS = 60  # per side; larger mazes are legal but make no sense for a 10 m lab map


def carve(cols: int, rows: int, rng: np.random.Generator,
          loops: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The walls of a maze as two boolean arrays: ``east[r, c]`` the wall between cell (c, r) and
    (c + 1, r), ``north[r, c]`` between (c, r) and (c, r + 1) (the last column / row are the
    outer walls, always True)."""
    east = np.ones((rows, cols), bool)
    north = np.ones((rows, cols), bool)
    seen = np.zeros((rows, cols), bool)
    stack = [(0, 0)]
    seen[0, 0] = True
    while stack:
        c, r = stack[-1]
        options = [(dc, dr) for dc, dr in ((1, 0), (-1, 0), (0, 1), (0, -1))
                   if 0 <= c + dc < cols and 0 <= r + dr < rows and not seen[r + dr, c + dc]]
        if not options:
            stack.pop()
            continue
        dc, dr = options[int(rng.integers(len(options)))]
        if dc == 1:
            east[r, c] = False
        elif dc == -1:
            east[r, c - 1] = False
        elif dr == 1:
            north[r, c] = False
        else:
            north[r - 1, c] = False
        seen[r + dr, c + dc] = True
        stack.append((c + dc, r + dr))
    if loops > 0:
        inner = [("e", r, c) for r in range(rows) for c in range(cols - 1) if east[r, c]]
        inner += [("n", r, c) for r in range(rows - 1) for c in range(cols) if north[r, c]]
        k = int(round(loops * len(inner)))
        for i in rng.permutation(len(inner))[:k]:
            kind, r, c = inner[i]
            (east if kind == "e" else north)[r, c] = False
    return east, north


class MazeError(BotlabError):
    """A maze that cannot be laid out (too many cells, cells under three grid cells)."""


@dataclass(frozen=True)
class MazeLayout:
    """A carved maze on a grid: ``walls`` (rows, cols) of bool, the grid's origin (m), the start
    heading (rad) and the tour's cell centres (m, start cell at (0, 0))."""

    walls: np.ndarray
    origin: float
    resolution: float
    start_theta: float
    tour: tuple[tuple[float, float], ...]


def maze_layout(cols: int, rows: int, seed: int = 0, cell_size: float = 0.6,
                resolution: float = 0.025, loops: float = 0.1) -> MazeLayout:
    """A maze of ``cols x rows`` cells of ``cell_size`` m with one-cell-thick walls
    (``resolution`` m) on the cell edges, the start cell's centre at (0, 0)."""
    if not (1 <= cols <= MAX_CELLS and 1 <= rows <= MAX_CELLS):
        raise MazeError(f"maze size {cols}x{rows}: each side must be 1 to {MAX_CELLS} cells")
    k = int(round(cell_size / resolution))
    if k < 3:
        raise MazeError(f"maze cell size {cell_size:g} m is under three grid cells of {resolution:g} m")
    rng = np.random.default_rng(seed)
    east, north = carve(cols, rows, rng, loops)
    if cols > 1:
        east[0, 0] = False   # start facing +x
    walls = wall_cells(east, north, k)
    # the start cell's free interior is grid cells 1..k-1; put its centre at (0, 0)
    centre = (1 + k) / 2 * resolution
    theta = 0.0 if not east[0, 0] else math.pi / 2
    cell = k * resolution
    tour = tuple((c * cell, r * cell) for c, r in depth_first_tour(east, north))
    return MazeLayout(walls, -centre, resolution, theta, tour)


def wall_cells(east: np.ndarray, north: np.ndarray, k: int) -> np.ndarray:
    """The walls of :func:`carve` as a boolean grid of ``rows * k + 1`` by ``cols * k + 1``
    cells (index [y, x]): one cell thick on the maze cells' edges, ``k`` grid cells apart."""
    rows, cols = east.shape
    walls = np.zeros((rows * k + 1, cols * k + 1), bool)
    walls[0, :] = walls[-1, :] = True
    walls[:, 0] = walls[:, -1] = True
    for r, c in zip(*np.nonzero(east)):
        walls[r * k:(r + 1) * k + 1, (c + 1) * k] = True
    for r, c in zip(*np.nonzero(north)):
        walls[(r + 1) * k, c * k:(c + 1) * k + 1] = True
    return walls


def depth_first_tour(east: np.ndarray, north: np.ndarray) -> list[tuple[int, int]]:
    """Cells (col, row) of a depth-first walk from (0, 0) through every reachable cell and back
    to (0, 0), each step to a neighbour through an open side (neighbours in E, N, W, S order)."""
    rows, cols = east.shape

    def neighbours(c: int, r: int):
        if c + 1 < cols and not east[r, c]:
            yield c + 1, r
        if r + 1 < rows and not north[r, c]:
            yield c, r + 1
        if c > 0 and not east[r, c - 1]:
            yield c - 1, r
        if r > 0 and not north[r - 1, c]:
            yield c, r - 1

    seen = {(0, 0)}
    walk = [(0, 0)]
    stack = [((0, 0), neighbours(0, 0))]
    while stack:
        cell, options = stack[-1]
        nxt = next((n for n in options if n not in seen), None)
        if nxt is None:
            stack.pop()
            if stack:
                walk.append(stack[-1][0])
            continue
        seen.add(nxt)
        walk.append(nxt)
        stack.append((nxt, neighbours(*nxt)))
    return walk
