"""UMBmark: Borenstein and Feng's benchmark and correction of systematic odometry errors.

J. Borenstein, L. Feng, "Measurement and correction of systematic odometry errors in mobile
robots", IEEE Trans. Robotics and Automation 12(6), 1996. The robot drives an L x L square n
times clockwise and n times counter-clockwise by dead reckoning alone; each run's return error
is ``eps = true end - odometry end`` in the frame of the run's start pose (x forward, y left).
With the centres of gravity ``x_cw, y_cw, x_ccw, y_ccw`` of those errors::

    alpha = (x_cw + x_ccw) / (-4 L)    or  (y_cw - y_ccw) / (-4 L)   # turn error per corner (rad)
    beta  = (x_cw - x_ccw) / (-4 L)    or  (y_cw + y_ccw) / (-4 L)   # curve per straight leg (rad)
    R     = (L / 2) / sin(beta / 2)                                  # radius of that curve (m)
    E_d   = D_R / D_L = (R + b / 2) / (R - b / 2)                    # wheel-diameter ratio
    E_b   = (pi / 2) / (pi / 2 - alpha)                              # b_actual / b_nominal

botlab averages the x and y forms of alpha and beta (they agree for small errors). The runs also
scatter (non-systematic error: on the simulated MBot, the floor's slowly varying traction noise),
which UMBmark cannot correct; ``wheel_base_sigma`` is the standard error of the corrected wheel
base that this scatter leaves (from the runs' sample spread), so a correction smaller than about
two of it is not one: more runs (``--runs``) shrink it. A square
driven by dead reckoning, with a wheel base b_actual = E_b b and a right wheel E_d times the
left, returns (to first order) ``eps_ccw = 2 L (beta - alpha, alpha - beta)`` and
``eps_cw = -2 L (alpha + beta, alpha + beta)``, which these formulas invert.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.geometry import between, wrap_angle

Pose = tuple[float, float, float]


def return_error(true_start: Pose, true_end: Pose, odo_start: Pose, odo_end: Pose) -> tuple[float, float]:
    """One run's return error (m): the true motion minus the odometry's, in the start frame."""
    t = between(true_start, true_end)
    o = between(odo_start, odo_end)
    return (t[0] - o[0], t[1] - o[1])


@dataclass(frozen=True)
class UmbmarkResult:
    side: float                      # m
    cw_center: tuple[float, float]   # m
    ccw_center: tuple[float, float]  # m
    e_max_systematic: float          # m, Borenstein's measure: the larger centre-of-gravity distance
    alpha: float                     # rad
    beta: float                      # rad
    wheel_base_factor: float         # E_b
    wheel_diameter_ratio: float      # E_d = D_R / D_L
    wheel_base: float                # m, corrected
    wheel_base_sigma: float | None   # m, its standard error from the runs' scatter (None: one run a way)
    left_diameter: float             # m, corrected (their mean kept)
    right_diameter: float            # m


def umbmark(cw_errors, ccw_errors, side: float, wheel_base: float, wheel_diameter: float) -> UmbmarkResult:
    """Corrections from the return errors (arrays of (x, y), m) of the CW and CCW runs."""
    cw = np.asarray(cw_errors, dtype=float).reshape(-1, 2)
    ccw = np.asarray(ccw_errors, dtype=float).reshape(-1, 2)
    if len(cw) == 0 or len(ccw) == 0:
        raise ValueError("UMBmark needs at least one clockwise and one counter-clockwise run")
    xcw, ycw = cw.mean(axis=0)
    xccw, yccw = ccw.mean(axis=0)
    L = float(side)
    alpha = 0.5 * ((xcw + xccw) / (-4 * L) + (ycw - yccw) / (-4 * L))
    beta = 0.5 * ((xcw - xccw) / (-4 * L) + (ycw + yccw) / (-4 * L))
    eb = (math.pi / 2) / (math.pi / 2 - alpha)
    if len(cw) > 1 and len(ccw) > 1:
        # alpha = (x_cw + x_ccw + y_cw - y_ccw) / (-8 L): the variance of the four centre coordinates
        var = (cw.var(axis=0, ddof=1).sum() / len(cw) + ccw.var(axis=0, ddof=1).sum() / len(ccw)) / (64 * L * L)
        sigma_b = float(wheel_base * math.sqrt(var) * (math.pi / 2) / (math.pi / 2 - alpha) ** 2)
    else:
        sigma_b = None
    if abs(beta) < 1e-12:
        ed = 1.0
    else:
        radius = (L / 2) / math.sin(beta / 2)
        ed = (radius + wheel_base / 2) / (radius - wheel_base / 2)
    return UmbmarkResult(
        side=L, cw_center=(float(xcw), float(ycw)), ccw_center=(float(xccw), float(yccw)),
        e_max_systematic=float(max(math.hypot(xcw, ycw), math.hypot(xccw, yccw))),
        alpha=float(alpha), beta=float(beta), wheel_base_factor=float(eb), wheel_diameter_ratio=float(ed),
        wheel_base=float(eb * wheel_base), wheel_base_sigma=sigma_b, left_diameter=float(2 / (ed + 1) * wheel_diameter),
        right_diameter=float(2 / (1 / ed + 1) * wheel_diameter))


def square_path(start: Pose, side: float, clockwise: bool, laps: int = 1) -> list[Pose]:
    """Waypoints of ``laps`` squares of ``side`` m from ``start``, first leg straight ahead; each
    pose's theta points toward the next, the last faces the start's heading."""
    x0, y0, th = start
    turn = -1.0 if clockwise else 1.0
    corners = [(0.0, 0.0), (side, 0.0), (side, turn * side), (0.0, turn * side)]
    c, s = math.cos(th), math.sin(th)
    pts = [(x0 + c * px - s * py, y0 + s * px + c * py) for px, py in corners]
    seq = [pts[0]] + [pts[(i + 1) % 4] for i in range(4 * laps)]
    out = []
    for i, (x, y) in enumerate(seq):
        if i + 1 < len(seq):
            heading = math.atan2(seq[i + 1][1] - y, seq[i + 1][0] - x)
        else:
            heading = th
        out.append((x, y, wrap_angle(heading)))
    return out
