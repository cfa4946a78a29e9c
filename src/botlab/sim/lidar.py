"""A rotating 2-D lidar like the MBot's RPLidar A1, ray cast on the world's grid.

The head turns clockwise (seen from above) once per ``lidar.scan_period`` s, each turn's period
jittered by ``lidar.period_jitter``; it samples at a constant rate of ``lidar.rays_per_scan`` per
nominal turn, so a turn holds about that many rays, more or fewer as its period varies. Each ray
is taken at its own time from the pose the robot has then (interpolated between physics
sub-steps), so a scan taken while turning is distorted as on the robot. A scan is published when
its turn is complete, ``utime`` the end of the turn, ``times[i]`` each ray's time.

Angles are the robot's convention: clockwise from the robot's forward axis in [0, 2*pi)
(:func:`botlab.messages.lidar_cw_angles`), jittered by ``lidar.angle_jitter``. Ranges are the
distance from the lidar (``robot.lidar_offset_x`` ahead of the axle) to the first wall cell,
plus a Gaussian error of standard deviation ``range_noise_sigma + range_noise_fraction * range``
truncated at ``lidar.range_noise_clip`` deviations (so a range never exceeds the truth by more
than that bound). Dropouts read 0, as on the A1: no wall within ``max_range``, a wall nearer
than ``min_range``, a wall hit at more than ``grazing_dropout_angle`` from its normal, and at
random with ``dropout_probability``.

The ray caster is the grid traversal of :mod:`botlab.maps.raycast` in a Numba kernel; one call
casts all the rays of a firmware period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from botlab.config import Config
from botlab.maps.raycast import first_wall
from botlab.sim.noise import normal, truncated_normal, uniform
from botlab.sim.world import World

VALID_INTENSITY = 47.0  # the A1's typical quality value for a good return

# lidar state vector
TURN_START, TURN_PERIOD, NEXT_RAY, COUNT, ACTIVE, DONE_COUNT, DONE_BUF, DONE_END = range(8)
STATE_SIZE = 8

# lidar parameter vector
(P_RAY_DT, P_SCAN_PERIOD, P_PERIOD_JITTER, P_ANGLE_JITTER, P_MIN_RANGE, P_MAX_RANGE, P_SIGMA,
 P_FRACTION, P_CLIP, P_DROPOUT, P_COS_GRAZING, P_OFFSET_X) = range(12)


@dataclass(frozen=True)
class LidarScan:
    """One full turn: ranges (m, 0 = no return), thetas (rad, clockwise), times (us)."""

    utime: int
    ranges: np.ndarray
    thetas: np.ndarray
    times: np.ndarray
    intensities: np.ndarray


def lidar_params(config: Config) -> np.ndarray:
    """The kernel's parameter vector from ``[lidar]`` and ``robot.lidar_offset_x``."""
    c = config.lidar
    p = np.zeros(12)
    p[P_RAY_DT] = c.scan_period / c.rays_per_scan
    p[P_SCAN_PERIOD] = c.scan_period
    p[P_PERIOD_JITTER] = c.period_jitter
    p[P_ANGLE_JITTER] = c.angle_jitter
    p[P_MIN_RANGE] = c.min_range
    p[P_MAX_RANGE] = c.max_range
    p[P_SIGMA] = c.range_noise_sigma
    p[P_FRACTION] = c.range_noise_fraction
    p[P_CLIP] = c.range_noise_clip
    p[P_DROPOUT] = c.dropout_probability
    p[P_COS_GRAZING] = math.cos(c.grazing_dropout_angle)
    p[P_OFFSET_X] = config.robot.lidar_offset_x
    return p


def noise_bound(config: Config, true_range):
    """The most (m) a range may exceed (or fall short of) the true distance."""
    c = config.lidar
    return c.range_noise_clip * (c.range_noise_sigma + c.range_noise_fraction * np.asarray(true_range))


