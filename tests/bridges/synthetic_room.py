"""A small synthetic world for the bridge tests: a walled room with a box in it, a drive
around the box, scans ray cast against the walls and odometry that drifts."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from botlab.geometry import se2

# Room 6 m x 4 m centred on the origin, with a 1.2 m x 0.8 m box in the middle.
ROOM = [(-3.0, -2.0), (3.0, -2.0), (3.0, 2.0), (-3.0, 2.0)]
BOX = [(-0.6, -0.4), (0.6, -0.4), (0.6, 0.4), (-0.6, 0.4)]


def _segments(*polys) -> np.ndarray:
    segs = []
    for poly in polys:
        for i, a in enumerate(poly):
            segs.append((*a, *poly[(i + 1) % len(poly)]))
    return np.array(segs, float)


SEGMENTS = _segments(ROOM, BOX)


def ray_cast(pose, angles, max_range: float = 8.0, segments: np.ndarray = SEGMENTS) -> np.ndarray:
    """Range (m) along each CCW ``angle`` from ``pose`` to the nearest wall; 0 past max_range."""
    x, y, th = pose
    a = th + np.asarray(angles, float)
    dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
    ax, ay, bx, by = (segments[:, k][None, :] for k in range(4))
    ex, ey = bx - ax, by - ay
    den = dx * ey - dy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((ax - x) * ey - (ay - y) * ex) / den
        u = ((ax - x) * dy - (ay - y) * dx) / den
    hit = (np.abs(den) > 1e-12) & (t > 1e-9) & (u >= 0) & (u <= 1)
    r = np.where(hit, t, np.inf).min(axis=1)
    return np.where(r <= max_range, r, 0.0)


@dataclass
class Drive:
    """Times (s), true poses and odometry poses (N, 3) at ``rate_hz``."""

    t: np.ndarray
    true: np.ndarray
    odom: np.ndarray


def loop_drive(laps: float = 1.0, speed: float = 0.3, rate_hz: float = 20.0, seed: int = 0,
               odom_noise: float = 0.02, t0: float = 1_000_000.0) -> Drive:
    """Drive a rounded-rectangle loop around the box (1 m from it); odometry integrates the
    true increments with ``odom_noise`` relative error on translation and rotation, and a
    heading drift of ``odom_noise`` rad per metre."""
    rng = np.random.default_rng(seed)
    # Way points of a 3.6 m x 2.6 m loop with rounded corners of radius 0.5 m.
    hx, hy, rc = 1.8, 1.3, 0.5
    pts = []
    for cx, cy, a0 in ((hx - rc, -hy + rc, -np.pi / 2), (hx - rc, hy - rc, 0.0),
                       (-hx + rc, hy - rc, np.pi / 2), (-hx + rc, -hy + rc, np.pi)):
        for a in np.linspace(a0, a0 + np.pi / 2, 12):
            pts.append((cx + rc * np.cos(a), cy + rc * np.sin(a)))
    pts = np.array(pts + [pts[0]])
    seg = np.hypot(*np.diff(pts, axis=0).T)
    s_pts = np.concatenate([[0.0], np.cumsum(seg)])
    total = s_pts[-1] * laps
    n = int(total / speed * rate_hz)
    s = np.linspace(0.0, total, n) % s_pts[-1]
    x, y = np.interp(s, s_pts, pts[:, 0]), np.interp(s, s_pts, pts[:, 1])
    th = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
    true = np.stack([x, y, np.angle(np.exp(1j * th))], axis=1)
    steps = se2.between(true[:-1], true[1:])
    steps[:, :2] *= 1 + odom_noise * rng.standard_normal((n - 1, 1))
    dist = np.hypot(steps[:, 0], steps[:, 1])
    steps[:, 2] *= 1 + odom_noise * rng.standard_normal(n - 1)
    steps[:, 2] += odom_noise * dist * rng.standard_normal(n - 1)  # heading drift on straights
    odom = [true[0]]
    for d in steps:
        odom.append(se2.compose(odom[-1], d))
    return Drive(t0 + np.arange(n) / rate_hz, true, np.array(odom))
