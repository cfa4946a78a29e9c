"""``botlab bench mapping``: rays integrated into the log-odds grid per second.

- 5 m rays on 5 cm cells (100 cells each) in every direction from near the middle of a
  400 x 400 grid: the kernel's raw rate.
- one 290-ray scan of the 200 x 200 synthetic arena (rays of 0.3-3 m), per-ray poses
  interpolated from a pose history included: what a SLAM update pays for mapping.
"""

from __future__ import annotations

import math

import numpy as np

from botlab.bench.common import figure, timings
from botlab.config import Config
from botlab.slam.mapping import Mapping, integrate_rays
from botlab.slam.moving_laser_scan import moving_laser_scan
from botlab.maps.grid import OccupancyGrid
from botlab.slam.synthetic import arena_grid, synthetic_scan


def run(config: Config, quick: bool = False) -> list[dict]:
    s = config.slam
    rng = np.random.default_rng(0)
    n = 290 * 50
    grid = OccupancyGrid.empty(400, 400, 0.05)
    x, y = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n)
    theta = rng.uniform(-math.pi, math.pi, n)
    ranges = np.full(n, 4.999)
    samples = timings(lambda: integrate_rays(grid, x, y, theta, ranges, s.hit_odds, s.miss_odds,
                                             s.min_laser_distance, 5.0, s.hit_gap), 5 if quick else 30)
    raw = figure("mapping rays per second (CPU time), 5 m rays on 5 cm cells", n / samples.cpu, "rays/s",
                 params={"rays_per_call": n, "cells_per_ray": 100, "grid": "400x400 @ 0.05 m"},
                 wall_median=float(np.median(n / samples.wall)))

    arena = arena_grid()
    scan = synthetic_scan(arena, (-0.2, 0.0, 0.3), num_rays=290)
    pose_t = [scan.start_time, scan.end_time]
    poses = [(-0.22, 0.0, 0.28), (-0.2, 0.0, 0.3)]
    mapping = Mapping.from_config(s)
    work = arena.copy()

    def one_scan():
        mapping.update(work, moving_laser_scan(scan, pose_t, poses, config.robot.lidar_offset_x))

    per_scan = timings(one_scan, 20 if quick else 300)
    scan_fig = figure("mapping one 290-ray arena scan (moving laser scan + integration)",
                      per_scan, "ms", scale=1e3, params={"rays": 290, "grid": "200x200 @ 0.05 m"})
    return [raw, scan_fig]
