"""A robot driving in a synthetic arena with noisy odometry (for the SLAM tests)."""

from __future__ import annotations

import math

import numpy as np

from botlab.maps.grid import OccupancyGrid
from botlab.messages import lidar_msg_of
from botlab.slam.synthetic import synthetic_scan


def lap(n: int = 120, radius: float = 0.8, centre=(0.2, 0.25)) -> np.ndarray:
    """True poses (n, 3) around a circle inside the default arena, heading along the path."""
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    x = centre[0] + radius * np.cos(a)
    y = centre[1] + radius * np.sin(a)
    return np.column_stack([x, y, a + math.pi / 2])


def drive(grid: OccupancyGrid, truth: np.ndarray, seed: int = 1, drift: float = 0.02,
          range_noise: float = 0.005, period_us: int = 150_000):
    """Scans taken at each true pose (all rays at the scan's time: the robot stands while its
    lidar turns, then moves on) and odometry that drifts: each step's translation and rotation
    scaled by (1 + drift * normal). Yields (utime, odometry pose, true pose, lidar_t)."""
    rng = np.random.default_rng(seed)
    odom = np.array(truth[0], dtype=float)
    prev = truth[0]
    for k, pose in enumerate(truth):
        if k:
            c, s = math.cos(prev[2]), math.sin(prev[2])
            dx, dy = pose[0] - prev[0], pose[1] - prev[1]
            fwd, side = c * dx + s * dy, -s * dx + c * dy
            dth = math.atan2(math.sin(pose[2] - prev[2]), math.cos(pose[2] - prev[2]))
            fwd *= 1 + drift * rng.standard_normal()
            dth *= 1 + drift * rng.standard_normal()
            co, so = math.cos(odom[2]), math.sin(odom[2])
            odom = odom + [co * fwd - so * side, so * fwd + co * side, dth]
            prev = pose
        utime = 1_000_000 + k * period_us
        msg = lidar_msg_of(synthetic_scan(grid, pose, utime=utime, period_us=0, noise=range_noise, rng=rng))
        yield utime, odom.copy(), np.asarray(pose), msg
