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

While tracking (full mode, and localization from a known start) SLAM is lost when augmented
MCL's fit collapses or the estimate has just jumped; a collapse, or a scan whose rays pass
through walls the map is sure of (such a scan is not mapped), starts an exhaustive search of
the map for the scans seen since (:meth:`Slam._recover`), which keeps the estimate, moves the
particles to the one place that fits clearly better (the kidnapped robot), or holds SLAM lost
while several places fit. Global localization checks a converged cloud the same way
(:mod:`botlab.slam.global_localization`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from botlab.config import Config
from botlab.errors import BotlabError
from botlab.geometry import between, compose, inverse, pose_tuple, wrap_angle
from botlab.slam.global_localization import (ConvergenceMonitor, FreeSpaceSampler, Verdict, judge, reseed,
                                             spread_uniformly)
from botlab.slam.mapping import Mapping, MapUndo
from botlab.slam.moving_laser_scan import OdometryHistory, moving_laser_scan
from botlab.messages import LidarScan
from botlab.geometry import PoseHistory
from botlab.maps.grid import EXPLORED_LOG_ODDS, OccupancyGrid
from botlab.maps.raycast import WallGrid, rays_through_walls
from botlab.slam.particle_filter import Estimate, ParticleFilter
from botlab.slam.pose_search import Hypothesis, PoseSearch, ScanHistory
from botlab.slam.start_anchor import StartAnchor

FULL, MAPPING_ONLY, LOCALIZATION_ONLY, ACTION_ONLY = "full", "mapping-only", "localization-only", "action-only"
GRAPH = "graph"  # :class:`botlab.slam.graph_slam.GraphSlam`
MODES = (FULL, MAPPING_ONLY, LOCALIZATION_ONLY, ACTION_ONLY, GRAPH)

# Scans waiting for their poses beyond this many are dropped, oldest first (a stalled pose stream).
MAX_PENDING_SCANS = 20


def queue_scan(pending: deque, scan: LidarScan) -> int:
    """Queue ``scan`` to wait for its poses (an empty scan is not queued); the oldest scans
    beyond MAX_PENDING_SCANS are dropped. Returns how many were dropped."""
    if scan.ranges.size == 0:
        return 0
    pending.append(scan)
    dropped = 0
    while len(pending) > MAX_PENDING_SCANS:
        pending.popleft()
        dropped += 1
    return dropped
# An estimate's move beyond odometry within this many standard deviations of the action
# model's noise for the motion is the filter's own correction, not a jump.
JUMP_SIGMAS = 4.0
# The robot stands (or turns in place) when its odometry moved less than this (m) in the last second.
STANDING_DISTANCE, STANDING_ANGLE = 0.05, 0.1
# Augmented MCL's random particles are drawn from the free cells of a map this many mapped
# scans old at most.
SAMPLER_REFRESH_SCANS = 50
# The pose search judges nothing by fewer scan-history points than this.
MIN_SEARCH_POINTS = 30
# A ray sees through a wall when it meets a cell of at least these log-odds (the confidence of
# an explored free cell, the other way) more than this far (m) before its end: farther than a
# pose a few centimetres or a degree off moves a ray end (slip, range outliers: at most 8.5 % of
# a scan's rays in five runs on generated mazes, against 15-36 % from a kidnapped robot's first scans).
SEE_THROUGH_ODDS, SEE_THROUGH_MARGIN = EXPLORED_LOG_ODDS, 0.2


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


def moved(a, b, distance: float, angle: float) -> bool:
    """Whether odometry pose ``b`` lies at least ``distance`` m or ``angle`` rad from ``a``."""
    d = between(a, b)
    return math.hypot(d[0], d[1]) >= distance or abs(d[2]) >= angle


class Slam:
    """Mapping and Monte Carlo localization over one occupancy grid."""

    def __init__(self, config: Config, mode: str = FULL, grid: OccupancyGrid | None = None,
                 num_particles: int | None = None, global_localization: bool = False,
                 seed: int | None = None) -> None:
        if mode not in MODES or mode == GRAPH:
            raise BotlabError(f"unknown SLAM mode {mode!r} for the particle filter; use one of "
                              f"{', '.join(MODES[:-1])} (graph SLAM is GraphSlam)")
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
        self.odometry = OdometryHistory()
        self.poses = PoseHistory()
        self.pending: deque[LidarScan] = deque()
        self.dropped_scans = 0
        self.scans = 0
        self.map_version = 0
        self.grow = s.map_grow and mode != LOCALIZATION_ONLY
        # What mapping changed since the sensor model's table was last brought up to date:
        # the box of cells the scans reached (x0, y0, x1, y1) and how far the grid's old cells
        # moved as it grew.
        self._dirty: tuple[int, int, int, int] | None = None
        self._shift = (0, 0)
        self._field_version = -1
        self._sampler: tuple[int, FreeSpaceSampler] | None = None
        self._last_odometry: np.ndarray | None = None
        # Relocalization watch (full mode, and localization from a known start): the last
        # reported pose with the odometry then, and when the estimate last jumped.
        self._watch_jumps = mode == FULL or (mode == LOCALIZATION_ONLY and not global_localization)
        self._reported: tuple[tuple[float, float, float], np.ndarray] | None = None
        self._jump_utime: int | None = None
        self._lost_utime: int | None = None  # the last scan that was lost
        self._was_lost = False
        # Full mode: what the last scans mapped, taken back when SLAM finds itself lost (the
        # robot was carried off, or slipped, a moment before the fit collapsed).
        self.undo = MapUndo(s.lost_undo if mode == FULL else 0.0)
        self.undone_scans = 0
        self.jumps = 0
        self.filter: ParticleFilter | None = None
        self.monitor: ConvergenceMonitor | None = None
        # Global localization: the scans seen so far, the exhaustive search that checks the
        # filter's estimate against them, and whether the current estimate passed it.
        self.history = ScanHistory(s.search_voxel, s.min_laser_distance, s.max_laser_distance,
                                   s.search_window)
        self.search: PoseSearch | None = None
        self.verified = False
        self.search_version = -1
        self.checks = 0                          # searches run, and the last one's verdict
        self.last_verdict: Verdict | None = None
        self._checked_odometry: np.ndarray | None = None
        self._search_since: int | None = None   # tracking: when the fit collapsed and the search began
        self._search_utime: int | None = None   # ... and when it last ran
        self._search_after_jump = False          # ... and whether a jump of the estimate began it
        self._search_end_odometry: np.ndarray | None = None  # the odometry when the last one ended
        self._jumped_from: tuple[float, float, float] | None = None  # the estimate had it not jumped
        # Full mode on a fresh map: the first scan anchors the start (botlab.slam.start_anchor).
        self._anchoring = mode == FULL and grid is None and s.start_anchor_radius > 0
        self.anchor: StartAnchor | None = None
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
            self._random_injection = s.random_injection

    # ----- input ----------------------------------------------------------------------------

    def add_odometry(self, utime: int, pose) -> list[SlamResult]:
        self.odometry.add(utime, pose)
        return self.process_ready()

    def add_pose(self, utime: int, pose) -> list[SlamResult]:
        """A reference pose (mapping-only mode)."""
        self.poses.add(utime, pose)
        return self.process_ready()

    def add_scan(self, scan: LidarScan) -> list[SlamResult]:
        self.dropped_scans += queue_scan(self.pending, scan)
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
            self._map(world, scan.end_time)
            return SlamResult(scan.end_time, pose_tuple(self.poses.at(scan.end_time)), False, None, False, False)
        pf, monitor = self._require_filter(), self._require_monitor()
        t, p = self.odometry.arrays()
        odom_end = self.odometry.at(scan.end_time)
        body = moving_laser_scan(scan, t, p, self.lidar_offset, frame_pose=odom_end)
        updated = False
        if self._last_odometry is None:
            self._last_odometry = odom_end
        elif pf.action.moved(self._last_odometry, odom_end):
            motion = pf.action.motion(self._last_odometry, odom_end)
            if self.mode == FULL and self._search_since is None:
                # Augmented MCL's random particles only for a robot that stands: one driving
                # through a building it is still mapping fits its scans poorly at times, and
                # random particles at look-alike places would take over.
                pf.random_injection = self._random_injection and self._standing(scan.end_time, odom_end)
            rays = None
            if self.mode in (FULL, LOCALIZATION_ONLY):
                self._update_field()
                if pf.sensor.occupied_cells:
                    rays = pf.sensor.rays(body)
            fresh = pf.update(motion, rays)
            step = math.hypot(odom_end[0] - self._last_odometry[0], odom_end[1] - self._last_odometry[1])
            self._last_odometry = odom_end
            updated = True
            if monitor.update(fresh, step) and self.global_localization and pf.n > self.config.slam.num_particles:
                pf.resize(self.config.slam.num_particles)  # found: track with the usual count
        estimate = pf.estimate
        assert estimate is not None  # __init__ placed the particles
        since = between(self._last_odometry, odom_end)
        pose = compose(estimate.pose, since)
        jumped = self._relocalizing(scan.end_time, pose, odom_end)
        lost = pf.lost or jumped
        world = body.transformed(pose)
        seen_through = False
        if self._watch_jumps:
            seen_through = self._sees_through_walls(world)
            lost = self._held(self._recover(jumped, seen_through, body, pose, odom_end, scan.end_time),
                              scan.end_time)
        if self._anchoring and not lost and self._search_since is None:
            anchored = self._anchor(body, pose, odom_end)
            if anchored is not pose:
                pose, world = anchored, body.transformed(anchored)
            estimate = pf.estimate
        if self.mode == FULL and lost and not self._was_lost:
            self._take_back()
        self._was_lost = lost
        if self.mode == ACTION_ONLY or (self.mode == FULL and not (lost or seen_through)):
            self._map(world, scan.end_time)  # never map from a pose that cannot be trusted
        converged = monitor.converged
        if self.global_localization:
            self.history.add(body, odom_end)
            converged = converged and self._verify(pose, odom_end)
        return SlamResult(scan.end_time, pose, updated, estimate, lost, converged)

    def _anchor(self, body, pose, odom) -> tuple[float, float, float]:
        """The start anchor: made from the first scan; a later scan near the start that aligns
        with it moves the particles rigidly onto the alignment, whose pose it returns."""
        s = self.config.slam
        if self.anchor is not None and not self.anchor.near(pose):
            return pose  # far from the start: no end points to place
        ex, ey = body.endpoints()
        hit = (body.ranges >= s.min_laser_distance) & (body.ranges <= s.max_laser_distance)
        points = np.column_stack((ex[hit], ey[hit]))
        if self.anchor is None:
            if self.scans == 1:
                self.anchor = StartAnchor(pose, points, s.start_anchor_radius, s.start_anchor_min_score)
            return pose
        aligned = self.anchor.align(pose, points)
        if aligned is None:
            return pose
        self._require_filter().move(compose(aligned, inverse(pose)))
        self._reported = (aligned, odom)
        return aligned

    def _check(self, pose, odom, margin: float):
        """The exhaustive search's verdict on ``pose`` for the scan history, the robot at the
        odometry pose ``odom`` (:func:`~botlab.slam.global_localization.judge`); None while the
        history holds fewer than MIN_SEARCH_POINTS points (a blinded lidar: nothing to judge by)."""
        s = self.config.slam
        x, y = self.history.relative_to(odom)
        if x.size < MIN_SEARCH_POINTS:
            return None
        if self.search is None or self.search_version != self.map_version:
            self.search = PoseSearch(self.grid, self._require_filter().sensor, self.config.robot.radius * 0.8,
                                     s.search_stride, math.radians(s.search_heading_step),
                                     s.search_sigma, s.search_points, s.search_peaks)
            self.search_version = self.map_version
        verdict = judge(self.search.hypotheses(x, y), self.search.score(pose, x, y), margin)
        self.checks += 1
        self.last_verdict = verdict
        return verdict

    def _reseed(self, hypotheses, odom) -> None:
        reseed(self._require_filter(), hypotheses)
        self._last_odometry = odom

    def _verify(self, pose, odom) -> bool:
        """Global localization: whether the converged estimate ``pose`` is the one place in the
        map where the scan history fits; once it is, the particles gather round the search's
        refined pose. Checked again only after the robot moved ``slam.search_every`` m or turned
        1 rad since the last check; a failed check spreads the particles over every place that
        fits as well."""
        if self.verified:
            return True
        if self._checked_odometry is not None and not moved(self._checked_odometry, odom,
                                                            self.config.slam.search_every, 1.0):
            return False
        self._checked_odometry = odom
        verdict = self._check(pose, odom, self.config.slam.search_margin)
        if verdict is None:
            return False
        if verdict.unique:
            self.verified = True
            self._reseed((verdict.best,), odom)  # the search's refined pose is the finer one
        else:
            self._reseed(verdict.hypotheses, odom)
            self._require_monitor().reset()
        return self.verified

    def _sees_through_walls(self, world_scan) -> bool:
        """Whether at least ``slam.see_through`` of the scan's rays (map frame) pass through
        walls the map is sure of (SEE_THROUGH_ODDS, SEE_THROUGH_MARGIN): the map has seen
        those walls stop its rays, so the scan was not taken where it is placed. The
        likelihood field barely notices such a scan in a maze, where a ray ends near some
        wall from almost anywhere: a robot carried to a look-alike place kept its fit at
        0.83-0.96 of its long-term level (maze:9, seed 3) and mapped a second maze across the first."""
        share = self.config.slam.see_through
        keep = (world_scan.ranges >= self.mapping.min_range) & (world_scan.ranges <= self.mapping.max_range)
        box = self.mapping.footprint(world_scan)
        if share <= 0 or box is None or not keep.any():
            return False
        # the walls within the scan's reach only: the cost stays that of the scan, not the map
        g = self.grid
        x0, y0, x1, y1 = g.cell_window(*box)
        if x0 >= x1 or y0 >= y1:
            return False
        mpc = float(g.meters_per_cell)
        walls = WallGrid(g.cells[y0:y1, x0:x1] >= SEE_THROUGH_ODDS, float(g.origin_x) + x0 * mpc,
                         float(g.origin_y) + y0 * mpc, mpc)
        seen = rays_through_walls(walls, world_scan.x[keep], world_scan.y[keep], world_scan.theta[keep],
                                  world_scan.ranges[keep], SEE_THROUGH_MARGIN)
        return seen >= share * int(keep.sum())

    def _recover(self, jumped: bool, seen_through: bool, body, pose, odom, utime: int) -> bool:
        """Tracking (full mode, localization from a known start): when the filter's fit
        collapses, or (the robot standing) falls below ``slam.doubt_threshold`` of its
        long-term level, or the scan sees through the map's walls (both at most once a
        second), or its estimate jumps (augmented MCL's random
        particles took over), search the map for where the robot is, from the scans seen
        since. A place that fits ``slam.recover_margin`` better than every other, the tracked
        estimate included, takes the particles once the robot stands. Otherwise the track is kept while no place fits
        that much better than it (the robot was more likely not carried off): after a collapse
        the estimate, after a jump the pose the track would have had without it, or,
        ``slam.search_patience`` s on (a standing robot's view will not change), the estimate.
        Failing that, a driving robot keeps its track (its views since the collapse are of a
        place it is still mapping, and look-alike places fit them; it is lost while the fit
        stays collapsed, and searched for again at most once a second); a standing one stays lost, the particles spread over
        the places that fit, and the search repeats every second, until after
        ``slam.search_patience`` s the best place takes the particles; augmented MCL's random
        particles are held back meanwhile. A fit that sinks while the robot drives is the map
        not yet holding what it sees (a building being explored), not a kidnapping: no search.
        Returns whether SLAM is lost (``jumped``: the estimate jumped lately)."""
        pf = self._require_filter()
        standing = self._standing(utime, odom)
        if self._search_since is None:
            jumped_now = self._jump_utime == utime
            rested = self._search_utime is None or utime - self._search_utime >= 1e6
            doubt = rested and (seen_through or (pf.w_slow > 0
                                                 and pf.w_fast < self.config.slam.doubt_threshold * pf.w_slow))
            if not (doubt or ((pf.lost or jumped_now) and (standing or rested))):
                return jumped or pf.lost
            self._search_since, self._search_utime = utime, None
            self._search_after_jump = jumped_now
            if not self._standing_since_search(odom):
                self.history.clear()  # scans from before: another place, if the robot was carried
            pf.random_injection = False
        self.history.add(body, odom)
        if self._search_utime is not None and utime - self._search_utime < 1e6:
            return True
        self._search_utime = utime
        verdict = self._check(pose, odom, self.config.slam.recover_margin)
        if verdict is None:
            return True
        if self._search_after_jump:  # the track before the jump is the estimate to keep, if it fits
            mine = verdict.place_of(self._track_before_jump())
            if mine is None and utime - self._search_since >= self.config.slam.search_patience * 1e6:
                mine = verdict.place_of(verdict.estimate)  # no view will tell: the filter's choice
        else:
            mine = verdict.place_of(verdict.estimate)
        if mine is not None or (len(verdict.hypotheses) == 1 and standing):
            self._reseed((mine or verdict.best,), odom)
            self._end_search(odom)
            if mine is None:  # moved to another place: lost for slam.lost_hold, not a new jump
                self._reported, self._jump_utime = None, utime
                return True
            return jumped
        if not standing:
            # Another place fits the scans clearly better than the track: lost (nothing is
            # mapped, and a robot stops for it). A driving robot's views are of a place it is
            # still mapping, and look-alike places may fit them: keep the track (after a jump,
            # where it would have been without it) and search again a second on; only a
            # standing robot is moved to another place (a carried robot is set down).
            if self._search_after_jump:
                self._reseed((self._track_before_jump(),), odom)
            self._end_search(odom)
            return True
        if utime - self._search_since >= self.config.slam.search_patience * 1e6:
            # A standing robot's view will not tell the places apart: the best takes the
            # particles, SLAM lost for slam.lost_hold more; the views of the robot moving on
            # check it (a wrong one collapses the fit again, and the search has new scans).
            self._reseed((verdict.best,), odom)
            self._end_search(odom)
            self._reported, self._jump_utime = None, utime
            return True
        self._reseed(verdict.hypotheses, odom)
        return True

    def _held(self, lost: bool, utime: int) -> bool:
        """Lost, or lost within the last ``slam.lost_hold`` s: a fit that collapsed for a scan or
        two (a kidnapped robot whose new place partly fits where it thinks it is) is trusted, and
        scans mapped, only once it has held that long."""
        if lost:
            self._lost_utime = utime
        return lost or (self._lost_utime is not None
                        and utime - self._lost_utime < self.config.slam.lost_hold * 1e6)

    def _track_before_jump(self) -> Hypothesis:
        """Where the estimate would have been without its last jump (a search begun by a jump
        has one)."""
        assert self._jumped_from is not None, "no jump: a search begun by a jump has one"
        return Hypothesis(*self._jumped_from, 0.0)

    def _require_filter(self) -> ParticleFilter:
        """The particle filter, which every mode but mapping-only has."""
        if self.filter is None:
            raise RuntimeError(f"{self.mode} SLAM has no particle filter")
        return self.filter

    def _require_monitor(self) -> ConvergenceMonitor:
        if self.monitor is None:
            raise RuntimeError(f"{self.mode} SLAM has no particle filter")
        return self.monitor

    def _end_search(self, odom) -> None:
        self._search_since, self._search_end_odometry = None, odom
        self._require_filter().random_injection = self._random_injection

    def _standing(self, utime: int, odom) -> bool:
        """Whether the odometry moved less than STANDING_DISTANCE in the last second, and in
        full mode also turned less than STANDING_ANGLE (a robot that stops while SLAM is lost;
        on a log the robot drives on; with a known map, turning in place is standing too)."""
        before = self.odometry.at(utime - 1_000_000)
        if self.mode == FULL and abs(wrap_angle(odom[2] - before[2])) >= STANDING_ANGLE:
            return False
        return math.hypot(odom[0] - before[0], odom[1] - before[1]) < STANDING_DISTANCE

    def _standing_since_search(self, odom) -> bool:
        """Whether the robot has not moved since the last search ended (its scans still hold)."""
        return self._search_end_odometry is not None and not moved(self._search_end_odometry, odom,
                                                                   0.02, 0.05)

    def _relocalizing(self, utime: int, pose, odom) -> bool:
        """Whether the estimate jumped within the last ``slam.lost_hold`` s: moved more than
        ``slam.jump_distance`` (or turned more than ``slam.jump_angle``) beyond what odometry
        moved since the last scan, and beyond JUMP_SIGMAS standard deviations of the action
        model's noise for that motion (a correction the filter may make when scans are far
        apart, as in a keyframe log). Augmented MCL's random particles taking over after a
        kidnapping do that: until the new estimate has held, SLAM counts as lost."""
        if not self._watch_jumps:
            return False
        s = self.config.slam
        if self._reported is not None:
            last, last_odom = self._reported
            step = between(last_odom, odom)
            expected = compose(last, step)
            m = self._require_filter().action.motion(last_odom, odom)
            reach = JUMP_SIGMAS * (m.std_trans + abs(m.trans) * (m.std_rot1 + m.std_rot2))
            turn = JUMP_SIGMAS * (m.std_rot1 + m.std_rot2)
            if (math.hypot(pose[0] - expected[0], pose[1] - expected[1]) > s.jump_distance + reach
                    or abs(wrap_angle(pose[2] - expected[2])) > s.jump_angle + turn):
                self._jump_utime, self._jumped_from = utime, expected
                self.jumps += 1
        self._reported = (pose, odom)
        return self._jump_utime is not None and utime - self._jump_utime < s.lost_hold * 1e6

    def _update_field(self) -> None:
        """Bring the sensor model's table up to date with the map, where the map changed."""
        sensor = self._require_filter().sensor
        if self._field_version == self.map_version and sensor.field is not None:
            return
        if sensor.field is None or self._dirty is None:
            sensor.set_map(self.grid)
        else:
            sensor.update_map(self.grid, self._dirty, self._shift)
        self._dirty, self._shift = None, (0, 0)
        self._field_version = self.map_version

    def _take_back(self) -> None:
        """Undo the mapping of the last ``slam.lost_undo`` s of scans: they were placed from
        the pose that has just been found wrong (a kidnapped robot's first scans fit the old
        place well enough for the filter to hold on for a while, and drew walls across it)."""
        self.undone_scans += len(self.undo)
        box = self.undo.take_back(self.grid)
        if box is not None:
            self._touched(box)

    def _touched(self, cells: tuple[int, int, int, int]) -> None:
        """The map changed in ``cells`` (x0, y0, x1, y1): for the sensor model's update."""
        dirty = self._dirty
        self._dirty = cells if dirty is None else (min(dirty[0], cells[0]), min(dirty[1], cells[1]),
                                                   max(dirty[2], cells[2]), max(dirty[3], cells[3]))
        self.map_version += 1

    def _map(self, world_scan, utime: int) -> None:
        """Add a map-frame scan (its last ray at ``utime``) to the map, growing the grid first
        where the scan reaches past its edge; remember the cells it reached for the sensor
        model's update, and what they held for :meth:`_take_back`."""
        box = self.mapping.footprint(world_scan)
        if box is None:
            return
        grid = self.grid
        if self.grow:
            margin = self.filter.sensor.max_likelihood_distance if self.filter else 0.0
            shift = grid.grow_to_cover(box[0] - margin, box[1] - margin, box[2] + margin, box[3] + margin)
            if shift is not None:
                self._shift = (self._shift[0] + shift[0], self._shift[1] + shift[1])
                self.undo.moved(shift)
                if self._dirty is not None:
                    d = self._dirty
                    self._dirty = (d[0] + shift[0], d[1] + shift[1], d[2] + shift[0], d[3] + shift[1])
        cells = grid.cell_window(*box, pad=1)
        self.undo.before(grid, utime, cells)
        self.mapping.update(grid, world_scan)
        self._touched(cells)

    def _random_poses(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Augmented MCL's random particles, over the map's free space (as it was at most
        SAMPLER_REFRESH_SCANS mapped scans ago: listing the free cells costs the whole map)."""
        if self._sampler is None or self.map_version - self._sampler[0] >= SAMPLER_REFRESH_SCANS:
            self._sampler = (self.map_version, FreeSpaceSampler(self.grid))
        return self._sampler[1].sample(k, rng)