@njit(cache=True)
def cast_ray(world, x, y, angle, max_dist):
    """Distance (m) from (x, y) along ``angle`` (rad, CCW) to the first wall cell of ``world``
    (:class:`~botlab.sim.world.WorldArrays`), or -1 when none is within ``max_dist``; and |cos|
    of the angle between the ray and the wall's normal. Outside the grid is wall; a ray starting
    inside a wall hits at 0."""
    t, px, py, face_x, step, _ = first_wall(world, x, y, angle, max_dist, True)
    if t < 0.0:
        return -1.0, 0.0
    if step == 0:
        return 0.0, 1.0
    # the wall's normal seen from the free cell the ray came from (a thin wall has two)
    nx = world.normals[py, px, 0]
    ny = world.normals[py, px, 1]
    if nx == 0.0 and ny == 0.0:
        if face_x:
            nx = -float(step)
        else:
            ny = -float(step)
    return t * world.res, abs(math.cos(angle) * nx + math.sin(angle) * ny)


@njit(cache=True)
def _cast_many(world, xs, ys, angles, max_dist, out_d, out_c):
    for i in range(len(angles)):
        out_d[i], out_c[i] = cast_ray(world, xs[i], ys[i], angles[i], max_dist)


def cast_rays(world: World, x, y, angles, max_dist: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """True distances (m, -1 beyond ``max_dist``) and incidence cosines of rays from (x, y)
    (scalars or arrays) at CCW world ``angles``: the noise-free lidar, for tests and scoring."""
    angles = np.atleast_1d(np.asarray(angles, dtype=np.float64))
    xs = np.broadcast_to(np.asarray(x, dtype=np.float64), angles.shape).copy()
    ys = np.broadcast_to(np.asarray(y, dtype=np.float64), angles.shape).copy()
    d = np.empty(angles.shape)
    c = np.empty(angles.shape)
    _cast_many(world.arrays, xs, ys, angles, float(max_dist), d, c)
    return d, c


def new_state(config: Config) -> np.ndarray:
    """The lidar's state at power-on: a turn starting at t = 0, no scan done."""
    s = np.zeros(STATE_SIZE)
    s[TURN_PERIOD] = config.lidar.scan_period
    s[NEXT_RAY] = 0.5 * config.lidar.scan_period / config.lidar.rays_per_scan
    s[DONE_COUNT] = -1
    return s


class Lidar(NamedTuple):
    """The lidar as its kernel takes it: ``state`` and ``params`` vectors and two scan buffers
    (the turn being filled, the turn done) of ranges, thetas, times and intensities."""

    state: np.ndarray
    params: np.ndarray
    ranges: np.ndarray
    thetas: np.ndarray
    times: np.ndarray
    intensities: np.ndarray


class Span(NamedTuple):
    """One firmware period for the kernels: [t0, t1) s after ``utime0`` us, in sub-steps of
    ``h`` s whose poses are the rows of ``hist``."""

    t0: float
    t1: float
    h: float
    utime0: int
    hist: np.ndarray


def new_lidar(config: Config) -> Lidar:
    """The lidar at power-on (:func:`new_state`, :func:`lidar_params`) with empty buffers."""
    cap = 2 * config.lidar.rays_per_scan + 16
    return Lidar(new_state(config), lidar_params(config), np.zeros((2, cap), np.float32),
                 np.zeros((2, cap), np.float32), np.zeros((2, cap), np.int64), np.zeros((2, cap), np.float32))


@njit(cache=True)
def _finish_turn(ls, lp, normals, cursor):
    ls[DONE_COUNT] = ls[COUNT]
    ls[DONE_BUF] = ls[ACTIVE]
    ls[DONE_END] = ls[TURN_START] + ls[TURN_PERIOD]
    ls[ACTIVE] = 1.0 - ls[ACTIVE]
    ls[COUNT] = 0.0
    ls[TURN_START] += ls[TURN_PERIOD]
    period = lp[P_SCAN_PERIOD]
    if lp[P_PERIOD_JITTER] > 0.0:
        period += lp[P_PERIOD_JITTER] * truncated_normal(normals, cursor, 3.0)
    ls[TURN_PERIOD] = min(1.5 * lp[P_SCAN_PERIOD], max(0.5 * lp[P_SCAN_PERIOD], period))


@njit(cache=True)
def sample_rays(lid, world, span, noise):
    """Take every ray due in the span's [t0, t1) s; ``span.hist[j]`` is the pose (x, y, unwrapped
    theta) at ``t0 + j*h``. Rays go into the active buffer; a finished turn sets ``DONE_*`` of
    the lidar's state. ``noise`` is a :class:`~botlab.sim.noise.Noise`."""
    ls, lp = lid.state, lid.params
    buf_r, buf_th, buf_t, buf_i = lid.ranges, lid.thetas, lid.times, lid.intensities
    t0, t1, h, utime0, hist = span.t0, span.t1, span.h, span.utime0, span.hist
    normals, uniforms, cursor = noise.normals, noise.uniforms, noise.cursor
    n_sub = hist.shape[0] - 1
    two_pi = 2.0 * math.pi
    cap = buf_r.shape[1]
    while ls[NEXT_RAY] < t1:
        t = ls[NEXT_RAY]
        while t >= ls[TURN_START] + ls[TURN_PERIOD]:
            _finish_turn(ls, lp, normals, cursor)
        u = (t - t0) / h
        j = min(max(int(math.floor(u)), 0), n_sub - 1)
        f = min(max(u - j, 0.0), 1.0)
        x = hist[j, 0] + f * (hist[j + 1, 0] - hist[j, 0])
        y = hist[j, 1] + f * (hist[j + 1, 1] - hist[j, 1])
        th = hist[j, 2] + f * (hist[j + 1, 2] - hist[j, 2])
        a = two_pi * (t - ls[TURN_START]) / ls[TURN_PERIOD]
        if lp[P_ANGLE_JITTER] > 0.0:
            a += lp[P_ANGLE_JITTER] * normal(normals, cursor)
        # jitter never moves a ray out of its turn; 6.283185 is the largest float32 below 2*pi
        a = min(max(a, 0.0), 6.283185)
        lx = x + lp[P_OFFSET_X] * math.cos(th)
        ly = y + lp[P_OFFSET_X] * math.sin(th)
        d, cos_inc = cast_ray(world, lx, ly, th - a, lp[P_MAX_RANGE])
        z = truncated_normal(normals, cursor, lp[P_CLIP]) if lp[P_CLIP] > 0.0 else 0.0
        drop = lp[P_DROPOUT] > 0.0 and uniform(uniforms, cursor) < lp[P_DROPOUT]
        r = 0.0
        if d >= lp[P_MIN_RANGE] and cos_inc >= lp[P_COS_GRAZING] and not drop:
            r = d + z * (lp[P_SIGMA] + lp[P_FRACTION] * d)
        k = int(ls[COUNT])
        if k < cap:
            b = int(ls[ACTIVE])
            buf_r[b, k] = r
            buf_th[b, k] = a
            buf_t[b, k] = utime0 + int(round(t * 1e6))
            buf_i[b, k] = VALID_INTENSITY if r > 0.0 else 0.0
            ls[COUNT] = k + 1
        ls[NEXT_RAY] += lp[P_RAY_DT]
    if t1 >= ls[TURN_START] + ls[TURN_PERIOD]:
        _finish_turn(ls, lp, normals, cursor)


def take_scan(lid: Lidar, utime0: int) -> LidarScan | None:
    """The scan a finished turn left in its buffer (once), or None."""
    ls = lid.state
    n = int(ls[DONE_COUNT])
    if n < 0:
        return None
    b = int(ls[DONE_BUF])
    ls[DONE_COUNT] = -1
    r, th, t, i = lid.ranges, lid.thetas, lid.times, lid.intensities
    return LidarScan(utime0 + int(round(ls[DONE_END] * 1e6)), r[b, :n].copy(), th[b, :n].copy(),
                     t[b, :n].copy(), i[b, :n].copy())
