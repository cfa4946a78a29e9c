"""Built-in worlds by name, so that the lab's jobs need no data files.

- ``maze``: a lab-like 5 x 5 maze of 0.6 m cells (``maze:0:5x5``); ``maze:SEED`` and
  ``maze:SEED:WxH`` make others; ``maze:SEED[:WxH]:nearA-B`` starts the robot A to B m (drawn
  from the seed) from the start cell's south or west wall instead of at the cell's centre,
  inside the planners' clearance, as a robot put down by hand often is.
- ``obstacle_arena``: an arena with two box obstacles, laid out like the lab's
  ``obstacle_slam_10mx10m_5cm`` (the robot starts near its bottom corner, facing +x).
- ``hexagon``: a hexagonal arena about 3.4 m across, like ``convex_10mx10m_5cm``.
- ``open``: an empty 10 m room, the robot in its middle (for driving tests that need room).
- ``square``: a 2.5 m room around a central block for the 1 m square course of
  ``drive_square`` ((0, 0) -> (1, 0) -> (1, 1) -> (0, 1)), with two corner boxes that break the
  room's symmetry for localization.

Each built-in world has a tour (:attr:`World.tour`): a drive from the start round the world and
back, its line at least 0.15 m from any wall, for recording logs without a planner.

:func:`load_world` also reads a world from a map file (``.map``, ``.png``, ``.pgm``, ``.yaml``).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from botlab.maps.maze import MazeError, maze_layout
from botlab.sim.world import World, WorldError, polygon_world

MAP_SUFFIXES = (".map", ".png", ".pgm", ".yaml", ".yml")
DEFAULT_MAZE_SIZE = (5, 5)


def generate_maze(cols: int, rows: int, seed: int = 0, cell_size: float = 0.6,
                  resolution: float = 0.025, loops: float = 0.1, name: str | None = None,
                  near_wall: tuple[float, float] | None = None) -> World:
    """A maze world (:func:`botlab.maps.maze.maze_layout`), the start cell's centre at (0, 0).

    ``near_wall=(a, b)``: the robot starts ``a`` to ``b`` m (uniform, drawn from ``seed``) from
    the inner face of the start cell's south or west wall (also drawn), on the cell's midline,
    with the maze's start heading."""
    try:
        m = maze_layout(cols, rows, seed, cell_size, resolution, loops)
    except MazeError as e:
        raise WorldError(str(e)) from None
    start = (0.0, 0.0, m.start_theta)
    if near_wall is not None:
        a, b = near_wall
        if not 0 < a <= b < cell_size / 2:
            raise WorldError(f"maze near-wall start {a:g}-{b:g} m: expected 0 < A <= B < half a cell "
                             f"({cell_size / 2:g} m)")
        rng = np.random.default_rng([seed & 0xFFFFFFFF, 22])   # its own stream: the maze stays the same
        face = -m.origin - resolution             # the start cell's walls' inner faces, from (0, 0)
        offset = float(rng.uniform(a, b)) - face
        start = (offset, 0.0, m.start_theta) if rng.integers(2) else (0.0, offset, m.start_theta)
    return World(m.walls, m.origin, m.origin, m.resolution, start,
                 name or f"maze:{seed}:{cols}x{rows}", m.tour)


def obstacle_arena() -> World:
    outline = [(-1.75, 0.35), (0.2, -0.4), (1.55, 0.45), (1.55, 2.2), (0.25, 3.05), (-1.75, 2.3)]
    boxes = ((-1.0, 1.15, -0.4, 1.8), (0.25, 0.65, 1.0, 1.95))
    # round both boxes, then up and down the corridor between them
    tour = ((0.0, 0.0), (1.28, 0.5), (1.28, 2.1), (-0.08, 2.45), (-1.38, 2.1), (-1.38, 0.75),
            (-0.08, 0.45), (-0.08, 2.3), (-0.08, 0.45), (0.0, 0.0))
    return polygon_world(outline, "obstacle_arena", boxes=boxes, tour=tour)


def hexagon() -> World:
    r = 1.8  # circumradius, pointy top
    outline = [(r * math.cos(a), r * math.sin(a)) for a in (math.pi / 2 + k * math.pi / 3 for k in range(6))]
    ring = [(math.cos(a), math.sin(a)) for a in (k * math.pi / 3 for k in range(7))]
    return polygon_world(outline, "hexagon", tour=((0.0, 0.0), *ring, (0.0, 0.0)))


def square() -> World:
    outline = [(-0.75, -0.75), (1.75, -0.75), (1.75, 1.75), (-0.75, 1.75)]
    boxes = ((0.3, 0.3, 0.7, 0.7), (-0.7, 1.35, -0.35, 1.7), (1.3, -0.7, 1.7, -0.5))
    tour = ((0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))
    return polygon_world(outline, "square", boxes=boxes, tour=tour)


def open_room() -> World:
    """``open``: an empty 10 m x 10 m room with the robot in its middle, room for squares either
    way that wander off by dead reckoning, and for 4 m of straight driving; its tour is a 2 m
    square."""
    tour = ((0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (0.0, 2.0), (0.0, 0.0))
    return polygon_world([(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)], "open", tour=tour)


def maze() -> World:
    return generate_maze(*DEFAULT_MAZE_SIZE, seed=0, name="maze")


BUILTIN: dict[str, Callable[[], World]] = {
    "maze": maze,
    "obstacle_arena": obstacle_arena,
    "hexagon": hexagon,
    "square": square,
    "open": open_room,
}

_MAZE_SPEC = re.compile(r"^maze:(-?\d+)(?::(\d+)x(\d+))?(?::near(\d*\.?\d+)-(\d*\.?\d+))?$")


def load_world(spec: str | Path) -> World:
    """A world from a built-in name, ``maze:SEED[:WxH]``, or a map file path."""
    text = str(spec)
    if text in BUILTIN:
        return BUILTIN[text]()
    if text.startswith("maze:"):
        m = _MAZE_SPEC.match(text)
        if not m:
            raise WorldError(f"world {text!r}: expected maze:SEED[:WxH][:nearA-B] "
                             "(e.g. maze:3:6x4, maze:3:near0.1-0.15)")
        cols, rows = (int(m.group(2)), int(m.group(3))) if m.group(2) else DEFAULT_MAZE_SIZE
        near = (float(m.group(4)), float(m.group(5))) if m.group(4) else None
        return generate_maze(cols, rows, seed=int(m.group(1)), near_wall=near,
                             name=text if near else None)
    path = Path(text)
    if path.suffix.lower() in MAP_SUFFIXES or path.exists():
        return World.from_file(path)
    raise WorldError(f"unknown world {text!r}: use one of {', '.join(BUILTIN)}, maze:SEED[:WxH], "
                     f"or a map file ({', '.join(MAP_SUFFIXES)})")
