"""Frontier exploration that returns home: the lab's ``Exploration`` state machine, as a core.

States (numbered as ``exploration_status_t``'s): initializing -> exploring map -> returning
home -> completed exploration, or failed exploration. Each :meth:`Exploration.update` is handed
the latest SLAM map and pose and answers what to do (a path as (n, 3) poses, which the node
sends as a ``robot_path_t``):

- **exploring**: the frontiers (:mod:`botlab.planning.frontiers`) are scored by the cost of the
  planned path to a passable cell near each (one Dijkstra cost-to-go field from the robot, not the
  straight-line distance); the cheapest not banned becomes the target. The target is kept
  until it is reached, its frontier disappears, or the map blocks its path (then re-planned). A
  target that cannot be planned to, or toward which the robot makes no progress, or whose frontier
  is still there once the robot stands on it, is banned instead of failing the mission. A ban
  lapses once the map has learnt ``retry_growth`` m^2 more (a doorway seen, a spurious wall
  cleared), ``ban_retries`` times per spot. When no reachable frontier is left (and no ban can
  lapse), the robot goes home; the reason says how many frontiers are left and why.
- **returning home**: plan to the start pose. A start inside the planning clearance (a robot put
  down beside a wall) is normal: the plan goes to the nearest cell that meets the clearance and
  the last straight stretch, from there to the start, keeps only ``home_clearance`` from walls
  (the start's own cell excepted: the robot stood there). Completed once the robot has come to
  rest within ``home_arrival_distance`` of the start by the SLAM pose (a rest farther away
  re-plans the last stretch), leaving the rest of ``home_tolerance`` to SLAM's own error, and
  only if the map there has no reachable frontier left (else it explores again).
- a goal that cannot be planned to (a spurious return near home, a doubtful cell, a robot that
  cannot plan from where it stands) stops the robot while the map settles and is tried again;
  the mission fails only once that has lasted ``plan_patience`` s. Frontiers left that none can
  reach are waited for, the robot standing, ``frontier_patience`` s before it turns home.
- while SLAM says it is **lost**, the robot is stopped and the mission pauses; it resumes when
  SLAM is found again.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field, replace
from enum import IntEnum

import numpy as np
from scipy import ndimage

from botlab.config import Config
from botlab.geometry import pose_tuple, wrap_angle
from botlab.planning.astar import Plan, Planner, segment_clear
from botlab.planning.frontiers import find_frontiers
from botlab.maps.grid import OccupancyGrid

# Timed updates kept for the summary's figures (about 15 minutes of a mission at 100 a second).
CALLS_KEPT = 100_000


class State(IntEnum):
    """The mission's state, by ``exploration_status_t``'s numbers (its ``STATE_*``)."""

    INITIALIZING = 0
    EXPLORING_MAP = 1
    RETURNING_HOME = 2
    COMPLETED_EXPLORATION = 3
    FAILED_EXPLORATION = 4


class Status(IntEnum):
    """In progress, complete or failed, by ``exploration_status_t``'s numbers (its ``STATUS_*``)."""

    IN_PROGRESS = 0
    COMPLETE = 1
    FAILED = 2


@dataclass
class Decision:
    """What one update decided: a path to send ((n, 3) poses, the robot's first; None: keep
    the current one), the state."""

    state: State
    status: Status
    path: np.ndarray | None = None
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


@dataclass
class Ban:
    """A banned target spot (m), why, the map's known area (m^2) when it was banned, and how
    many times it was."""

    x: float
    y: float
    why: str
    known_m2: float
    times: int = 1


@dataclass
class Choice:
    """What :meth:`Exploration.choose_target` found: the target and its path (None: none), and
    what is left: frontiers (count, metres), those whose every reachable spot is banned, those
    with no reachable spot; ``why`` says why there is no target."""

    target: Target | None = None
    path: np.ndarray | None = None
    frontiers: int = 0
    length: float = 0.0
    banned: int = 0
    unreachable: int = 0
    why: str = ""

    def left(self) -> str:
        if not self.frontiers:
            return "no frontier left"
        return (f"{self.frontiers} frontiers ({self.length:.2f} m) left: {self.banned} banned, "
                f"{self.unreachable} unreachable")


