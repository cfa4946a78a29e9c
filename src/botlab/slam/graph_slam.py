"""Graph SLAM (``slam.mode = "graph"``), free of LCM and clocks: in the spirit of Cartographer
(Hess et al., ICRA 2016) and Karto.

Per scan (the rays placed by odometry interpolated at their own times, in the robot's frame at
the scan's end):

1. the odometry since the last node predicts the pose; a scan taken less than
   ``node_distance`` m or ``node_angle`` degrees of odometry from the last node only reports
   that node moved on by the odometry;
2. otherwise the scan is matched against the older of the two active submaps (correlative
   branch-and-bound search over ``local_window`` m and ``local_angle`` degrees, then Gauss-Newton;
   :mod:`botlab.slam.scan_matcher`) and becomes a node of the pose graph, tied to the previous
   one by the matched motion;
3. it is added to the active submaps (:mod:`botlab.slam.submaps`): a new submap starts every
   ``submap_scans / 2`` nodes and one is finished after ``submap_scans``, so consecutive
   submaps overlap by half;
4. loop closure: finished submaps with a node within ``loop_distance`` m of the node's estimate
   are searched over ``loop_window`` m and ``loop_angle`` degrees (over the local window when
   the submap closed a loop with one of the last ``loop_recent`` nodes: the optimized graph
   already places it to centimetres); a match is verified before it
   enters the graph: its score at least ``loop_min_score``, and no pose farther than
   ``loop_exclusion`` m from it scoring within ``loop_ambiguity`` of it (a look-alike corridor
   fits equally well along itself), and the optimized graph agreeing with it
   (:mod:`botlab.slam.pose_graph`).

Poses live in two frames: the front end's local frame (the submaps' frames are local) and the
map frame of the optimized graph. A node's map pose is its optimized pose; the current pose is
the last node's map pose moved on by the odometry since. After a loop closes the map is
rebuilt from the optimized poses (the lab's log-odds mapping over every node's scan).
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from dataclasses import dataclass

import numpy as np

from botlab.config import Config
from botlab.slam.mapping import Mapping
from botlab.geometry import between, compose, inverse, pose_tuple, transform_points, umeyama_2d, wrap_angle
from botlab.maps.grid import OccupancyGrid
from botlab.slam.moving_laser_scan import MovingLaserScan, OdometryHistory, moving_laser_scan
from botlab.messages import LidarScan
from botlab.slam.pose_graph import LoopClosure, PoseGraph, Sigmas
from botlab.slam.scan_matcher import Match, Pyramid, Window, refine, score
from botlab.slam.slam import GRAPH, SlamResult, queue_scan
from botlab.slam.submaps import Field, Submap, likelihood_field, spread, thin

PYRAMID_CACHE = 12  # finished submaps whose search levels are kept
ALIGN_TILE = 100.0  # m, the final alignment's tiles of nodes (a field spans one and its scans' reach)
ALIGN_ITERATIONS = 5  # Gauss-Newton steps per node and round (the next round goes on from there)


@dataclass
class GraphNode:
    """A scan in the graph: its time (us), front-end pose, rays in the robot frame at its end,
    and its points for matching ((n, 2), m, robot frame)."""

    utime: int
    local: tuple[float, float, float]
    rays: MovingLaserScan
    points: np.ndarray


class GraphSlam:
    """See the module docstring. The interface is :class:`~botlab.slam.slam.Slam`'s (scans and
    odometry in, a :class:`SlamResult` per scan out, ``grid`` the map)."""

    mode = GRAPH
    filter = None

    def __init__(self, config: Config) -> None:
        s, g = config.slam, config.graph_slam
        self.config, self.g = config, g
        self.lidar_offset = config.robot.lidar_offset_x
        self.start = (s.start_x, s.start_y, s.start_theta)
        self.mapping = Mapping(s.hit_odds, s.miss_odds, s.min_laser_distance, g.max_range,
                               s.hit_gap, s.outlier_tolerance, s.wall_odds)
        self.odometry = OdometryHistory()
        self.pending: deque[LidarScan] = deque()
        self.dropped_scans = 0
        self.scans = 0
        self.map_version = 0
        self.nodes: list[GraphNode] = []
        self.submaps: list[Submap] = []
        self.active: list[Submap] = []
        self.graph = PoseGraph(Sigmas(g.odometry_sigma_xy, math.radians(g.odometry_sigma_theta)),
                               Sigmas(g.loop_sigma_xy, math.radians(g.loop_sigma_theta)), g.huber,
                               (g.max_residual_xy, math.radians(g.max_residual_theta)))
        self.local_window = Window(g.local_window, math.radians(g.local_angle), g.local_min_score)
        self.loop_window = Window(g.loop_window, math.radians(g.loop_angle), g.loop_min_score)
        self._local_depth = Pyramid.depth_for(g.local_window, g.resolution)
        self._loop_depth = Pyramid.depth_for(g.loop_window, g.resolution)
        self._pyramids: OrderedDict[int, tuple[Pyramid, Field]] = OrderedDict()
        self._last_odometry: np.ndarray | None = None
        self._correction = (0.0, 0.0, 0.0)  # map frame <- local frame
        self._grid: OccupancyGrid | None = None
        self._mapped = 0          # nodes integrated into _grid
        self._grid_poses: np.ndarray | None = None
        self.loop_searches = 0
        self.loops_ambiguous = 0  # matches left out as look-alikes
        self.alignment_rounds = 0  # the offline end's alignments with the whole map
        self._poses = np.empty((1024, 3))   # every node's map pose, refreshed when a loop closes
        self._node_submaps: list[list[int]] = []
        self._closed_with: dict[int, int] = {}  # submap -> the last node that closed a loop with it
        self._reports: list[tuple[int, int, tuple]] = []  # per scan: time, node, odometry since it

    # ----- input (as Slam) ------------------------------------------------------------------

    def add_odometry(self, utime: int, pose) -> list[SlamResult]:
        self.odometry.add(utime, pose)
        return self.process_ready()

    def add_scan(self, scan: LidarScan) -> list[SlamResult]:
        self.dropped_scans += queue_scan(self.pending, scan)
        return self.process_ready()

    def process_ready(self) -> list[SlamResult]:
        out = []
        while self.pending and self.odometry.covers(self.pending[0].end_time):
            out.append(self.process(self.pending.popleft()))
        return out

    # ----- one scan -------------------------------------------------------------------------

    def process(self, scan: LidarScan) -> SlamResult:
        g = self.g
        self.scans += 1
        t, p = self.odometry.arrays()
        odom = self.odometry.at(scan.end_time)
        if self.nodes and not self._moved(odom):
            since = between(self._last_odometry, odom)
            self._reports.append((scan.end_time, len(self.nodes) - 1, since))
            pose = compose(self.pose_of(len(self.nodes) - 1), since)
            return SlamResult(scan.end_time, pose, False, None, False, True)
        rays = moving_laser_scan(scan, t, p, self.lidar_offset, frame_pose=odom)
        ex, ey = rays.endpoints()
        hit = (rays.ranges >= self.mapping.min_range) & (rays.ranges <= g.max_range)
        points = np.column_stack((ex[hit], ey[hit]))
        match_points = spread(thin(points, g.match_voxel), g.match_points)
        if not self.nodes:
            local = pose_tuple(self.start)
        else:
            predicted = compose(self.nodes[-1].local, between(self._last_odometry, odom))
            turn = abs(between(self._last_odometry, odom)[2])
            local = self._match_local(predicted, match_points, turn)
        self._last_odometry = odom
        i = len(self.nodes)
        self._reports.append((scan.end_time, i, (0.0, 0.0, 0.0)))
        self.nodes.append(GraphNode(scan.end_time, local, _compact(rays), match_points))
        if i == 0:
            self.graph.add_node(local)
        else:
            self.graph.add_node(compose(self._correction, local), between(self.nodes[i - 1].local, local))
        if i == len(self._poses):
            self._poses = np.concatenate((self._poses, np.empty_like(self._poses)))
        self._poses[i] = self.graph.pose(i)
        self._insert(i, points)
        self.map_version += 1   # the node's scan goes into the map (grid), a closed loop rebuilds it
        if i % g.loop_every == 0:
            self._close_loops(i)
        pose = pose_tuple(self._poses[i])
        self._correction = compose(pose, inverse(local))
        return SlamResult(scan.end_time, pose, True, None, False, True)

    def _moved(self, odom) -> bool:
        d = between(self._last_odometry, odom)
        return math.hypot(d[0], d[1]) >= self.g.node_distance or abs(d[2]) >= math.radians(self.g.node_angle)

    def pose_of(self, i: int) -> tuple[float, float, float]:
        """Node ``i``'s pose in the map frame (as last optimized)."""
        return pose_tuple(self._poses[i])

    def _match_local(self, predicted, points: np.ndarray, turn: float) -> tuple[float, float, float]:
        """The front-end pose of a scan predicted at ``predicted`` (local frame) after the
        odometry turned ``turn`` rad: matched against the older active submap over headings
        within ``local_angle`` degrees plus ``local_turn_share`` of the turn (odometry's heading
        error grows with turning), then refined on the submap's field at ``refine_resolution``
        and ``refine_sigma``; refined from the prediction too, held to it by
        the ``odometry_*_weight`` s, and that one kept when it scores within ``odometry_margin``
        of the first; the prediction when nothing matches."""
        submap = self.active[0]
        if len(points) < 10:
            return predicted
        field = submap.field()
        guess = between(submap.anchor_pose, predicted)
        pyramid = Pyramid(field, self._local_depth)
        w = self.local_window
        m = pyramid.search(points, guess, w._replace(angular=w.angular + self.g.local_turn_share * turn))
        start = m.pose if m is not None else guess
        g = self.g
        fine = submap.field(g.refine_resolution, g.refine_sigma)
        r = refine(fine, points, start, g.translation_weight, g.rotation_weight)
        if g.odometry_translation_weight > 0 or g.odometry_rotation_weight > 0:
            o = refine(fine, points, guess, g.odometry_translation_weight, g.odometry_rotation_weight)
            if o.score >= r.score - g.odometry_margin:
                r = o  # the odometry's prediction fits about as well: keep to it
        if r.score < g.local_min_score:
            return predicted
        return compose(submap.anchor_pose, r.pose)

    def _insert(self, i: int, points: np.ndarray) -> None:
        """Node ``i``'s points into the active submaps; start and finish submaps."""
        g = self.g
        local = self.nodes[i].local
        half = max(1, g.submap_scans // 2)
        if not self.active or len(self.active[-1]) >= half:
            sm = Submap(len(self.submaps), i, local, g.resolution, g.sigma, g.submap_voxel)
            self.submaps.append(sm)
            self.active.append(sm)
        self._node_submaps.append([sm.index for sm in self.active])
        for sm in self.active:
            sm.add(i, transform_points(between(sm.anchor_pose, local), points))
        if len(self.active[0]) >= g.submap_scans:
            self.active.pop(0).finish()

    # ----- loop closure ---------------------------------------------------------------------

    def _pyramid(self, sm: Submap) -> tuple[Pyramid, Field]:
        """A finished submap's search levels and its refinement field (the last few kept)."""
        p = self._pyramids.get(sm.index)
        if p is None:
            p = (Pyramid(sm.field(), self._loop_depth), sm.field(self.g.refine_resolution, self.g.refine_sigma))
            sm.finish()  # the pyramid keeps the fields
            self._pyramids[sm.index] = p
            while len(self._pyramids) > PYRAMID_CACHE:
                self._pyramids.popitem(last=False)
        else:
            self._pyramids.move_to_end(sm.index)
        return p

    def _candidates(self, i: int) -> list[Submap]:
        """Finished submaps, not holding node ``i``'s recent past, with a node within
        ``loop_distance`` of node ``i``'s estimate; nearest first."""
        g = self.g
        last = i - g.loop_min_gap
        if last <= 0:
            return []
        here = self._poses[i, :2]
        d = np.hypot(*(self._poses[:last, :2] - here).T)
        near = np.flatnonzero(d <= g.loop_distance)
        best: dict[int, float] = {}
        for j in near[np.argsort(d[near])]:
            for k in self._node_submaps[j]:
                sm = self.submaps[k]
                if sm.finished and sm.nodes[-1] <= last and k not in best:
                    best[k] = d[j]
            if len(best) >= g.loop_candidates:
                break
        return [self.submaps[k] for k in best]

    def _close_loops(self, i: int) -> bool:
        """Search for, verify and add loop closures of node ``i``; whether any was added."""
        g = self.g
        node = self.nodes[i]
        if len(node.points) < 10:
            return False
        found: list[tuple[int, LoopClosure]] = []
        points = spread(node.points, g.loop_points)
        for sm in self._candidates(i):
            pyramid, fine = self._pyramid(sm)
            guess = between(self._poses[sm.anchor], self._poses[i])
            self.loop_searches += 1
            tied = i - self._closed_with.get(sm.index, -g.loop_recent - 1) <= g.loop_recent
            window = self.local_window._replace(min_score=g.loop_min_score) if tied else self.loop_window
            r, why = match_loop(pyramid, points, guess, window, g, fine)
            if why == LOOK_ALIKE:
                self.loops_ambiguous += 1
            if r is not None:
                found.append((sm.index, LoopClosure(sm.anchor, i, r.pose, r.score)))
        kept = [self.graph.add_loop(loop) for _, loop in found]  # one by one: each checked against the graph the others made
        for (k, _), ok in zip(found, kept):
            if ok:
                self._closed_with[k] = i
        closed = any(kept)
        if closed:
            self._poses[:i + 1] = self.graph.poses()
        return closed

    def trajectory(self) -> tuple[np.ndarray, np.ndarray]:
        """Every processed scan's time (us) and pose (n, 3) from the graph as optimized now (the
        poses reported online were the estimates of their moment)."""
        t = np.array([r[0] for r in self._reports], np.int64)
        poses = np.array([compose(self._poses[r[1]], r[2]) for r in self._reports]).reshape(-1, 3)
        return t, poses

    def stats(self) -> dict:
        """Counts for a summary: nodes, submaps, loop-closure searches, loops kept and taken out."""
        return {"nodes": len(self.nodes), "submaps": len(self.submaps), "loop_searches": self.loop_searches,
                "loops_ambiguous": self.loops_ambiguous,
                "loops_accepted": len(self.graph.loops), "loops_rejected_by_graph": len(self.graph.rejected),
                "alignment_rounds": self.alignment_rounds}

    # ----- the map --------------------------------------------------------------------------

    @property
    def grid(self) -> OccupancyGrid:
        """The map from every node's optimized pose; rebuilt after a loop closed, else grown."""
        poses = self._poses[:len(self.nodes)]
        if self._grid is None or self._mapped > len(poses) or self._needs_rebuild(poses):
            self._grid, self._mapped = self._empty_grid(poses), 0
        for k in range(self._mapped, len(self.nodes)):
            self.mapping.update(self._grid, self.nodes[k].rays.transformed(poses[k]))
        self._mapped = len(self.nodes)
        self._grid_poses = poses.copy()
        return self._grid

    def _needs_rebuild(self, poses: np.ndarray) -> bool:
        old = self._grid_poses
        if old is None or len(old) == 0:
            return True
        moved = np.abs(poses[:len(old)] - old).max() > 0.5 * self.config.slam.meters_per_cell
        if moved:
            return True
        lo, hi = self._extent(poses[len(old):])
        g = self._grid
        assert g is not None  # map() built it before asking
        return (lo[0] < g.origin_x or lo[1] < g.origin_y
                or hi[0] > g.origin_x + g.width * g.meters_per_cell
                or hi[1] > g.origin_y + g.height * g.meters_per_cell)

    def _extent(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Corners (m) of the box holding the hits of the nodes at ``poses`` (the last ones)."""
        lo, hi = np.full(2, np.inf), np.full(2, -np.inf)
        first = len(self.nodes) - len(poses)
        for k, p in enumerate(poses):
            pts = self.nodes[first + k].points
            if len(pts):
                xy = transform_points(p, pts)
                lo, hi = np.minimum(lo, xy.min(axis=0)), np.maximum(hi, xy.max(axis=0))
            lo, hi = np.minimum(lo, p[:2]), np.maximum(hi, p[:2])
        return lo, hi

    def _empty_grid(self, poses: np.ndarray) -> OccupancyGrid:
        """An unknown grid over the configured map and every hit so far, plus a margin."""
        s = self.config.slam
        mpc = s.meters_per_cell
        lo = np.array([s.map_origin_x, s.map_origin_y])
        hi = lo + np.array([s.map_width, s.map_height]) * mpc
        if len(poses):
            a, b = self._extent(poses)
            lo, hi = np.minimum(lo, a - 1.0), np.maximum(hi, b + 1.0)
        origin = np.array([s.map_origin_x, s.map_origin_y])
        lo = origin + np.floor((lo - origin) / mpc) * mpc  # cells stay on the configured map's
        w, h = (int(math.ceil(v)) for v in (hi - lo) / mpc)
        return OccupancyGrid.empty(w, h, mpc, float(lo[0]), float(lo[1]))

    def finish(self) -> None:
        """An offline run's end: a batch optimization of the whole graph, then up to
        ``final_rounds`` alignments of every node with the whole map (:meth:`_aligned_to_map`),
        each followed by a batch optimization that holds the nodes to their aligned poses
        (priors of ``final_sigma_*``) beside the graph's constraints, until the nodes move by
        ``final_tolerance`` m RMS or less; the map rebuilt. The alignment corrects the map's shape,
        not where it lies: its common rigid motion is taken out (:func:`_kept_in_place`)."""
        n, g = len(self.nodes), self.g
        if n == 0:
            return
        if self.graph.loops:
            self._poses[:n] = self.graph.polish()
        prior = Sigmas(g.final_sigma_xy, math.radians(g.final_sigma_theta))
        for k in range(g.final_rounds):
            self.alignment_rounds = k + 1
            before = self._poses[:n].copy()
            self._poses[:n] = self.graph.polish((_kept_in_place(self._aligned_to_map(before), before), prior))
            moved = np.hypot(*(self._poses[:n, :2] - before[:, :2]).T)
            if math.sqrt(np.mean(moved ** 2)) <= g.final_tolerance:
                break
        self.map_version += 1

    def _aligned_to_map(self, poses: np.ndarray) -> np.ndarray:
        """Each node's pose (of ``poses``, (n, 3)) refined by Gauss-Newton (:func:`refine`, held to
        it by ``final_weight`` per m and per rad) on the likelihood field of every node's points
        placed by ``poses``: the whole map in place of the submap it was matched on, the scans
        seen later and on revisits included. Nodes are taken in tiles of ``ALIGN_TILE`` m, each
        with the field over its scans' reach, so a field's memory does not grow with the map
        (about 40 MB at most at 5 cm)."""
        g = self.g
        resolution, sigma = g.refine_resolution or g.resolution, g.refine_sigma or g.sigma
        counts = np.array([len(node.points) for node in self.nodes])
        owner = np.repeat(np.arange(len(poses)), counts)
        body = np.concatenate([node.points for node in self.nodes])
        c, s = np.cos(poses[owner, 2]), np.sin(poses[owner, 2])
        world = np.column_stack((poses[owner, 0] + c * body[:, 0] - s * body[:, 1],
                                 poses[owner, 1] + s * body[:, 0] + c * body[:, 1]))
        every = thin(world, g.submap_voxel)
        tiles = np.floor((poses[:, :2] - poses[:, :2].min(axis=0)) / ALIGN_TILE).astype(np.int64)
        out = poses.copy()
        for key in np.unique(tiles, axis=0):
            members = np.flatnonzero((tiles == key).all(axis=1) & (counts >= 10))
            if not len(members):
                continue
            reach = world[np.isin(owner, members)]
            lo, hi = reach.min(axis=0) - 3 * sigma, reach.max(axis=0) + 3 * sigma
            field = likelihood_field(every[((every >= lo) & (every <= hi)).all(axis=1)], resolution, sigma)
            for k in members:
                out[k] = refine(field, self.nodes[k].points, poses[k], g.final_weight, g.final_weight,
                                ALIGN_ITERATIONS).pose
        return out


LOOK_ALIKE = "look-alike"


def match_loop(pyramid: Pyramid, points: np.ndarray, guess, window: Window, g,
               fine: Field | None = None) -> tuple[Match | None, str]:
    """A loop-closure match of ``points`` ((n, 2), robot frame) in the submap of ``pyramid``
    around ``guess`` (submap frame), refined (on ``fine``, the submap's finer field, if given),
    verified: scoring at least ``g.loop_min_score`` on the search's field, and no pose farther
    than ``g.loop_exclusion`` m from it scoring ``g.loop_ambiguity`` of it (else a look-alike).
    Returns the match and "", or None and why."""
    m = pyramid.search(points, guess, window)
    if m is None:
        return None, "no match"
    r = refine(pyramid.field if fine is None else fine, points, m.pose, g.translation_weight, g.rotation_weight)
    if fine is not None:
        r = Match(r.pose, score(pyramid.field, points, r.pose))
    if r.score < g.loop_min_score:
        return None, "low score"
    rival = pyramid.search(points, guess, window._replace(min_score=g.loop_ambiguity * r.score),
                           exclude=r.pose, exclude_radius=g.loop_exclusion)
    if rival is not None:
        return None, LOOK_ALIKE  # another place fits nearly as well
    return r, ""


def _kept_in_place(poses: np.ndarray, before: np.ndarray) -> np.ndarray:
    """``poses`` ((n, 3)) moved by the rigid motion that best carries them back onto ``before``
    (least squares over the positions, :func:`~botlab.geometry.umeyama_2d`): aligning every node
    with a map made of them all leaves where the whole lies free, and it would wander."""
    r, t = umeyama_2d(poses[:, :2], before[:, :2])
    return np.column_stack((poses[:, :2] @ r.T + t, wrap_angle(poses[:, 2] + math.atan2(r[1, 0], r[0, 0]))))


def _compact(rays: MovingLaserScan) -> MovingLaserScan:
    """The rays kept for mapping, in float32 (about 0.5 mm at 50 m)."""
    f = np.float32
    return MovingLaserScan(rays.x.astype(f), rays.y.astype(f), rays.theta.astype(f), rays.ranges.astype(f), rays.times)

