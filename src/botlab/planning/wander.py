"""Careful wandering on the lidar alone, for a robot that does not know where it is.

Global localization needs the robot to move so that new views disambiguate the map, but it
cannot plan on a pose it does not have. The wander is a two-state rule on one scan (ranges in
metres, counter-clockwise angles in the robot frame) and the odometry heading:

- **turn**: turn in place toward a chosen heading (the most open direction of the scan when it
  was chosen, by the odometry's heading, which drifts slowly enough for this);
- **drive**: drive straight while the corridor ahead, the robot's disc widened by
  ``side_margin``, is clear for ``stop_distance`` beyond the robot's radius; when it is not,
  choose a new heading, preferring open directions away from the one just driven.

Speeds are in m/s and rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.geometry import wrap_angle


@dataclass(frozen=True)
class WanderParams:
    robot_radius: float = 0.1
    stop_distance: float = 0.2     # m of free space to keep ahead, beyond the robot's radius
    side_margin: float = 0.06      # m beside the robot's disc that must be clear to drive
    forward_speed: float = 0.15    # m/s
    turn_speed: float = 0.8        # rad/s
    heading_tolerance: float = 0.1  # rad, a turn this close to its heading is done
    max_range: float = 5.0         # m, longer or missing rays count as this


@dataclass
class WanderState:
    heading: float | None = None   # odometry heading being turned to / driven along (rad)
    driving: bool = False


def _ranges(ranges, angles_ccw, p: WanderParams) -> tuple[np.ndarray, np.ndarray]:
    r = np.asarray(ranges, float)
    a = np.asarray(angles_ccw, float)
    return np.where((r > 0) & np.isfinite(r), np.minimum(r, p.max_range), p.max_range), a


def clear_ahead(r: np.ndarray, a: np.ndarray, p: WanderParams) -> float:
    """Free distance (m) straight ahead along the robot's widened disc (rays with a return).
    A robot already nearer a wall than the widened disc (put down beside it) is widened only
    to just inside that wall, so that it can drive along it, away."""
    half = min(p.robot_radius + p.side_margin, max(p.robot_radius + 0.01, float(r.min()) - 0.01))
    ahead = (np.abs(a) < math.pi / 2) & (np.abs(r * np.sin(a)) < half)
    return float(np.min(r[ahead] * np.cos(a[ahead]))) if ahead.any() else p.max_range


def open_direction(r: np.ndarray, a: np.ndarray, avoid: float | None = None) -> float:
    """The bearing (rad, robot frame) of the most open direction: the longest ranges smoothed
    over a 30 degree window, discounted near ``avoid`` (a bearing to turn away from)."""
    order = np.argsort(a)
    a_s, r_s = a[order], r[order]
    k = max(1, r_s.size // 24)
    smooth = np.convolve(np.concatenate((r_s[-k:], r_s, r_s[:k])), np.ones(2 * k + 1) / (2 * k + 1), "valid")
    if avoid is not None:
        away = np.abs(wrap_angle(a_s - avoid))
        smooth = smooth * (0.4 + 0.6 * away / math.pi)
    return float(a_s[int(np.argmax(smooth))])


def wander_step(state: WanderState, ranges, angles_ccw, heading: float,
                p: WanderParams) -> tuple[float, float]:
    """(trans_v, angular_v) for one scan and the odometry ``heading``; updates ``state``."""
    r, a = _ranges(ranges, angles_ccw, p)
    if r.size == 0:
        return 0.0, 0.0
    if state.driving:
        assert state.heading is not None  # chosen before driving starts
        if clear_ahead(r, a, p) > p.stop_distance + p.robot_radius:
            err = wrap_angle(state.heading - heading)
            return p.forward_speed, max(-0.5, min(0.5, 2.0 * err))
        state.driving = False
        state.heading = wrap_angle(heading + open_direction(r, a, avoid=0.0))
    if state.heading is None:
        state.heading = wrap_angle(heading + open_direction(r, a))
    err = wrap_angle(state.heading - heading)
    if abs(err) > p.heading_tolerance:
        return 0.0, math.copysign(p.turn_speed, err)
    if clear_ahead(r, a, p) > p.stop_distance + p.robot_radius:
        state.driving = True
        return p.forward_speed, 0.0
    # Facing the chosen way but it closed up: choose again, away from here.
    state.heading = wrap_angle(heading + open_direction(r, a, avoid=0.0))
    return 0.0, p.turn_speed
