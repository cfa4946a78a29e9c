"""The SLAM core (the lab's ``OccupancyGridSLAM``), free of LCM and clocks.

Scans, odometry and (in mapping-only mode) reference poses are fed in as they come; a scan is
processed once the pose stream it needs covers its last ray, so every ray is placed from poses
interpolated at its own time. Per scan, by mode:

- ``full``: the particle filter localizes the scan against the map built so far, then the
  scan is added to the map from the estimated pose (the first scan maps from the start pose).
- ``mapping-only``: the scan is added to the map from the given poses (``TRUE_POSE`` of a
  simulation, or the ``SLAM_POSE`` of a log).
- ``localization-only``: the filter localizes against a fixed map (given); nothing is mapped.
- ``action-only``: the filter runs the action model alone (odometry plus its noise), and the
  scans are mapped from its estimate: what mapping on odometry alone looks like.

The pose reported for a scan is at its last ray's time: the filter's estimate composed with
the odometry moved since the filter's last update (the filter is not updated while the robot
stands still, below ``min_dist`` / ``min_theta``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from botlab.config import Config
from botlab.errors import BotlabError
from botlab.messages import wrap_angle
from botlab.slam.global_localization import ConvergenceMonitor, FreeSpaceSampler, spread_uniformly
from botlab.slam.mapping import Mapping
from botlab.slam.moving_laser_scan import LidarScan, PoseHistory, moving_laser_scan, relative_pose
from botlab.slam.occupancy_grid import OccupancyGrid
from botlab.slam.particle_filter import Estimate, ParticleFilter

FULL, MAPPING_ONLY, LOCALIZATION_ONLY, ACTION_ONLY = "full", "mapping-only", "localization-only", "action-only"
MODES = (FULL, MAPPING_ONLY, LOCALIZATION_ONLY, ACTION_ONLY)

# Scans waiting for their poses beyond this many are dropped, oldest first (a stalled pose stream).
MAX_PENDING_SCANS = 20


@dataclass(frozen=True)
class SlamResult:
    """What one processed scan gave: the pose at the scan's end (``utime``, us), whether the
    filter was updated, its estimate (None in mapping-only mode), and whether it is lost or
    (global localization) converged."""

    utime: int
    pose: tuple[float, float, float]
    updated: bool
    estimate: Estimate | None
    lost: bool
    converged: bool


def compose(a, b) -> tuple[float, float, float]:
    """Pose ``a`` followed by the relative motion ``b`` (both x, y, theta)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], wrap_angle(a[2] + b[2]))


