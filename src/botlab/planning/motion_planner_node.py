"""The ``motion_planner`` node: goals in, A* paths out (the lab's motion planning server).

Subscribes ``SLAM_MAP`` (``occupancy_grid_t``), ``SLAM_POSE`` (``pose_xyt_t``), and goals on
``PATH_REQUEST`` (``planner_request_t``) or ``BOTGUI_GOAL`` (``pose_xyt_t``, a click in the GUI).
For each goal it plans with :class:`botlab.planning.astar.Planner` from the latest SLAM pose on
the latest SLAM map and publishes the ``robot_path_t`` on ``CONTROLLER_PATH``. When no path
exists it publishes the one-pose path at the robot (which stops the motion controller), except
for a request with ``require_plan`` false, which then leaves the current path alone. A goal that
arrives before a map and a pose is planned as soon as both are there.

Every ``[planner].replan_period`` seconds while a goal is active, if the map has changed it
checks the rest of the path (from the segment the robot is on) against the new map and re-plans
from the robot's pose when the map blocks it. A goal is done when the robot is within
``[motion_controller].goal_tolerance`` of it.
"""

from __future__ import annotations

import math

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.messages import channels, path_message
from botlab.planning.astar import Planner, warm_up
from botlab.runtime.node import Node
from botlab.maps.grid import OccupancyGrid


def _segment_index(poses: np.ndarray, x: float, y: float) -> int:
    """The index of the segment of the path ``poses`` ((n, 3)) nearest the point (x, y)."""
    pts = poses[:, :2]
    if len(pts) < 2:
        return 0
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", np.array([x, y]) - a, ab) / np.maximum((ab * ab).sum(1), 1e-12), 0, 1)
    return int(np.argmin(np.hypot(*(a + t[:, None] * ab - [x, y]).T)))


class MotionPlannerNode(Node):
    """Plans to the latest goal and keeps the path clear as the map changes."""

    name = "motion_planner"

    def __init__(self, config: Config) -> None:
        super().__init__()
        self.planner = Planner.from_config(config)
        self.goal_tolerance = config.motion_controller.goal_tolerance
        self.grid: OccupancyGrid | None = None
        self.map_utime: int | None = None
        self.pose: tuple[float, float, float] | None = None
        self.goal: tuple[float, float, float] | None = None
        self.require_plan = True
        self.pending = False            # a goal waits for a map and a pose
        self.path: np.ndarray | None = None  # the poses of the path last sent
        self._path_goal: tuple[float, float, float] | None = None  # the goal self.path leads to
        self._checked_map: int | None = None
        self.log: list[tuple[int, str]] = []
        self.subscribe(channels.SLAM_MAP, msgs.occupancy_grid_t, self.on_map)
        self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, self.on_pose)
        self.subscribe(channels.PATH_REQUEST, msgs.planner_request_t, self.on_request)
        self.subscribe(channels.BOTGUI_GOAL, msgs.pose_xyt_t, self.on_goal)
        self.every(config.planner.replan_period, self.tick)

    def start(self, utime: int) -> None:
        warm_up()  # compile-cache loading off the first goal's clock

    def on_map(self, m: msgs.occupancy_grid_t) -> None:
        # a malformed map never gets here (the node base drops it: botlab.runtime.validation)
        self.grid, self.map_utime = OccupancyGrid.from_message(m), m.utime
        if self.pending:
            self._plan("goal")

    def on_pose(self, m: msgs.pose_xyt_t) -> None:
        self.pose = (m.x, m.y, m.theta)
        if self.pending:
            self._plan("goal")

    def on_request(self, m: msgs.planner_request_t) -> None:
        self._new_goal((m.goal.x, m.goal.y, m.goal.theta), bool(m.require_plan))

    def on_goal(self, m: msgs.pose_xyt_t) -> None:
        self._new_goal((m.x, m.y, m.theta), True)

    def _new_goal(self, goal: tuple[float, float, float], require_plan: bool) -> None:
        if not all(math.isfinite(v) for v in goal):
            self.log.append((self.now(), f"ignored a goal that is not finite: {goal}"))
            return
        self.goal, self.require_plan, self.pending = goal, require_plan, True
        self._plan("goal")

    def _plan(self, why: str, stop_on_failure: bool | None = None) -> None:
        """Plan to the goal; on failure publish the stop path (``stop_on_failure``, by default
        the goal's ``require_plan``) or keep the current path and its goal."""
        if self.grid is None or self.pose is None or self.goal is None:
            return
        self.pending = False
        self.planner.set_map(self.grid, self.map_utime)
        self._checked_map = self.map_utime
        now = self.now()
        plan = self.planner.plan(self.pose, self.goal, now)
        if plan.found:
            self.path, self._path_goal = plan.poses, self.goal
            self.log.append((now, f"{why}: path of {len(plan.poses)} poses"))
            self.publish(channels.CONTROLLER_PATH, path_message(plan.poses, plan.utime))
            return
        self.log.append((now, f"{why}: {plan.reason}"))
        if self.require_plan if stop_on_failure is None else stop_on_failure:
            self.path = self.goal = self._path_goal = None
            self.publish(channels.CONTROLLER_PATH, path_message(np.array([self.pose]), now))
        else:
            self.goal = self._path_goal

    def tick(self, utime: int) -> None:
        if self.goal is None or self.path is None or self.pose is None:
            return
        x, y, _ = self.pose
        if math.hypot(self.goal[0] - x, self.goal[1] - y) <= self.goal_tolerance:
            self.log.append((utime, "goal reached"))
            self.goal, self.path = None, None
            return
        if self.map_utime == self._checked_map or self.grid is None:
            return
        self.planner.set_map(self.grid, self.map_utime)
        self._checked_map = self.map_utime
        if self.planner.path_blocked(self.path, _segment_index(self.path, x, y)):
            self._plan("re-plan, the map blocks the path", stop_on_failure=True)
