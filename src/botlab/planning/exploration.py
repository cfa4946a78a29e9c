"""Frontier exploration that returns home: the lab's ``Exploration`` state machine, as a core.

States (``exploration_status_t``): initializing -> exploring map -> returning home ->
completed exploration, or failed exploration. Each :meth:`Exploration.update` is handed the
latest SLAM map and pose and answers what to do:

- **exploring**: the frontiers (:mod:`botlab.planning.frontiers`) are scored by the cost of the
  planned path to a passable cell near each (one Dijkstra cost-to-go field from the robot, not the
  straight-line distance); the cheapest not on the blacklist becomes the target. The target is kept
  until it is reached, its frontier disappears, or the map blocks its path (then re-planned). A
  target that cannot be planned to, or toward which the robot makes no progress, or whose frontier
  is still there once the robot stands on it, goes on the blacklist instead of failing the mission.
  When no reachable frontier is left, the robot goes home.
- **returning home**: plan to the start pose; completed once the robot has come to rest within
  ``home_arrival_distance`` of it by the SLAM pose (a rest farther away re-plans the last
  stretch), leaving the rest of ``home_tolerance`` to SLAM's own error.
- while SLAM says it is **lost**, the robot is stopped and the mission pauses; it resumes when
  SLAM is found again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np
from scipy import ndimage

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.geometry import wrap_angle
from botlab.planning.astar import Planner, path_message
from botlab.planning.frontiers import find_frontiers
from botlab.maps.grid import OccupancyGrid


class State(IntEnum):
    INITIALIZING = msgs.exploration_status_t.STATE_INITIALIZING
    EXPLORING_MAP = msgs.exploration_status_t.STATE_EXPLORING_MAP
    RETURNING_HOME = msgs.exploration_status_t.STATE_RETURNING_HOME
    COMPLETED_EXPLORATION = msgs.exploration_status_t.STATE_COMPLETED_EXPLORATION
    FAILED_EXPLORATION = msgs.exploration_status_t.STATE_FAILED_EXPLORATION


class Status(IntEnum):
    IN_PROGRESS = msgs.exploration_status_t.STATUS_IN_PROGRESS
    COMPLETE = msgs.exploration_status_t.STATUS_COMPLETE
    FAILED = msgs.exploration_status_t.STATUS_FAILED


@dataclass
class Decision:
    """What one update decided: a path to send (None: keep the current one), the state."""

    state: State
    status: Status
    path: msgs.robot_path_t | None = None
    reason: str = ""


@dataclass
class Target:
    x: float
    y: float
    cost: float
    frontier: np.ndarray = field(repr=False)  # (n, 2) world points of its frontier
    since_utime: int = 0
    best_distance: float = math.inf
    progress_utime: int = 0
    reached_map: object = None  # the map version when the robot got there


def stop_path(pose: tuple[float, float, float], utime: int) -> msgs.robot_path_t:
    """A one-pose path: the motion controller stops where it is."""
    return path_message(np.array([pose], dtype=float), utime)


class Exploration:
    """The exploration state machine (no LCM, no clock: times come in as ``utime``)."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.cfg = config.exploration
        # Resting closer than the motion controller's waypoint tolerance cannot be asked for.
        self.arrival = max(self.cfg.home_arrival_distance, config.motion_controller.goal_tolerance)
        self.planner = Planner.from_config(config, robot_radius=config.exploration.planning_clearance)
        self.reset()

    def reset(self) -> None:
        self.state = State.INITIALIZING
        self.home: tuple[float, float, float] | None = None
        self.target: Target | None = None
        self.path: msgs.robot_path_t | None = None
        self.blacklist: list[tuple[float, float]] = []
        self.bans: list[tuple[float, float, str]] = []
        self.paused = False
        self.reason = ""
        self._home_attempts = 0
        self._last_plan_utime = -(10**18)
        self._map_version: object = None
        self._rest_pose: tuple[float, float, float] | None = None
        self._rest_utime = 0

    # ----- helpers -----------------------------------------------------------------------

    def _send(self, path: msgs.robot_path_t, utime: int) -> msgs.robot_path_t:
        self.path = path
        self._last_plan_utime = utime
        return path

    def status(self) -> Status:
        if self.state == State.COMPLETED_EXPLORATION:
            return Status.COMPLETE
        if self.state == State.FAILED_EXPLORATION:
            return Status.FAILED
        return Status.IN_PROGRESS

    def _decision(self, path: msgs.robot_path_t | None = None, reason: str = "") -> Decision:
        if reason:
            self.reason = reason
        return Decision(self.state, self.status(), path, reason)

    def _allowed(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Which world points lie farther than ``blacklist_radius`` from every banned target."""
        ok = np.ones(xs.shape, bool)
        r2 = self.cfg.blacklist_radius ** 2
        for bx, by in self.blacklist:
            ok &= (xs - bx) ** 2 + (ys - by) ** 2 > r2
        return ok

    def _ban(self, target: Target, why: str) -> None:
        """Ban the target's spot; the rest of its frontier stays eligible."""
        self.blacklist.append((target.x, target.y))
        self.bans.append((round(target.x, 3), round(target.y, 3), why))

    def planning_start(self, pose) -> tuple[float, float, float] | None:
        """Where to plan from (:meth:`Planner.escape_start` within ``start_escape_radius``)."""
        return self.planner.escape_start(pose, self.cfg.start_escape_radius)

    @staticmethod
    def _from_pose(path: msgs.robot_path_t, pose) -> msgs.robot_path_t:
        """``path`` with the robot's own pose first, when it was planned from an escape cell."""
        first = path.path[0]
        if math.hypot(first.x - pose[0], first.y - pose[1]) < 1e-6:
            return path
        p = msgs.pose_xyt_t()
        p.utime, p.x, p.y = path.utime, pose[0], pose[1]
        p.theta = math.atan2(first.y - pose[1], first.x - pose[0])
        path.path = [p] + list(path.path)
        path.path_length = len(path.path)
        return path

    def _at_rest(self, pose, utime: int) -> bool:
        """Whether the robot has moved less than 5 mm and 0.02 rad for ``settle_time`` seconds
        since the path was sent."""
        last = self._rest_pose
        if last is None or math.hypot(pose[0] - last[0], pose[1] - last[1]) > 0.005 \
                or abs(wrap_angle(pose[2] - last[2])) > 0.02:
            self._rest_pose, self._rest_utime = pose, utime
            return False
        return utime - max(self._rest_utime, self._last_plan_utime) >= self.cfg.settle_time * 1e6

    # ----- frontier choice ---------------------------------------------------------------

    def choose_target(self, grid: OccupancyGrid, pose) -> tuple[Target | None, msgs.robot_path_t | None, int]:
        """The cheapest-to-reach frontier target and its path; also how many frontiers exist."""
        frontiers = find_frontiers(grid, self.cfg.min_frontier_length)
        if not frontiers:
            return None, None, 0
        start = self.planning_start(pose)
        if start is None:
            return None, None, len(frontiers)
        field_ = self.planner.cost_to_go(start)
        reachable = field_.reachable()
        if not reachable.any():
            return None, None, len(frontiers)
        mpc = grid.meters_per_cell
        labels = np.zeros(grid.cells.shape, np.int32)
        for i, f in enumerate(frontiers, start=1):
            labels[f.cells[:, 1], f.cells[:, 0]] = i
        # For every cell: the distance to, and the label of, the nearest frontier cell.
        dist, (iy, ix) = ndimage.distance_transform_edt(labels == 0, return_indices=True)
        nearest = labels[iy, ix]
        near = reachable & (dist * mpc <= self.cfg.target_search_radius)
        ys, xs = np.nonzero(near)
        wx, wy = grid.cell_to_world(xs, ys)
        allowed = self._allowed(wx, wy)
        xs, ys, wx, wy = xs[allowed], ys[allowed], wx[allowed], wy[allowed]
        owner = nearest[ys, xs]
        cost = field_.cost[ys, xs]
        best: tuple[float, Target] | None = None
        for i, f in enumerate(frontiers, start=1):
            mine = owner == i
            if not mine.any():
                continue
            # Aim at the passable cell nearest the frontier's middle: from there the robot looks
            # into the unknown, not along the frontier past the corner that hides it.
            fx, fy = grid.cell_to_world(f.cells[:, 0], f.cells[:, 1])
            k = int(np.argmin((fx - f.centroid[0]) ** 2 + (fy - f.centroid[1]) ** 2))
            j = int(np.argmin(np.hypot(wx[mine] - fx[k], wy[mine] - fy[k])))
            if best is None or cost[mine][j] < best[0]:
                best = (float(cost[mine][j]), Target(float(wx[mine][j]), float(wy[mine][j]),
                                                     float(cost[mine][j]), np.column_stack((fx, fy))))
        if best is None:
            return None, None, len(frontiers)
        target = best[1]
        plan = self.planner.path_from_field(field_, start, (target.x, target.y, 0.0))
        return target, (self._from_pose(plan.path, pose) if plan.found else None), len(frontiers)

    def _plan(self, pose, goal, utime: int):
        """A* from the robot's pose (or its escape cell) to ``goal``."""
        return self.planner.plan_escaping(pose, goal, self.cfg.start_escape_radius, utime)

    def _frontier_still_there(self, grid: OccupancyGrid, target: Target) -> bool:
        """Whether cells of the target's frontier are still frontier cells (free beside unknown)."""
        cx, cy = grid.world_to_cell(target.frontier[:, 0], target.frontier[:, 1])
        inside = grid.in_grid(cx, cy)
        cx, cy = cx[inside], cy[inside]
        if len(cx) == 0:
            return False
        unknown = grid.cells == 0
        touches = ndimage.binary_dilation(unknown, structure=np.ones((3, 3), bool))
        still = (grid.cells[cy, cx] < 0) & touches[cy, cx]
        return bool(still.mean() > 0.5)

    # ----- the state machine -------------------------------------------------------------

    def update(self, utime: int, grid: OccupancyGrid | None, pose, lost: bool = False,
               map_version: object = None) -> Decision:
        """One step of the state machine at time ``utime`` (us) with the latest map and pose."""
        if self.state in (State.COMPLETED_EXPLORATION, State.FAILED_EXPLORATION):
            return self._decision()
        if grid is None or pose is None:
            return self._decision(reason="waiting for the SLAM map and pose")
        pose = tuple(float(v) for v in pose)
        if lost:
            if not self.paused:
                self.paused = True
                return self._decision(self._send(stop_path(pose, utime), utime), "SLAM is lost: stopped")
            return self._decision()
        resumed = self.paused
        self.paused = False
        if resumed:
            # The robot was stopped while lost: whatever it was following is gone; plan afresh.
            self.target, self.path = None, None
        new_map = map_version is None or map_version != self._map_version
        if new_map:
            self.planner.set_map(grid, map_version)
            self._map_version = map_version
        if self.state == State.INITIALIZING:
            self.home = pose
            self.state = State.EXPLORING_MAP
        if self.state == State.EXPLORING_MAP:
            return self._explore(utime, grid, pose, new_map or resumed)
        return self._return_home(utime, grid, pose, new_map or resumed)

    def _explore(self, utime: int, grid: OccupancyGrid, pose, changed: bool) -> Decision:
        t = self.target
        if t is not None:
            d = math.hypot(pose[0] - t.x, pose[1] - t.y)
            if d < t.best_distance - self.cfg.progress_distance:
                t.best_distance, t.progress_utime = d, utime
            if d <= self.cfg.goal_reached_distance and t.reached_map is None:
                t.reached_map = self._map_version       # judge it on a map made after arriving
            if changed and not self._frontier_still_there(grid, t):
                self.target = None                      # seen: that frontier is explored
            elif t.reached_map is not None and self._map_version != t.reached_map:
                self._ban(t, "reached, frontier still there")
                self.target = None
            elif t.reached_map is not None:
                return self._decision()
            elif utime - t.progress_utime > self.cfg.stuck_timeout * 1e6:
                self._ban(t, "no progress")
                self.target = None
            elif changed and self.path is not None and self.planner.path_blocked(self.path):
                plan = self._plan(pose, (t.x, t.y, 0.0), utime)
                if plan.found:
                    return self._decision(self._send(plan.path, utime), "re-planned around a change")
                self._ban(t, "blocked, no other path")
                self.target = None
            else:
                return self._decision()
        if utime - self._last_plan_utime < self.cfg.replan_period * 1e6 and self.path is not None \
                and self.path.path_length > 1 and not changed:
            return self._decision()
        while True:
            target, path, n_frontiers = self.choose_target(grid, pose)
            if target is None:
                self.state = State.RETURNING_HOME
                self.target = None
                return self._return_home(utime, grid, pose, True,
                                         f"no reachable frontier left ({n_frontiers} frontiers)")
            if path is not None:
                target.since_utime = target.progress_utime = utime
                target.best_distance = math.hypot(pose[0] - target.x, pose[1] - target.y)
                self.target = target
                path.utime = utime
                return self._decision(self._send(path, utime),
                                      f"to a frontier at ({target.x:.2f}, {target.y:.2f})")
            self._ban(target, "no path")

    def _return_home(self, utime: int, grid: OccupancyGrid, pose, changed: bool, reason: str = "") -> Decision:
        hx, hy, hth = self.home
        d = math.hypot(pose[0] - hx, pose[1] - hy)
        at_rest = self._at_rest(pose, utime)
        if d <= self.arrival and (at_rest or self.path is None or self.path.path_length <= 1):
            # Done once the robot has come to rest at the end of the path home.
            self.state = State.COMPLETED_EXPLORATION
            return self._decision(self._send(stop_path(pose, utime), utime),
                                  f"home, {d:.3f} m from the start")
        stale = self.path is None or self.path.path_length <= 1 or changed and self.planner.path_blocked(self.path)
        stopped_short = at_rest and d > self.arrival
        if not (stale or stopped_short or reason):
            return self._decision()
        plan = self._plan(pose, (hx, hy, hth), utime)
        if plan.found:
            self._home_attempts = 0
            return self._decision(self._send(plan.path, utime), reason or "returning home")
        self._home_attempts += 1
        if self._home_attempts > self.cfg.max_home_attempts:
            self.state = State.FAILED_EXPLORATION
            return self._decision(self._send(stop_path(pose, utime), utime),
                                  f"cannot plan home: {plan.reason}")
        return self._decision(reason=f"cannot plan home yet: {plan.reason}")
