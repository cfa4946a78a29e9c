"""A world of known geometry for the simulator's tests: a room with a pillar, walls on cell edges."""

from __future__ import annotations

import math

import numpy as np

from botlab.sim.world import World

RES = 0.05
ROOM = (-1.5, 1.5, -1.0, 1.0)      # x0, x1, y0, y1: the room's inner walls (on cell edges)
PILLAR = (0.5, 0.8, 0.2, 0.6)      # a box inside it


def room_world() -> World:
    """A 3 m x 2 m room with a pillar, every wall on a cell edge, so that the true distance
    along any ray is known in closed form (:func:`true_distance`)."""
    ox, oy = -2.0, -1.5
    w, h = 80, 60
    xs = ox + (np.arange(w) + 0.5) * RES
    ys = oy + (np.arange(h) + 0.5) * RES
    px, py = np.meshgrid(xs, ys)
    x0, x1, y0, y1 = ROOM
    walls = ~((px > x0) & (px < x1) & (py > y0) & (py < y1))
    a0, a1, b0, b1 = PILLAR
    walls |= (px > a0) & (px < a1) & (py > b0) & (py < b1)
    return World(walls, ox, oy, RES, (0.0, 0.0, 0.0), "room")


def _box_entry(px, py, dx, dy, box):
    """Distance along (dx, dy) from outside to entering ``box`` (inf if missed), slab method."""
    x0, x1, y0, y1 = box
    t_lo, t_hi = -math.inf, math.inf
    for p, d, lo, hi in ((px, dx, x0, x1), (py, dy, y0, y1)):
        if abs(d) < 1e-15:
            if not lo <= p <= hi:
                return math.inf
            continue
        ta, tb = (lo - p) / d, (hi - p) / d
        t_lo, t_hi = max(t_lo, min(ta, tb)), min(t_hi, max(ta, tb))
    return t_lo if t_hi >= t_lo and t_lo >= 0 else math.inf


def true_distance(px: float, py: float, angle: float) -> float:
    """Closed-form distance from a point inside the room to the first wall along ``angle``."""
    dx, dy = math.cos(angle), math.sin(angle)
    x0, x1, y0, y1 = ROOM
    tx = (x1 - px) / dx if dx > 1e-15 else (x0 - px) / dx if dx < -1e-15 else math.inf
    ty = (y1 - py) / dy if dy > 1e-15 else (y0 - py) / dy if dy < -1e-15 else math.inf
    return min(tx, ty, _box_entry(px, py, dx, dy, PILLAR))