class Slam:
    """Mapping and Monte Carlo localization over one occupancy grid."""

    def __init__(self, config: Config, mode: str = FULL, grid: OccupancyGrid | None = None,
                 num_particles: int | None = None, global_localization: bool = False,
                 seed: int | None = None) -> None:
        if mode not in MODES:
            raise BotlabError(f"unknown SLAM mode {mode!r}; use one of {', '.join(MODES)}")
        s = config.slam
        self.config = config
        self.mode = mode
        self.global_localization = global_localization
        if mode == LOCALIZATION_ONLY and grid is None:
            raise BotlabError("localization-only mode needs a map (--map FILE or slam.map_file)")
        if global_localization and mode != LOCALIZATION_ONLY:
            raise BotlabError("global localization needs localization-only mode and a map")
        self.grid = grid.copy() if grid is not None else OccupancyGrid.empty(
            s.map_width, s.map_height, s.meters_per_cell, s.map_origin_x, s.map_origin_y)
        self.mapping = Mapping.from_config(s)
        self.lidar_offset = config.robot.lidar_offset_x
        self.start = (s.start_x, s.start_y, wrap_angle(s.start_theta))
        self.odometry = PoseHistory()
        self.poses = PoseHistory()
        self.pending: deque[LidarScan] = deque()
        self.dropped_scans = 0
        self.scans = 0
        self.map_version = 0
        self._field_version = -1
        self._sampler: tuple[int, FreeSpaceSampler] | None = None
        self._last_odometry: np.ndarray | None = None
        # Relocalization watch (full mode, and localization from a known start): the last
        # reported pose with the odometry then, and when the estimate last jumped.
        self._watch_jumps = mode == FULL or (mode == LOCALIZATION_ONLY and not global_localization)
        self._reported: tuple[tuple[float, float, float], np.ndarray] | None = None
        self._jump_utime: int | None = None
        self.jumps = 0
        self.filter: ParticleFilter | None = None
        self.monitor: ConvergenceMonitor | None = None
        if mode != MAPPING_ONLY:
            if global_localization and num_particles is None:
                num_particles = s.global_particles
            self.filter = ParticleFilter.from_config(s, num_particles, seed)
            self.monitor = ConvergenceMonitor.from_config(s)
            if global_localization:
                spread_uniformly(self.filter, self.grid)
            else:
                self.filter.initialize(self.start)
            if mode in (FULL, LOCALIZATION_ONLY):
                self.filter.sampler = self._random_poses

    # ----- input ----------------------------------------------------------------------------

    def add_odometry(self, utime: int, pose) -> list[SlamResult]:
        self.odometry.add(utime, pose)
        return self.process_ready()

    def add_pose(self, utime: int, pose) -> list[SlamResult]:
        """A reference pose (mapping-only mode)."""
        self.poses.add(utime, pose)
        return self.process_ready()

    def add_scan(self, scan: LidarScan) -> list[SlamResult]:
        if scan.ranges.size == 0:
            return []
        self.pending.append(scan)
        while len(self.pending) > MAX_PENDING_SCANS:
            self.pending.popleft()
            self.dropped_scans += 1
        return self.process_ready()

    @property
    def _source(self) -> PoseHistory:
        return self.poses if self.mode == MAPPING_ONLY else self.odometry

    def process_ready(self) -> list[SlamResult]:
        """Process every waiting scan whose poses are now known."""
        out = []
        while self.pending and self._source.covers(self.pending[0].end_time):
            out.append(self.process(self.pending.popleft()))
        return out

    # ----- one scan -------------------------------------------------------------------------

    def process(self, scan: LidarScan) -> SlamResult:
        self.scans += 1
        if self.mode == MAPPING_ONLY:
            t, p = self.poses.arrays()
            world = moving_laser_scan(scan, t, p, self.lidar_offset)
            self._map(world)
            pose = tuple(float(v) for v in self.poses.at(scan.end_time))
            return SlamResult(scan.end_time, pose, False, None, False, False)
        pf = self.filter
        t, p = self.odometry.arrays()
        odom_end = self.odometry.at(scan.end_time)
        body = moving_laser_scan(scan, t, p, self.lidar_offset, frame_pose=odom_end)
        updated = False
        if self._last_odometry is None:
            self._last_odometry = odom_end
        elif pf.action.moved(self._last_odometry, odom_end):
            motion = pf.action.motion(self._last_odometry, odom_end)
            rays = None
            if self.mode in (FULL, LOCALIZATION_ONLY) and self.grid.occupied().any():
                if self._field_version != self.map_version:
                    pf.sensor.set_map(self.grid)
                    self._field_version = self.map_version
                rays = pf.sensor.rays(body)
            pf.update(motion, rays)
            step = math.hypot(odom_end[0] - self._last_odometry[0], odom_end[1] - self._last_odometry[1])
            self._last_odometry = odom_end
            updated = True
            if self.monitor.update(pf.estimate, step) and self.global_localization and pf.n > self.config.slam.num_particles:
                pf.resize(self.config.slam.num_particles)  # found: track with the usual count
        since = relative_pose(self._last_odometry, odom_end[None, :])[0]
        pose = compose(pf.estimate.pose, since)
        lost = pf.lost or self._relocalizing(scan.end_time, pose, odom_end)
        if self.mode == ACTION_ONLY or (self.mode == FULL and not lost):
            self._map(body.transformed(pose))  # never map from a pose that cannot be trusted
        return SlamResult(scan.end_time, pose, updated, pf.estimate, lost, self.monitor.converged)

    def _relocalizing(self, utime: int, pose, odom) -> bool:
        """Whether the estimate jumped within the last ``slam.lost_hold`` s: moved more than
        ``slam.jump_distance`` (or turned more than ``slam.jump_angle``) beyond what odometry
        moved since the last scan. Augmented MCL's random particles taking over after a
        kidnapping do that: until the new estimate has held, SLAM counts as lost."""
        if not self._watch_jumps:
            return False
        s = self.config.slam
        if self._reported is not None:
            last, last_odom = self._reported
            expected = compose(last, relative_pose(last_odom, odom[None, :])[0])
            if (math.hypot(pose[0] - expected[0], pose[1] - expected[1]) > s.jump_distance
                    or abs(wrap_angle(pose[2] - expected[2])) > s.jump_angle):
                self._jump_utime = utime
                self.jumps += 1
        self._reported = (pose, odom)
        return self._jump_utime is not None and utime - self._jump_utime < s.lost_hold * 1e6

    def _map(self, world_scan) -> None:
        self.mapping.update(self.grid, world_scan)
        self.map_version += 1

    def _random_poses(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Augmented MCL's random particles, over the current map's free space."""
        if self._sampler is None or self._sampler[0] != self.map_version:
            self._sampler = (self.map_version, FreeSpaceSampler(self.grid))
        return self._sampler[1].sample(k, rng)
