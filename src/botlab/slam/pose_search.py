"""Exhaustive pose search: every place in a map where what the robot has seen fits.

A particle filter keeps only the places its particles happen to cover, and one sharp scan can
empty the right place before the view that tells look-alike places apart arrives. The search
here keeps nothing between calls: it scores the robot's scan history (every scan's end points,
placed by odometry relative to the robot now, thinned to one point per ``voxel``, over the last
few metres driven) at every
position of the map's free space (on a ``stride`` grid, at least ``clearance`` from a wall)
and every heading (``heading_step``), on a likelihood field blurred to ``coarse_sigma``; the
best distinct peaks are then refined by local grid searches, first on the blurred field, then
on the filter's own. This is correlative scan matching (Olson, "Real-time correlative
scan matching", ICRA 2009) over the whole map instead of a window.

A peak's score is the summed log-likelihood of the points (the sensor model's table), so two
peaks' difference is the log of how many times better one explains everything seen.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from botlab.geometry import between, wrap_angle
from botlab.slam.moving_laser_scan import MovingLaserScan
from botlab.maps.grid import OccupancyGrid
from botlab.slam.sensor_model import Rays, SensorModel


@dataclass(frozen=True)
class Hypothesis:
    """A pose (m, rad) and the summed log-likelihood of the scan history from it."""

    x: float
    y: float
    theta: float
    score: float

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)

    def near(self, pose, distance: float, angle: float) -> bool:
        return (math.hypot(self.x - pose[0], self.y - pose[1]) <= distance
                and abs(wrap_angle(self.theta - pose[2])) <= angle)


class ScanHistory:
    """Scan end points in the odometry frame, each scan thinned to one point per ``voxel`` (m)
    square, with the distance the odometry had driven when it was taken. Odometry drifts, so a
    search reads only the scans of the last ``window`` metres driven."""

    def __init__(self, voxel: float = 0.05, min_range: float = 0.15, max_range: float = 5.0,
                 window: float = 3.0) -> None:
        self.voxel, self.min_range, self.max_range = float(voxel), float(min_range), float(max_range)
        self.window = float(window)
        self.scans: deque[tuple[float, np.ndarray, np.ndarray]] = deque()
        self.driven = 0.0
        self._last: tuple[float, float] | None = None

    def __len__(self) -> int:
        return len(self.scans)

    def _thin(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One point per voxel, the first of each."""
        keys = np.floor(x / self.voxel).astype(np.int64) * 1_000_003 + np.floor(y / self.voxel).astype(np.int64)
        _, first = np.unique(keys, return_index=True)
        return x[first], y[first]

    def add(self, body: MovingLaserScan, odometry) -> None:
        """A scan in the robot's frame at its end, with the odometry pose of that moment."""
        if self._last is not None:
            self.driven += math.hypot(odometry[0] - self._last[0], odometry[1] - self._last[1])
        self._last = (float(odometry[0]), float(odometry[1]))
        keep = (body.ranges >= self.min_range) & (body.ranges <= self.max_range)
        ex, ey = body.endpoints()
        c, s = math.cos(odometry[2]), math.sin(odometry[2])
        x, y = self._thin(odometry[0] + c * ex[keep] - s * ey[keep], odometry[1] + s * ex[keep] + c * ey[keep])
        self.scans.append((self.driven, x, y))
        while self.scans and self.scans[0][0] < self.driven - self.window:
            self.scans.popleft()

    def clear(self) -> None:
        self.scans.clear()

    def relative_to(self, odometry) -> tuple[np.ndarray, np.ndarray]:
        """The window's points, one per voxel (the latest scan's first), in the robot's frame
        at the odometry pose ``odometry``."""
        if not self.scans:
            return np.empty(0), np.empty(0)
        x, y = self._thin(np.concatenate([s[1] for s in reversed(self.scans)]),
                          np.concatenate([s[2] for s in reversed(self.scans)]))
        p = between(np.asarray(odometry, float), np.column_stack((x, y, np.zeros(x.size))))
        return p[:, 0], p[:, 1]


def _rays(sensor: SensorModel, x: np.ndarray, y: np.ndarray) -> Rays:
    """The window's points as rays from the robot (the end-point model looks one cell before
    and after each end point along its ray: the direction from the robot to the point)."""
    cpm = sensor.require_field().cells_per_meter
    r = np.maximum(np.hypot(x, y), 1e-9)
    return Rays((x * cpm).astype(np.float32), (y * cpm).astype(np.float32),
                (x / r).astype(np.float32), (y / r).astype(np.float32))


