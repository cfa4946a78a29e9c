"""Careful wandering on the lidar alone, for a robot that does not know where it is.

Global localization needs the robot to move so that the scans disambiguate the map, but it
cannot plan on a pose it does not have. :func:`wander_command` is a reactive rule on one scan
(ranges in metres, counter-clockwise angles in the robot frame): drive forward while the sector
ahead is clear beyond ``stop_distance`` plus the robot's radius, steering toward the most open
direction ahead; otherwise turn in place toward the most open direction. Speeds are in m/s and
rad/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WanderParams:
    robot_radius: float = 0.1
    stop_distance: float = 0.2     # m of free space to keep ahead, beyond the robot's radius
    front_half_angle: float = 0.6  # rad, the sector that must be clear to drive
    forward_speed: float = 0.15    # m/s
    turn_speed: float = 0.8        # rad/s
    steer_gain: float = 1.0        # rad/s per rad of bearing to the open direction
    max_range: float = 5.0         # m, longer or missing rays count as this


def wander_command(ranges, angles_ccw, p: WanderParams, turn_sign: float = 1.0) -> tuple[float, float]:
    """(trans_v, angular_v) for one scan."""
    r = np.asarray(ranges, float)
    a = np.asarray(angles_ccw, float)
    r = np.where((r > 0) & np.isfinite(r), np.minimum(r, p.max_range), p.max_range)
    if r.size == 0:
        return 0.0, 0.0
    # A ray at bearing a constrains a straight drive only if it passes within the robot's
    # radius of its path: its lateral offset r*sin(a) is below the radius.
    ahead = (np.abs(a) < math.pi / 2) & (np.abs(r * np.sin(a)) < p.robot_radius + 0.02)
    front = ahead & (np.abs(a) < p.front_half_angle)
    blocked_at = float(np.min(r[ahead] * np.cos(a[ahead]))) if ahead.any() else p.max_range
    # The most open direction: the bearing of the longest smoothed range.
    order = np.argsort(a)
    a_s, r_s = a[order], r[order]
    k = max(1, r_s.size // 24)
    smooth = np.convolve(np.concatenate((r_s[-k:], r_s, r_s[:k])), np.ones(2 * k + 1) / (2 * k + 1), "valid")
    best = float(a_s[int(np.argmax(smooth))])
    if blocked_at > p.stop_distance + p.robot_radius and front.any():
        steer = p.steer_gain * max(-p.front_half_angle, min(p.front_half_angle, best))
        slow = min(1.0, (blocked_at - p.robot_radius) / (3 * p.stop_distance))
        return p.forward_speed * slow, steer
    direction = math.copysign(1.0, best) if abs(best) > 0.1 else turn_sign
    return 0.0, p.turn_speed * direction
