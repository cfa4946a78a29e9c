"""Scan matching for graph SLAM: a scan's points against a submap's likelihood field.

Two steps, as in Cartographer (Hess, Kohler, Rapp, Andor, "Real-time loop closure in 2D LIDAR
SLAM", ICRA 2016):

- a correlative search (Olson, "Real-time correlative scan matching", ICRA 2009) over a window
  of poses around a guess, exact and fast by branch and bound: the score of a whole block of
  ``2^d x 2^d`` translations at one heading is bounded above by looking the points up in a grid
  whose every cell holds the maximum of the field over the ``2^d x 2^d`` cells from it (Hess et
  al., section V); blocks whose bound cannot beat the best so far are never opened. The angular
  step is the one that moves the farthest point by one cell (their eq. 7);
- a local refinement of the search's best by Gauss-Newton on the field interpolated bilinearly,
  with the search's result as a weak prior (their section IV.B, a Ceres problem there).

A score is the mean field value at the scan's points, in [0, 1]. The search can also leave out
every pose within a radius of a given one: the best pose outside it, the runner-up, tells a
unique match from a look-alike (a corridor matches equally well anywhere along itself).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from botlab.geometry import wrap_angle
from botlab.slam.submaps import Field

MAX_DEPTH = 8  # branch-and-bound levels at most (blocks of 128 x 128 cells)
# The refinement lets a point pull only where the field is at least this (about 2 sigma from
# the nearest mapped point): the tails of far points, in places the submap saw only partly,
# would otherwise bias the pose (1 degree and 3 cm on the arena).
MIN_FIELD = 0.15


class Window(NamedTuple):
    """A search window: translations within +-``linear`` m, headings within +-``angular`` rad
    of the guess, scored only when better than ``min_score``."""

    linear: float
    angular: float
    min_score: float


class Match(NamedTuple):
    """A matched pose (x, y, theta in the field's frame) and its score (mean field, 0-1)."""

    pose: tuple[float, float, float]
    score: float


class _Bounds(NamedTuple):
    """The kernel's view of a window: half-widths in cells, the score to beat, an excluded
    disc (centre and radius in cells; radius < 0: none), the levels' padding and count."""

    half_x: int
    half_y: int
    min_score: float
    exclude_x: float
    exclude_y: float
    exclude_r: float
    pad: int
    depth: int


class _Refine(NamedTuple):
    """The refinement's field frame and weights: cost = mean (1 - f)^2 + wt^2 |t - t0|^2 +
    wr^2 (theta - theta0)^2."""

    origin_x: float
    origin_y: float
    resolution: float
    translation_weight: float
    rotation_weight: float
    iterations: int


@njit(cache=True)
def _quantized(cells, out, pad):
    """``cells`` (0-1) into ``out`` (0-255) from (pad, pad) on, rounded."""
    h, w = cells.shape
    for y in range(h):
        for x in range(w):
            out[y + pad, x + pad] = np.uint8(min(255.0, cells[y, x] * 255.0 + 0.5))


def _max_levels(cells: np.ndarray, depth: int, pad: int) -> np.ndarray:
    """Level d (0..depth-1): cell (y, x) holds the max of the zero-padded field over the
    2^d x 2^d cells from (y, x) on, in 0-255 for 0-1 (a quarter of float32's memory; the
    refinement reads the float field). Built by doubling, rows then columns, each a whole-array
    ``np.maximum`` (SIMD on bytes: 3 times a compiled loop's speed)."""
    h, w = cells.shape
    hp, wp = h + 2 * pad, w + 2 * pad
    out = np.zeros((depth, hp, wp), np.uint8)
    _quantized(cells, out[0], pad)
    rows = np.empty((hp, wp), np.uint8)
    for d in range(1, depth):
        s = 1 << (d - 1)
        sx, sy = min(s, wp), min(s, hp)  # a shift past the end leaves the values as they are
        prev, cur = out[d - 1], out[d]
        np.maximum(prev[:, :wp - sx], prev[:, s:], out=rows[:, :wp - sx])
        rows[:, wp - sx:] = prev[:, wp - sx:]
        np.maximum(rows[:hp - sy], rows[s:], out=cur[:hp - sy])
        cur[hp - sy:] = rows[hp - sy:]
    return out


@njit(cache=True)
def _score(level, cx, cy, a, ox, oy, pad):
    """Mean of ``level`` (0-255 for 0-1) at angle ``a``'s point cells shifted by (ox, oy) cells."""
    hp, wp = level.shape
    n = cx.shape[1]
    total = 0
    for k in range(n):
        x = cx[a, k] + ox + pad
        y = cy[a, k] + oy + pad
        if 0 <= x < wp and 0 <= y < hp:
            total += level[y, x]
    return total / (255.0 * n)


@njit(cache=True)
def _score4(level, cx, cy, a, ox, oy, h, pad):
    """:func:`_score` of the four blocks at (ox, oy), (ox, oy + h), (ox + h, oy) and
    (ox + h, oy + h), in one pass over the points (each point's cells read once)."""
    hp, wp = level.shape
    n = cx.shape[1]
    t0, t1, t2, t3 = 0, 0, 0, 0
    for k in range(n):
        x = cx[a, k] + ox + pad
        y = cy[a, k] + oy + pad
        if 0 <= x and x + h < wp and 0 <= y and y + h < hp:
            t0 += level[y, x]
            t1 += level[y + h, x]
            t2 += level[y, x + h]
            t3 += level[y + h, x + h]
            continue
        xin, x2in = 0 <= x < wp, 0 <= x + h < wp
        yin, y2in = 0 <= y < hp, 0 <= y + h < hp
        if xin and yin:
            t0 += level[y, x]
        if xin and y2in:
            t1 += level[y + h, x]
        if x2in and yin:
            t2 += level[y, x + h]
        if x2in and y2in:
            t3 += level[y + h, x + h]
    total = 255.0 * n
    return t0 / total, t1 / total, t2 / total, t3 / total


@njit(cache=True)
def _excluded(x, y, w, b):
    """Whether every translation of the block [x, x+w) x [y, y+w) lies in the excluded disc."""
    if b.exclude_r < 0:
        return False
    fx = max(abs(x - b.exclude_x), abs(x + w - 1 - b.exclude_x))
    fy = max(abs(y - b.exclude_y), abs(y + w - 1 - b.exclude_y))
    return fx * fx + fy * fy <= b.exclude_r * b.exclude_r


@njit(cache=True)
def _branch_and_bound(levels, cx, cy, b):
    """Best (angle index, x, y offsets in cells, score) over the window, or score -1 when
    none beats ``b.min_score``. Depth first, best child first (Hess et al., algorithm 3)."""
    n_angles = cx.shape[0]
    top = b.depth - 1
    w = 1 << top
    nx = (2 * b.half_x) // w + 1
    ny = (2 * b.half_y) // w + 1
    count = n_angles * nx * ny
    cap = count + 4 * b.depth + 8
    sa = np.empty(cap, np.int64)
    sx = np.empty(cap, np.int64)
    sy = np.empty(cap, np.int64)
    sd = np.empty(cap, np.int64)
    ss = np.empty(cap, np.float64)
    scores = np.empty(count)
    i = 0
    for a in range(n_angles):
        for ix in range(nx):
            for iy in range(ny):
                scores[i] = _score(levels[top], cx, cy, a, -b.half_x + ix * w, -b.half_y + iy * w, b.pad)
                i += 1
    order = np.argsort(scores)
    n = 0
    for j in range(count):
        i = order[j]
        if scores[i] <= b.min_score:
            continue
        a = i // (nx * ny)
        r = i % (nx * ny)
        sa[n], sx[n], sy[n], sd[n], ss[n] = a, -b.half_x + (r // ny) * w, -b.half_y + (r % ny) * w, top, scores[i]
        n += 1
    best, ba, bx, by = b.min_score, -1, 0, 0
    ca = np.empty(4, np.int64)
    cxs = np.empty(4, np.int64)
    cys = np.empty(4, np.int64)
    cs = np.empty(4)
    while n > 0:
        n -= 1
        a, x, y, d, s = sa[n], sx[n], sy[n], sd[n], ss[n]
        if s <= best:
            continue
        if d == 0:
            if b.exclude_r >= 0 and (x - b.exclude_x) ** 2 + (y - b.exclude_y) ** 2 <= b.exclude_r ** 2:
                continue
            best, ba, bx, by = s, a, x, y
            continue
        if _excluded(x, y, 1 << d, b):
            continue
        h = 1 << (d - 1)
        four = _score4(levels[d - 1], cx, cy, a, x, y, h, b.pad)
        k = 0
        for qx in range(2):
            for qy in range(2):
                x2, y2 = x + qx * h, y + qy * h
                if x2 > b.half_x or y2 > b.half_y:
                    continue
                ca[k], cxs[k], cys[k] = a, x2, y2
                cs[k] = four[2 * qx + qy]
                k += 1
        idx = np.argsort(cs[:k])  # ascending: the best child goes on top of the stack
        for j in range(k):
            m = idx[j]
            if cs[m] > best:
                sa[n], sx[n], sy[n], sd[n], ss[n] = ca[m], cxs[m], cys[m], d - 1, cs[m]
                n += 1
    return ba, bx, by, best if ba >= 0 else -1.0


@njit(cache=True)
def _bilinear(cells, u, v):
    """Field value and gradient (per cell) at continuous cell coordinates (u, v), cell centres
    at integers."""
    h, w = cells.shape
    i, j = int(math.floor(u)), int(math.floor(v))
    a, c = u - i, v - j
    if i < 0 or j < 0 or i + 1 >= w or j + 1 >= h:
        return 0.0, 0.0, 0.0
    f00, f10, f01, f11 = cells[j, i], cells[j, i + 1], cells[j + 1, i], cells[j + 1, i + 1]
    f = (1 - a) * (1 - c) * f00 + a * (1 - c) * f10 + (1 - a) * c * f01 + a * c * f11
    du = (1 - c) * (f10 - f00) + c * (f11 - f01)
    dv = (1 - a) * (f01 - f00) + a * (f11 - f10)
    return f, du, dv


@njit(cache=True)
def solve_spd3(a, b):
    """``x`` with ``a x = b`` for a symmetric positive definite 3 x 3 ``a`` (Cholesky); zeros
    when ``a`` is not positive definite. By hand: ``np.linalg.solve`` in a kernel makes a fresh
    process compile numba's LAPACK glue and its error texts (about 1 CPU s of a first run)."""
    x = np.zeros(3)
    d0 = a[0, 0]
    if d0 <= 0.0:
        return x
    l00 = math.sqrt(d0)
    l10, l20 = a[1, 0] / l00, a[2, 0] / l00
    d1 = a[1, 1] - l10 * l10
    if d1 <= 0.0:
        return x
    l11 = math.sqrt(d1)
    l21 = (a[2, 1] - l20 * l10) / l11
    d2 = a[2, 2] - l20 * l20 - l21 * l21
    if d2 <= 0.0:
        return x
    l22 = math.sqrt(d2)
    y0 = b[0] / l00
    y1 = (b[1] - l10 * y0) / l11
    y2 = (b[2] - l20 * y0 - l21 * y1) / l22
    x[2] = y2 / l22
    x[1] = (y1 - l21 * x[2]) / l11
    x[0] = (y0 - l10 * x[1] - l20 * x[2]) / l00
    return x


@njit(cache=True)
def _refine(cells, px, py, start, r):
    """Gauss-Newton from ``start`` (x, y, theta), the start also the prior's centre; returns
    the refined pose and its mean field value."""
    pose = start.copy()
    n = px.size
    inv = 1.0 / r.resolution
    wt2, wr2 = r.translation_weight ** 2, r.rotation_weight ** 2
    for _ in range(r.iterations):
        H = np.zeros((3, 3))
        g = np.zeros(3)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        for k in range(n):
            wx = pose[0] + c * px[k] - s * py[k]
            wy = pose[1] + s * px[k] + c * py[k]
            f, du, dv = _bilinear(cells, (wx - r.origin_x) * inv - 0.5, (wy - r.origin_y) * inv - 0.5)
            if f < MIN_FIELD:
                continue  # far from every mapped point: unseen before, or moved; no pull
            gx, gy = du * inv, dv * inv
            j0, j1 = -gx, -gy
            j2 = -(gx * (-s * px[k] - c * py[k]) + gy * (c * px[k] - s * py[k]))
            res = 1.0 - f
            jj = (j0, j1, j2)
            for p in range(3):
                g[p] += jj[p] * res / n
                for q in range(3):
                    H[p, q] += jj[p] * jj[q] / n
        H[0, 0] += wt2
        H[1, 1] += wt2
        H[2, 2] += wr2
        g[0] += wt2 * (pose[0] - start[0])
        g[1] += wt2 * (pose[1] - start[1])
        g[2] += wr2 * (pose[2] - start[2])
        step = solve_spd3(H, -g)
        pose += step
        if abs(step[0]) + abs(step[1]) < 1e-5 and abs(step[2]) < 1e-5:
            break
    c, s = math.cos(pose[2]), math.sin(pose[2])
    total = 0.0
    for k in range(n):
        wx = pose[0] + c * px[k] - s * py[k]
        wy = pose[1] + s * px[k] + c * py[k]
        total += _bilinear(cells, (wx - r.origin_x) * inv - 0.5, (wy - r.origin_y) * inv - 0.5)[0]
    return pose, total / max(n, 1)


def _percentile_90(values: np.ndarray) -> float:
    """``np.percentile(values, 90)`` (linear interpolation) by partial sorting."""
    q = 0.9 * (len(values) - 1)
    lo = int(q)
    hi = min(lo + 1, len(values) - 1)
    part = np.partition(values, (lo, hi))
    return float(part[lo] + (part[hi] - part[lo]) * (q - lo))


def angular_step(resolution: float, max_range: float) -> float:
    """The heading step that moves a point ``max_range`` m away by one cell (Hess et al. eq. 7)."""
    d = max(max_range, resolution)
    return math.acos(max(-1.0, 1.0 - resolution ** 2 / (2.0 * d * d)))


class Pyramid:
    """A field with its max-pooled levels, ready for branch-and-bound searches of windows up to
    ``2^(depth-1)`` cells across."""

    def __init__(self, field: Field, depth: int) -> None:
        self.field = field
        self.depth = max(1, min(int(depth), MAX_DEPTH))
        self.pad = 1 << (self.depth - 1)
        self.levels = _max_levels(field.cells, self.depth, self.pad)

    @staticmethod
    def depth_for(linear: float, resolution: float) -> int:
        """Levels for a window of +-``linear`` m: the top block spans half the window."""
        cells = 2 * int(math.ceil(linear / resolution)) + 1
        return min(MAX_DEPTH, max(1, int(math.ceil(math.log2(cells)))))

    def search(self, points: np.ndarray, guess, window: Window, exclude=None,
               exclude_radius: float = 0.0) -> Match | None:
        """The best pose within ``window`` of ``guess`` for ``points`` ((n, 2), m, robot frame),
        or None when none scores above ``window.min_score``; with ``exclude`` (x, y) the poses
        within ``exclude_radius`` m of it are left out."""
        f = self.field
        res = f.resolution
        # the heading step of the points' 90th-percentile range (the farthest few are off by a
        # few cells at the best leaf, which the refinement takes up): 2-3 times fewer headings
        reach = _percentile_90(np.sqrt((points ** 2).sum(axis=1))) if len(points) else res
        step = angular_step(res, reach)
        k = int(math.ceil(window.angular / step))
        angles = guess[2] + np.arange(-k, k + 1) * step
        c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
        wx = guess[0] + c * points[:, 0] - s * points[:, 1]
        wy = guess[1] + s * points[:, 0] + c * points[:, 1]
        cx = np.floor((wx - f.origin_x) / res).astype(np.int32)
        cy = np.floor((wy - f.origin_y) / res).astype(np.int32)
        half = int(math.ceil(window.linear / res))
        ex, ey, er = 0.0, 0.0, -1.0
        if exclude is not None:
            ex, ey, er = (exclude[0] - guess[0]) / res, (exclude[1] - guess[1]) / res, exclude_radius / res
        a, dx, dy, score = _branch_and_bound(self.levels, cx, cy, _Bounds(
            half, half, float(window.min_score), float(ex), float(ey), float(er), self.pad, self.depth))
        if score < 0:
            return None
        return Match((guess[0] + dx * res, guess[1] + dy * res, float(angles[a])), float(score))


def refine(field: Field, points: np.ndarray, start, translation_weight: float = 1.0,
           rotation_weight: float = 1.0, iterations: int = 20) -> Match:
    """Gauss-Newton refinement of ``start`` (x, y, theta) for ``points`` ((n, 2), m, robot
    frame) on ``field``, held near the start by the weights (per m and per rad)."""
    pts = np.ascontiguousarray(points, np.float64)
    pose, score = _refine(field.cells, pts[:, 0].copy(), pts[:, 1].copy(), np.asarray(start, np.float64),
                          _Refine(field.origin_x, field.origin_y, field.resolution,
                                  float(translation_weight), float(rotation_weight), int(iterations)))
    return Match((float(pose[0]), float(pose[1]), wrap_angle(float(pose[2]))), float(score))


def score(field: Field, points: np.ndarray, pose) -> float:
    """Mean field value (0-1) at ``points`` ((n, 2), robot frame) seen from ``pose``."""
    return refine(field, points, pose, iterations=0).score
