"""The lidar stop: the speed in the direction of travel bounded by the lidar's own returns.

Whatever the pose estimate says, a robot must not drive into what its lidar sees. The disc of
``radius`` touches a return (x, y) of its own frame after driving ``x - sqrt(radius^2 - y^2)``
straight ahead (:func:`free_travel`); the speed is bounded so that it stops ``stop_gap`` short of
it within ``stop_time`` (:func:`obstacle_speed`).

The lidar sees nothing nearer than its ``min_range``, so a wall the robot closes on drops out
of the scans just before it matters: :class:`NearField` keeps the returns of earlier scans that
a new one cannot see (now within ``min_range`` of the lidar), in the odometry's frame, with every
return of the new scan (each placed from the odometry pose at its ray's own time: the lidar turns
once in 0.15 s, 4.5 cm of travel at 0.3 m/s), until the robot has moved so that the lidar sees
their place again (a robot carried off with a wall that near keeps it until then). Only a return
with a neighbour in its own turn (the ray before or after it ends within ``CONFIRM_DISTANCE``) is
kept so: a wall gives runs of returns side by side, a spurious return stands alone, and spurious
returns kept for good would pile up in front of the robot until they stopped it.
"""

from __future__ import annotations

import math

import numpy as np

from botlab.config import MotionControllerConfig
from botlab.geometry import compose, inverse, transform_points

Pose = tuple[float, float, float]
MAX_UNSEEN = 2000  # returns kept from earlier scans, the newest (a few scans' worth within reach)
CONFIRM_DISTANCE = 0.03  # m: a return whose neighbour in the turn ends this near is part of a surface


def free_travel(x: np.ndarray, y: np.ndarray, radius: float, half_width: float) -> float:
    """How far the disc can drive ahead (+x) before it touches one of the points (x, y): over the
    points ahead within ``half_width`` (at most ``radius``) of its centre line, so that a wall
    beside it that it would only graze does not count. The second nearest, so that one stray
    return does not stop it; inf with fewer than two points in the way."""
    w = min(half_width, radius)
    ahead = (x > 0.0) & (np.abs(y) < w)
    if np.count_nonzero(ahead) < 2:
        return math.inf
    gaps = x[ahead] - np.sqrt(radius * radius - y[ahead] ** 2)
    return float(np.partition(gaps, 1)[1])


def obstacle_speed(travel: float, cfg: MotionControllerConfig) -> float:
    """The fastest speed (m/s) that stops ``stop_gap`` m short of an obstacle ``travel`` m ahead
    within ``stop_time`` s: ``(travel - stop_gap) / stop_time``, not below 0."""
    return max(0.0, (travel - cfg.stop_gap) / cfg.stop_time)


class NearField:
    """The lidar returns around the robot, kept in the odometry frame."""

    def __init__(self, lidar_x: float, min_range: float) -> None:
        self.lidar_x = lidar_x          # the lidar's centre ahead of the robot's (m)
        self.min_range = min_range
        self.points = np.zeros((0, 2))  # odometry frame (m)
        self.confirmed = np.zeros(0, bool)  # beside another return of its turn (may be kept unseen)

    def add_scan(self, ray_poses: np.ndarray, odometry: Pose, ranges: np.ndarray, angles: np.ndarray) -> None:
        """A scan's ranges (m; 0 or not finite: no return) at counter-clockwise ``angles`` (rad),
        each ray taken with the robot at its row of ``ray_poses`` (n, 3), and ending with the
        robot at ``odometry``."""
        ok = np.isfinite(ranges) & (ranges > 0.0)
        r, a = ranges[ok], angles[ok]
        local = np.stack([self.lidar_x + r * np.cos(a), r * np.sin(a), np.zeros_like(r)], axis=-1)
        new = compose(np.asarray(ray_poses, dtype=float)[ok], local)[:, :2]
        step = np.hypot(*np.diff(new, axis=0).T) <= CONFIRM_DISTANCE  # ray i to ray i + 1
        confirmed = np.zeros(len(new), bool)
        confirmed[1:] |= step
        confirmed[:-1] |= step
        old = transform_points(inverse(odometry), self.points)
        unseen = (np.hypot(old[:, 0] - self.lidar_x, old[:, 1]) < self.min_range) & self.confirmed
        self.points = np.concatenate([new, self.points[unseen][-MAX_UNSEEN:]])
        self.confirmed = np.concatenate([confirmed, self.confirmed[unseen][-MAX_UNSEEN:]])

    def around(self, odometry: Pose) -> np.ndarray:
        """The returns (n, 2) in the frame of the robot at ``odometry``."""
        return transform_points(inverse(odometry), self.points)
