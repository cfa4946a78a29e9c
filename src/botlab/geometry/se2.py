"""SE(2) on scalars, tuples and arrays of poses ``[..., 3] = (x, y, theta)``.

``compose(a, b)`` is ``a ⊕ b`` (b expressed in a's frame, carried into a's parent frame);
``between(a, b) = inverse(a) ⊕ b`` is the motion from a to b seen from a (Lu and Milios'
relative pose). Angles come out wrapped to (-pi, pi].

:func:`wrap` is the compiled twin of :func:`wrap_angle` for Numba kernels; both evaluate the one
expression :func:`_wrap`, which works unchanged on Python floats, NumPy arrays and inside a
kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

TWO_PI = 2.0 * math.pi


def _wrap(theta):
    """``pi - ((pi - theta) mod 2 pi)``: the angle in (-pi, pi] (mod takes the divisor's sign)."""
    return math.pi - (math.pi - theta) % TWO_PI


wrap = njit(cache=True, inline="always")(_wrap)


def wrap_angle(theta):
    """Radians wrapped to (-pi, pi]: a float for a scalar, an array for anything else."""
    if isinstance(theta, (float, int)):
        return float(_wrap(theta))
    wrapped = _wrap(np.asarray(theta, dtype=float))
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def pose_tuple(p) -> tuple[float, float, float]:
    """One pose (any sequence of three numbers) as three Python floats."""
    x, y, theta = p
    return float(x), float(y), float(theta)


def _as_poses(p) -> np.ndarray:
    return np.asarray(p, dtype=float)


def _single(*poses) -> bool:
    """Whether every argument is one pose (1-D): then a tuple of floats comes out."""
    return all(np.ndim(p) == 1 for p in poses)


def _out(x, y, theta, scalar: bool):
    if scalar:
        return float(x), float(y), float(theta)
    return np.stack([x, y, theta], axis=-1)


def compose(a, b):
    """``a ⊕ b``: the pose b, given in frame a, expressed in a's parent frame. Single poses in, a
    tuple ``(x, y, theta)`` out; stacked poses ``[..., 3]`` in (broadcast), an array out."""
    scalar = _single(a, b)
    a, b = _as_poses(a), _as_poses(b)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return _out(x, y, _wrap(a[..., 2] + b[..., 2]), scalar)


def inverse(a):
    """``a^-1``, so that ``compose(a, inverse(a))`` is the identity."""
    scalar = _single(a)
    a = _as_poses(a)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return _out(x, y, _wrap(-a[..., 2]), scalar)


def between(a, b):
    """``a^-1 ⊕ b``: where b lies as seen from a (same shapes rule as :func:`compose`)."""
    scalar = _single(a, b)
    a, b = _as_poses(a), _as_poses(b)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return _out(c * dx + s * dy, -s * dx + c * dy, _wrap(b[..., 2] - a[..., 2]), scalar)


def transform_points(pose, points) -> np.ndarray:
    """Points ``[..., 2]`` given in the frame of ``pose`` (x, y, theta), in the pose's parent frame."""
    x, y, theta = (float(v) for v in pose)
    p = np.asarray(points, dtype=float)
    c, s = math.cos(theta), math.sin(theta)
    return np.stack([x + c * p[..., 0] - s * p[..., 1], y + s * p[..., 0] + c * p[..., 1]], axis=-1)


def umeyama_2d(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation R (2x2) and translation t minimising ``sum |dst - (R src + t)|^2``
    (Umeyama, IEEE TPAMI 1991, without scale; a proper rotation, det R = +1)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    cov = (dst - mu_d).T @ (src - mu_s) / len(src)
    u, _, vt = np.linalg.svd(cov)
    s = np.diag([1.0, np.sign(np.linalg.det(u) * np.linalg.det(vt)) or 1.0])
    r = u @ s @ vt
    return r, mu_d - r @ mu_s


@njit(cache=True)
def _interpolate(q, t, p, out) -> None:
    n = t.size
    j = 1
    for k in range(q.size):
        if q[k] <= t[0]:
            out[k, 0], out[k, 1], out[k, 2] = p[0, 0], p[0, 1], p[0, 2]
            continue
        if q[k] >= t[n - 1]:
            out[k, 0], out[k, 1], out[k, 2] = p[n - 1, 0], p[n - 1, 1], p[n - 1, 2]
            continue
        if q[k] < t[j - 1]:  # queries out of order: search again from the start
            j = 1
        while t[j] <= q[k]:
            j += 1
        f = (q[k] - t[j - 1]) / (t[j] - t[j - 1])
        out[k, 0] = p[j - 1, 0] + f * (p[j, 0] - p[j - 1, 0])
        out[k, 1] = p[j - 1, 1] + f * (p[j, 1] - p[j - 1, 1])
        out[k, 2] = wrap(p[j - 1, 2] + f * wrap(p[j, 2] - p[j - 1, 2]))


def interpolate_poses(query_times, pose_times, poses) -> np.ndarray:
    """Poses (n, 3) at ``query_times`` from a time-sorted pose history, linear in x and y and
    along the shortest arc in theta; times outside the history get its first or last pose."""
    q = np.ascontiguousarray(query_times, dtype=np.float64).reshape(-1)
    t = np.ascontiguousarray(pose_times, dtype=np.float64).reshape(-1)
    p = np.ascontiguousarray(poses, dtype=np.float64).reshape(-1, 3)
    if t.size == 0:
        raise ValueError("interpolate_poses needs at least one pose")
    out = np.empty((q.size, 3))
    _interpolate(q, t, p, out)
    return out
