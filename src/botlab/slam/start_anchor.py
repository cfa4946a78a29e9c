"""The start anchor: back near where it started, the robot aligns its scan with the first one.

Full SLAM on a fresh map puts the map frame at the start pose, so the first scan is the one view
whose pose is known exactly. The map built while driving drifts (a slipping wheel, the small
biases of a filter that maps from its own estimate), and a robot that comes home localizes
against that drifted map: home by SLAM can lie centimetres from the real start. Near the start,
each scan is therefore also refined (Gauss-Newton on the likelihood field of the first scan's end
points, :func:`botlab.slam.scan_matcher.refine`) from the filter's pose; a fit at least
``min_score`` good, within ``MAX_CORRECTION`` of that pose, is where the robot is (a loop
closure with the first scan, in a particle filter).
"""

from __future__ import annotations

import math

import numpy as np

from botlab.geometry import between, transform_points
from botlab.slam.scan_matcher import refine
from botlab.slam.submaps import Field, likelihood_field, spread, thin

RESOLUTION = 0.025     # m, the first scan's field ...
SIGMA = 0.05           # m, ... and its Gaussian round each end point
VOXEL = 0.025          # m, points thinned to one per square this size
MATCH_POINTS = 400     # a scan's points aligned at most
MAX_CORRECTION = (0.25, math.radians(10.0))  # m, rad: a larger move is another place, not drift


class StartAnchor:
    """The first scan's field in the map frame; :meth:`align` a later scan near the start."""

    def __init__(self, start, points: np.ndarray, radius: float, min_score: float) -> None:
        """``points``: the first scan's end points ((n, 2), robot frame) taken at ``start``."""
        self.start = tuple(float(v) for v in start)
        self.radius, self.min_score = float(radius), float(min_score)
        self.field: Field = likelihood_field(transform_points(self.start, thin(points, VOXEL)), RESOLUTION, SIGMA)
        self.alignments = 0    # scans whose pose the anchor set

    def near(self, pose) -> bool:
        return math.hypot(pose[0] - self.start[0], pose[1] - self.start[1]) <= self.radius

    def align(self, pose, points: np.ndarray) -> tuple[float, float, float] | None:
        """The pose of a scan with end points ``points`` ((n, 2), robot frame) that the filter
        puts at ``pose``, aligned with the first scan; None when the robot is not near the start,
        or the fit is poor or moves it too far."""
        if not self.near(pose) or len(points) < 10:
            return None
        pts = spread(thin(points, VOXEL), MATCH_POINTS)
        m = refine(self.field, pts, pose)
        d = between(pose, m.pose)
        if m.score < self.min_score or math.hypot(d[0], d[1]) > MAX_CORRECTION[0] or abs(d[2]) > MAX_CORRECTION[1]:
            return None
        self.alignments += 1
        return m.pose
