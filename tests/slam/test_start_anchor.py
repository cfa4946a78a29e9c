"""The start anchor: back near the start, a scan aligned with the first one sets the pose."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.config import default_config
from botlab.geometry import between
from botlab.messages import LidarScan
from botlab.slam.slam import Slam
from botlab.slam.start_anchor import StartAnchor
from botlab.slam.synthetic import arena_grid, synthetic_scan

from slam_helpers import drive, lap

START = (0.2, -0.55, 0.3)


@pytest.fixture(scope="module")
def arena():
    return arena_grid(400, 400, 0.025)


def points_at(grid, pose, seed: int = 0) -> np.ndarray:
    """A scan's end points ((n, 2), robot frame) at ``pose``, with 5 mm range noise."""
    scan = synthetic_scan(grid, pose, noise=0.005, rng=np.random.default_rng(seed))
    r = np.asarray(scan.ranges)
    a = np.asarray(scan.angles)
    keep = (r > 0.15) & (r < 5.0)
    return np.column_stack((r[keep] * np.cos(a[keep]), r[keep] * np.sin(a[keep])))


def test_a_scan_near_the_start_is_aligned_with_the_first_one(arena):
    """The robot back 0.4 m from the start, its filter 5 cm and 2 degrees off: the alignment
    puts it within 1 cm and 0.3 degrees of the truth."""
    anchor = StartAnchor(START, points_at(arena, START), radius=1.0, min_score=0.5)
    truth = (START[0] + 0.4, START[1] + 0.1, START[2] - 0.5)
    off = (truth[0] + 0.04, truth[1] - 0.03, truth[2] + math.radians(2))
    aligned = anchor.align(off, points_at(arena, truth, seed=1))
    assert aligned is not None
    d = between(truth, aligned)
    assert math.hypot(d[0], d[1]) < 0.01
    assert abs(d[2]) < math.radians(0.3)
    assert anchor.alignments == 1


def test_far_from_the_start_or_a_poor_fit_changes_nothing(arena):
    """1.5 m from the start (beyond the radius), or a filter 0.2 m off in a place the first scan
    fits poorly at: no alignment."""
    anchor = StartAnchor(START, points_at(arena, START), radius=1.0, min_score=0.5)
    far = (START[0] + 1.5, START[1], START[2])
    assert anchor.align(far, points_at(arena, far)) is None
    assert anchor.align(START, np.zeros((5, 2))) is None  # too few points
    strict = StartAnchor(START, points_at(arena, START), radius=1.0, min_score=0.99)
    assert strict.align(START, points_at(arena, START, seed=2)) is None
    assert anchor.alignments == strict.alignments == 0


def _final_error(config, grid, truth, drift):
    slam = Slam(config, "full")
    for utime, odom, _, msg in drive(grid, truth, seed=4, drift=drift):
        slam.add_odometry(utime, odom)
        results = slam.add_scan(LidarScan.from_msg(msg))
    pose = results[-1].pose
    return slam, math.hypot(pose[0] - truth[-1][0], pose[1] - truth[-1][1])


def test_full_slam_back_at_its_start_is_anchored_there(arena):
    """Two laps with 8 % odometry noise, ending at the start: SLAM's last pose is within 1 cm of
    the truth and the anchor took part; with the anchor off, the same run is no nearer; a
    filter given a map (its frame is not the start's) makes no anchor."""
    truth = lap(120)
    truth = np.vstack([truth, truth, truth[:1]])
    cfg = default_config().replace(slam={"start_x": float(truth[0][0]), "start_y": float(truth[0][1]),
                                         "start_theta": float(truth[0][2])})
    slam, anchored = _final_error(cfg, arena, truth, 0.08)
    assert slam.anchor is not None and slam.anchor.alignments > 10
    assert anchored < 0.01
    off, unanchored = _final_error(cfg.replace(slam={"start_anchor_radius": 0.0}), arena, truth, 0.08)
    assert off.anchor is None
    assert anchored <= unanchored + 0.002
    assert Slam(cfg, "full", grid=arena).anchor is None