def stop_path(pose: tuple[float, float, float]) -> np.ndarray:
    """A one-pose path: the motion controller stops where it is."""
    return np.array([pose], dtype=float)


class Exploration:
    """The exploration state machine (no LCM, no clock: times come in as ``utime``)."""

    def __init__(self, config: Config) -> None:
        self.config = config
        self.cfg = config.exploration
        # Resting closer than the motion controller's waypoint tolerance cannot be asked for.
        self.arrival = max(self.cfg.home_arrival_distance, config.motion_controller.goal_tolerance)
        self.planner = Planner.from_config(config, robot_radius=config.exploration.planning_clearance)
        self.stretch_params = replace(self.planner.params, clearance=self.cfg.home_clearance)
        self.reset()

    def reset(self) -> None:
        self.state = State.INITIALIZING
        self.home: tuple[float, float, float] | None = None
        self.goal: tuple[float, float, float] | None = None   # where the way home ends
        self.target: Target | None = None
        self.path: np.ndarray | None = None  # the poses of the path last sent
        self.bans: list[Ban] = []
        self.left = ""                 # what exploration left when it turned home
        self.paused = False
        self.reason = ""
        self._waiting_since: int | None = None   # first failed plan toward the current goal
        self._unreachable_since: int | None = None  # first time frontiers were left, none reachable
        self._known_m2 = 0.0
        self._last_plan_utime = -(10**18)
        self._map_version: object = None
        # per use of _at_rest ("home", "short"): the pose the robot rests at and since when
        self._rest: dict[str, tuple[tuple[float, float, float], int]] = {}
        # (wall, thread CPU) per update, the last CALLS_KEPT of them (a robot running for days)
        self.call_seconds: deque[tuple[float, float]] = deque(maxlen=CALLS_KEPT)
        self.calls = 0

    # ----- helpers -----------------------------------------------------------------------

    def _send(self, path: np.ndarray, utime: int) -> np.ndarray:
        self.path = path
        self._last_plan_utime = utime
        return path

    def status(self) -> Status:
        if self.state == State.COMPLETED_EXPLORATION:
            return Status.COMPLETE
        if self.state == State.FAILED_EXPLORATION:
            return Status.FAILED
        return Status.IN_PROGRESS

    def _decision(self, path: np.ndarray | None = None, reason: str = "") -> Decision:
        if reason:
            self.reason = reason
        return Decision(self.state, self.status(), path, reason)

    def _lapsed(self, ban: Ban) -> bool:
        """Whether a ban no longer holds: the map has grown by ``retry_growth`` since, and the
        spot was banned at most ``ban_retries`` times."""
        return (ban.times <= self.cfg.ban_retries
                and self._known_m2 - ban.known_m2 >= self.cfg.retry_growth)

    def _allowed(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """Which world points lie farther than ``blacklist_radius`` from every banned target
        whose ban holds."""
        ok = np.ones(xs.shape, bool)
        r2 = self.cfg.blacklist_radius ** 2
        for b in self.bans:
            if not self._lapsed(b):
                ok &= (xs - b.x) ** 2 + (ys - b.y) ** 2 > r2
        return ok

    def _ban(self, target: Target, why: str) -> None:
        """Ban the target's spot (again, when a lapsed ban covers it); the rest of its frontier
        stays eligible."""
        r2 = self.cfg.blacklist_radius ** 2
        for b in self.bans:
            if self._lapsed(b) and (target.x - b.x) ** 2 + (target.y - b.y) ** 2 <= r2:
                b.times, b.why, b.known_m2 = b.times + 1, why, self._known_m2
                return
        self.bans.append(Ban(round(target.x, 3), round(target.y, 3), why, self._known_m2))

    def _wait(self, pose, utime: int, why: str) -> Decision:
        """A goal cannot be planned to: stop (once) and let the map settle; fail once that has
        lasted ``plan_patience`` s."""
        if self._waiting_since is None:
            self._waiting_since = utime
            self._last_plan_utime = utime
            return self._decision(self._send(stop_path(pose), utime),
                                  f"{why}; waiting for the map to settle")
        waited = (utime - self._waiting_since) / 1e6
        if waited > self.cfg.plan_patience:
            self.state = State.FAILED_EXPLORATION
            return self._decision(self._send(stop_path(pose), utime),
                                  f"gave up after {waited:.1f} s: {why}" + (f" ({self.left})" if self.left else ""))
        return self._decision()

    def planning_start(self, pose) -> tuple[float, float, float] | None:
        """Where to plan from (:meth:`Planner.escape_start` within ``start_escape_radius``)."""
        return self.planner.escape_start(pose, self.cfg.start_escape_radius)

    @staticmethod
    def _from_pose(path: np.ndarray, pose) -> np.ndarray:
        """``path`` with the robot's own pose first, when it was planned from an escape cell."""
        fx, fy = float(path[0, 0]), float(path[0, 1])
        if math.hypot(fx - pose[0], fy - pose[1]) < 1e-6:
            return path
        head = [pose[0], pose[1], math.atan2(fy - pose[1], fx - pose[0])]
        return np.vstack([head, path])

    def _at_rest(self, pose, utime: int, slot: str = "home") -> bool:
        """Whether the robot has moved less than 5 mm and 0.02 rad for ``settle_time`` seconds
        since the path was sent (each ``slot``, one per question asked, keeps its own rest)."""
        rest = self._rest.get(slot)
        last = rest[0] if rest else None
        if last is None or math.hypot(pose[0] - last[0], pose[1] - last[1]) > 0.005 \
                or abs(wrap_angle(pose[2] - last[2])) > 0.02:
            self._rest[slot] = (pose, utime)
            return False
        return utime - max(self._rest[slot][1], self._last_plan_utime) >= self.cfg.settle_time * 1e6

    # ----- frontier choice ---------------------------------------------------------------

    def choose_target(self, grid: OccupancyGrid, pose) -> Choice:
        """The cheapest-to-reach frontier target and its path, and what is left."""
        frontiers = find_frontiers(grid, self.cfg.min_frontier_length)
        if not frontiers:
            return Choice(why="no frontier")
        n, length = len(frontiers), sum(f.length for f in frontiers)
        start = self.planning_start(pose)
        if start is None:
            return Choice(frontiers=n, length=length, why=self.planner.check(pose[0], pose[1], "start")[1])
        field_ = self.planner.cost_to_go(start)
        reachable = field_.reachable()
        if not reachable.any():
            return Choice(frontiers=n, length=length, unreachable=n, why="no reachable frontier")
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
        near_any = np.bincount(nearest[ys, xs], minlength=n + 1)
        xs, ys, wx, wy = xs[allowed], ys[allowed], wx[allowed], wy[allowed]
        owner = nearest[ys, xs]
        cost = field_.cost[ys, xs]
        best: tuple[float, Target] | None = None
        banned = unreachable = 0
        for i, f in enumerate(frontiers, start=1):
            mine = owner == i
            if not mine.any():
                banned += bool(near_any[i])
                unreachable += not near_any[i]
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
            return Choice(frontiers=n, length=length, banned=banned, unreachable=unreachable,
                          why="no reachable frontier")
        target = best[1]
        plan = self.planner.path_from_field(field_, start, (target.x, target.y, 0.0))
        return Choice(target, self._from_pose(plan.poses, pose) if plan.found else None, n, length,
                      banned, unreachable)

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
        """One step of the state machine at time ``utime`` (us) with the latest map and pose;
        its wall and thread CPU seconds are kept in ``call_seconds`` (what the robot waited for
        each plan, map update and frontier search; the last ``CALLS_KEPT``), and counted in
        ``calls``."""
        c0, t0 = time.thread_time(), time.perf_counter()
        try:
            return self._update(utime, grid, pose, lost, map_version)
        finally:
            self.call_seconds.append((time.perf_counter() - t0, time.thread_time() - c0))
            self.calls += 1

    def _update(self, utime: int, grid: OccupancyGrid | None, pose, lost: bool,
                map_version: object) -> Decision:
        if self.state in (State.COMPLETED_EXPLORATION, State.FAILED_EXPLORATION):
            return self._decision()
        if grid is None or pose is None:
            return self._decision(reason="waiting for the SLAM map and pose")
        pose = pose_tuple(pose)
        if lost:
            if not self.paused:
                self.paused = True
                return self._decision(self._send(stop_path(pose), utime), "SLAM is lost: stopped")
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
            self._known_m2 = float(np.count_nonzero(grid.cells)) * grid.meters_per_cell ** 2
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
                    return self._decision(self._send(plan.poses, utime), "re-planned around a change")
                self._ban(t, "blocked, no other path")
                self.target = None
            elif self._at_rest(pose, utime, "short"):
                # stopped short of the target (the motion controller dropped its path on a pose
                # jump): the same target again, planned from where the robot is
                plan = self._plan(pose, (t.x, t.y, 0.0), utime)
                if plan.found:
                    return self._decision(self._send(plan.poses, utime), "re-planned: stopped short of the target")
                self._ban(t, "stopped short, no path")
                self.target = None
            else:
                return self._decision()
        moving = self.path is not None and len(self.path) > 1
        waiting = self._waiting_since is not None or self._unreachable_since is not None
        if utime - self._last_plan_utime < self.cfg.replan_period * 1e6 and not changed \
                and (moving or waiting):
            return self._decision()
        return self._next_target(utime, grid, pose)

    def _next_target(self, utime: int, grid: OccupancyGrid, pose) -> Decision:
        """Head for the cheapest frontier target; home when none is left."""
        while True:
            choice = self.choose_target(grid, pose)
            if choice.target is None and choice.why not in ("no frontier", "no reachable frontier"):
                # the robot cannot plan from where it stands: that ends nothing yet
                self._last_plan_utime = utime
                return self._wait(pose, utime, f"cannot plan from here: {choice.why}")
            self._waiting_since = None
            if choice.target is None and choice.unreachable:
                # frontiers none can reach yet (a spurious return, a doubtful cell in the way):
                # stand still while the map settles, then give them up
                if self._unreachable_since is None:
                    self._unreachable_since = self._last_plan_utime = utime
                    return self._decision(self._send(stop_path(pose), utime),
                                          f"{choice.left()}: waiting for the map to settle")
                if utime - self._unreachable_since <= self.cfg.frontier_patience * 1e6:
                    self._last_plan_utime = utime
                    return self._decision()
            if choice.target is None:
                self.state = State.RETURNING_HOME
                self.target = None
                self.left = choice.left()
                return self._return_home(utime, grid, pose, True, f"exploring done: {self.left}")
            if choice.path is not None:
                return self._go(choice, pose, utime)
            self._ban(choice.target, "no path")

    def _go(self, choice: Choice, pose, utime: int) -> Decision:
        """Follow the path to the chosen frontier target."""
        target, path = choice.target, choice.path
        assert target is not None and path is not None  # a choice with a path has its target
        self._unreachable_since = None
        target.since_utime = target.progress_utime = utime
        target.best_distance = math.hypot(pose[0] - target.x, pose[1] - target.y)
        self.target = target
        self.state = State.EXPLORING_MAP
        return self._decision(self._send(path, utime), f"to a frontier at ({target.x:.2f}, {target.y:.2f})")

    def _return_home(self, utime: int, grid: OccupancyGrid, pose, changed: bool, reason: str = "") -> Decision:
        assert self.home is not None  # set by the first update
        hx, hy, _ = self.home
        gx, gy, _ = self.goal or self.home
        d = math.hypot(pose[0] - gx, pose[1] - gy)
        at_rest = self._at_rest(pose, utime)
        if d <= self.arrival and (at_rest or self.path is None or len(self.path) <= 1):
            # Home, at rest: done, unless the map learnt since has a frontier to go to.
            if changed:
                choice = self.choose_target(grid, pose)
                if choice.path is not None:
                    return self._go(choice, pose, utime)
                self.left = choice.left()
            self.state = State.COMPLETED_EXPLORATION
            return self._decision(self._send(stop_path(pose), utime),
                                  f"home, {math.hypot(pose[0] - hx, pose[1] - hy):.3f} m from the start; "
                                  f"{self.left or 'no frontier left'}")
        stale = self.path is None or len(self.path) <= 1 or changed and self.planner.path_blocked(self.path)
        stopped_short = at_rest and d > self.arrival
        if self._waiting_since is not None:
            stale = changed or utime - self._last_plan_utime >= self.cfg.replan_period * 1e6
        if not (stale or stopped_short or reason):
            return self._decision()
        plan = self.plan_home(pose, utime)
        self._last_plan_utime = utime
        if plan.found:
            self._waiting_since = None
            return self._decision(self._send(plan.poses, utime), reason or "returning home")
        return self._wait(pose, utime, f"cannot plan home: {plan.reason}")

    def plan_home(self, pose, utime: int = 0) -> Plan:
        """A path from ``pose`` to the start. When the start lies inside the planning clearance,
        A* goes to the nearest cell that meets it (within ``start_escape_radius``), and a straight
        last stretch, clear by ``home_clearance`` but for the start's own cell, goes on to the
        start; a robot already that close drives the stretch from where it stands. That stretch
        ends ``home_backoff`` m short of the start (:attr:`goal`): the robot comes at the wall
        head on, and stopping past the start would touch it."""
        home = self.home
        assert home is not None  # set by the first update
        self.goal = home
        plan = self._plan(pose, home, utime)
        if plan.found or self.planner.check(home[0], home[1], "home")[1] == "":
            return plan
        near = self.planner.escape_start(home, self.cfg.start_escape_radius)
        if near is None:
            return plan
        gap = math.hypot(near[0] - home[0], near[1] - home[1])
        k = min(self.cfg.home_backoff, gap) / gap if gap > 0 else 0.0
        end = (home[0] + k * (near[0] - home[0]), home[1] + k * (near[1] - home[1]), home[2])
        if math.hypot(pose[0] - home[0], pose[1] - home[1]) <= self.cfg.start_escape_radius \
                and self._stretch_clear(home, pose):
            self.goal = end
            head = np.array([[pose[0], pose[1], math.atan2(end[1] - pose[1], end[0] - pose[0])], end])
            return Plan(head, utime, "", math.hypot(pose[0] - end[0], pose[1] - end[1]))
        if not self._stretch_clear(home, near):
            return replace(plan, reason=f"{plan.reason}; the last stretch from ({near[0]:.3f}, {near[1]:.3f}) "
                                        f"is not clear by {self.cfg.home_clearance:g} m")
        to_near = self._plan(pose, near, utime)
        if not to_near.found:
            return to_near
        self.goal = end
        poses = to_near.poses.copy()
        poses[-1, 2] = math.atan2(end[1] - poses[-1, 1], end[0] - poses[-1, 0])
        return Plan(np.vstack([poses, [end]]), utime, "", to_near.cost + math.hypot(near[0] - end[0], near[1] - end[1]))

    def _stretch_clear(self, home, other) -> bool:
        """Whether the straight segment from ``home`` to ``other`` keeps ``home_clearance`` from
        obstacles (home's own cell excepted)."""
        dg = self.planner.distances
        assert dg is not None  # the update that set home gave the planner its map
        a = dg.world_to_cell(home[0], home[1])
        b = dg.world_to_cell(other[0], other[1])
        return segment_clear(dg.distances, a, b, self.stretch_params, skip_first=True)
