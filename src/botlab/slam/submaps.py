"""Submaps for graph SLAM: a few consecutive scans in their own frame, as a likelihood field.

A submap (Hess et al., ICRA 2016, section IV) is anchored at the pose of its first scan: its
frame is that pose, so moving the anchor in the pose graph moves the whole submap rigidly. It
keeps the scans' end points in its frame, thinned to one per ``voxel`` square, and answers
scan matching with the likelihood field of those points (Thrun, Probabilistic Robotics,
section 6.4, with the maximum over points in place of the nearest point's distance):

    f(c) = max_p exp(-|c - p|^2 / (2 sigma^2)),

at every cell centre c within 3 sigma of a point (0 elsewhere); f is in [0, 1].
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class Field(NamedTuple):
    """A likelihood field: ``cells`` (h, w) float32 in [0, 1], cell (x, y) covering
    [origin + x*res, origin + (x+1)*res) in the submap's frame."""

    cells: np.ndarray
    origin_x: float
    origin_y: float
    resolution: float


class _Stamp(NamedTuple):
    origin_x: float
    origin_y: float
    resolution: float
    sigma: float
    radius: int


@njit(cache=True)
def _stamp(cells, px, py, s):
    """Raise each cell within ``s.radius`` cells of a point to the point's Gaussian there."""
    h, w = cells.shape
    inv2s2 = 1.0 / (2.0 * s.sigma * s.sigma)
    for k in range(px.size):
        u = (px[k] - s.origin_x) / s.resolution
        v = (py[k] - s.origin_y) / s.resolution
        i0, j0 = int(math.floor(u)), int(math.floor(v))
        for j in range(max(0, j0 - s.radius), min(h, j0 + s.radius + 1)):
            dy = (j + 0.5 - v) * s.resolution
            for i in range(max(0, i0 - s.radius), min(w, i0 + s.radius + 1)):
                dx = (i + 0.5 - u) * s.resolution
                f = math.exp(-(dx * dx + dy * dy) * inv2s2)
                if f > cells[j, i]:
                    cells[j, i] = f


def thin(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point ((n, 2), m) per ``voxel`` square: the first of each."""
    if len(points) == 0 or voxel <= 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    _, first = np.unique(keys[:, 0] * 1_000_003 + keys[:, 1], return_index=True)
    return points[np.sort(first)]


def spread(points: np.ndarray, count: int) -> np.ndarray:
    """At most ``count`` of the points, evenly through them."""
    if len(points) <= count:
        return points
    return points[np.linspace(0, len(points) - 1, count).astype(np.int64)]


def likelihood_field(points: np.ndarray, resolution: float, sigma: float) -> Field:
    """The field of ``points`` ((n, 2), m) over their bounding box grown by 3 sigma plus a cell."""
    radius = int(math.ceil(3.0 * sigma / resolution))
    if len(points) == 0:
        return Field(np.zeros((1, 1), np.float32), 0.0, 0.0, resolution)
    margin = (radius + 2) * resolution
    lo = np.floor((points.min(axis=0) - margin) / resolution) * resolution
    hi = points.max(axis=0) + margin
    w, h = (int(math.ceil(v)) for v in (hi - lo) / resolution)
    cells = np.zeros((h, w), np.float32)
    p = np.ascontiguousarray(points, np.float64)
    _stamp(cells, p[:, 0].copy(), p[:, 1].copy(), _Stamp(float(lo[0]), float(lo[1]), resolution, sigma, radius))
    return Field(cells, float(lo[0]), float(lo[1]), resolution)


def stamp_into(field: Field, points: np.ndarray, sigma: float, grow: float = 5.0) -> Field:
    """``field`` with ``points`` ((n, 2), m) stamped in, in place when they fit; else a field
    ``grow`` m larger on each side that needs it, the old cells copied in."""
    res = field.resolution
    radius = int(math.ceil(3.0 * sigma / res))
    margin = (radius + 2) * res
    h, w = field.cells.shape
    lo = points.min(axis=0) - margin
    hi = points.max(axis=0) + margin
    ox, oy = field.origin_x, field.origin_y
    if lo[0] < ox or lo[1] < oy or hi[0] > ox + w * res or hi[1] > oy + h * res:
        nx0 = ox - math.ceil(max(0.0, ox - lo[0] + grow * (lo[0] < ox)) / res) * res
        ny0 = oy - math.ceil(max(0.0, oy - lo[1] + grow * (lo[1] < oy)) / res) * res
        ex = max(ox + w * res, hi[0] + grow * (hi[0] > ox + w * res))
        ey = max(oy + h * res, hi[1] + grow * (hi[1] > oy + h * res))
        nw, nh = int(math.ceil((ex - nx0) / res)), int(math.ceil((ey - ny0) / res))
        cells = np.zeros((nh, nw), np.float32)
        i, j = int(round((ox - nx0) / res)), int(round((oy - ny0) / res))
        cells[j:j + h, i:i + w] = field.cells
        field = Field(cells, nx0, ny0, res)
    p = np.ascontiguousarray(points, np.float64)
    _stamp(field.cells, p[:, 0].copy(), p[:, 1].copy(), _Stamp(field.origin_x, field.origin_y, res, sigma, radius))
    return field


class Submap:
    """Consecutive scans' points in the frame of the scan ``anchor`` (a pose-graph node), whose
    pose in the local (front-end) frame was ``anchor_pose``."""

    def __init__(self, index: int, anchor: int, anchor_pose, resolution: float, sigma: float,
                 voxel: float) -> None:
        self.index, self.anchor = index, anchor
        self.anchor_pose = tuple(float(v) for v in anchor_pose)
        self.resolution, self.sigma, self.voxel = float(resolution), float(sigma), float(voxel)
        self.nodes: list[int] = []
        self._chunks: list[np.ndarray] = []
        self._points: np.ndarray | None = None
        self._fields: dict[tuple[float, float], Field] = {}  # (resolution, sigma) -> field
        self.finished = False

    def __len__(self) -> int:
        return len(self.nodes)

    def add(self, node: int, points: np.ndarray) -> None:
        """Scan ``node``'s end points ((n, 2), m) in this submap's frame; the fields built so
        far take them in place (grown when they fall outside them)."""
        pts = thin(np.asarray(points, np.float64), self.voxel)
        self.nodes.append(node)
        self._chunks.append(pts)
        self._points = None
        if len(pts):
            for key, f in self._fields.items():
                self._fields[key] = stamp_into(f, pts, key[1])

    @property
    def points(self) -> np.ndarray:
        if self._points is None:
            self._points = thin(np.concatenate(self._chunks), self.voxel) if self._chunks else np.empty((0, 2))
            self._chunks = [self._points]
        return self._points

    def field(self, resolution: float = 0.0, sigma: float = 0.0) -> Field:
        """The likelihood field of the points so far, at the submap's resolution and sigma or
        at those given (kept, and brought up to date by :meth:`add`)."""
        key = (resolution or self.resolution, sigma or self.sigma)
        f = self._fields.get(key)
        if f is None:
            f = self._fields[key] = likelihood_field(self.points, *key)
        return f

    def finish(self) -> None:
        """No more scans: keep the points, let the fields go (built again when searched)."""
        self.finished = True
        self._fields.clear()