class PoseSearch:
    """The search over one map (see the module docstring); ``sensor`` is the filter's model,
    whose field refines the peaks."""

    def __init__(self, grid: OccupancyGrid, sensor: SensorModel, clearance: float = 0.08,
                 stride: float = 0.1, heading_step: float = math.radians(3.0),
                 coarse_sigma: float = 0.1, max_points: int = 500, peaks: int = 40) -> None:
        self.fine = sensor
        if sensor.field is None:
            sensor.set_map(grid)
        self.coarse = replace_sigma(sensor, coarse_sigma)
        self.coarse.set_map(grid)
        self.stride, self.heading_step = float(stride), float(heading_step)
        self.max_points, self.peaks = int(max_points), int(peaks)
        free = grid.cells < 0
        clear = distance_transform_edt(grid.cells <= 0) * grid.meters_per_cell >= clearance
        step = max(1, int(round(stride / grid.meters_per_cell)))
        ys, xs = np.nonzero((free & clear)[::step, ::step])
        self.positions = np.column_stack((grid.origin_x + (xs * step + 0.5) * grid.meters_per_cell,
                                          grid.origin_y + (ys * step + 0.5) * grid.meters_per_cell))
        self.headings = np.arange(-math.pi, math.pi, self.heading_step) + self.heading_step
        # every candidate pose, position-major: what the coarse pass scores
        self._cx = np.repeat(self.positions[:, 0], len(self.headings))
        self._cy = np.repeat(self.positions[:, 1], len(self.headings))
        self._ct = np.tile(self.headings, len(self.positions))

    def _points(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """At most ``max_points`` of the points, evenly through them (the same for the same input)."""
        if x.size > self.max_points:
            pick = np.linspace(0, x.size - 1, self.max_points).astype(np.int64)
            x, y = x[pick], y[pick]
        return x, y

    def hypotheses(self, x: np.ndarray, y: np.ndarray, count: int | None = None,
                   separation: float = 0.25, separation_angle: float = 0.35) -> list[Hypothesis]:
        """The ``count`` (default ``peaks``) best distinct poses (no two within ``separation`` m and
        ``separation_angle`` rad of each other) for points ``x``, ``y`` (m, robot frame), best
        first, each refined on the fine field."""
        x, y = self._points(np.asarray(x, float), np.asarray(y, float))
        if x.size == 0 or self.positions.size == 0:
            return []
        count = self.peaks if count is None else count
        px, py, pt = self._cx, self._cy, self._ct
        coarse, fine = _rays(self.coarse, x, y), _rays(self.fine, x, y)
        scores = self.coarse.log_likelihood(px, py, pt, coarse)
        pool = min(scores.size, 200 * count)
        top = np.argpartition(scores, scores.size - pool)[scores.size - pool:]
        top = top[np.argsort(scores[top])[::-1]]
        peaks: list[Hypothesis] = []
        for i in top:
            h = Hypothesis(float(px[i]), float(py[i]), float(pt[i]), float(scores[i]))
            if not any(h.near(p.pose, separation, separation_angle) for p in peaks):
                peaks.append(h)
                if len(peaks) == count:
                    break
        refined = [self.refine(self.refine(p.pose, coarse, self.coarse, self.stride / 2,
                                           self.heading_step / 2, 2).pose, fine)
                   for p in peaks]
        return sorted(refined, key=lambda h: -h.score)

    def refine(self, pose: tuple[float, float, float], rays: Rays, sensor: SensorModel | None = None,
               step: float | None = None, heading_step: float | None = None, levels: int = 4) -> Hypothesis:
        """A local grid search around ``pose`` (5 x 5 x 5 poses, ``step`` m and ``heading_step``
        rad apart, both halved at each of ``levels`` levels), on ``sensor``'s field (default:
        the fine one, from a quarter of the coarse steps)."""
        sensor = sensor or self.fine
        dxy = self.stride / 4 if step is None else step
        dth = self.heading_step / 4 if heading_step is None else heading_step
        best = Hypothesis(*pose, -math.inf)
        offsets = np.arange(-2, 3, dtype=np.float64)
        gx, gy, gt = (a.ravel() for a in np.meshgrid(offsets, offsets, offsets, indexing="ij"))
        for _ in range(levels):
            cx, cy, ct = best.pose
            x, y, t = cx + gx * dxy, cy + gy * dxy, ct + gt * dth
            s = sensor.log_likelihood(x, y, t, rays)
            i = int(np.argmax(s))
            if s[i] > best.score:
                best = Hypothesis(float(x[i]), float(y[i]), float(wrap_angle(t[i])), float(s[i]))
            dxy, dth = dxy / 2, dth / 2
        return best

    def score(self, pose, x: np.ndarray, y: np.ndarray) -> Hypothesis:
        """One pose's hypothesis, refined, for the given points (the same thinning as a search)."""
        x, y = self._points(np.asarray(x, float), np.asarray(y, float))
        return self.refine(pose, _rays(self.fine, x, y))


def replace_sigma(sensor: SensorModel, sigma_hit: float) -> SensorModel:
    """A copy of ``sensor``'s parameters with another ``sigma_hit`` and no map."""
    return SensorModel(sensor.kind, sigma_hit, sensor.z_hit, sensor.z_rand, sensor.ray_stride,
                       sensor.max_likelihood_distance, sensor.min_range, sensor.max_range, 1)
