"""Path follower: the lab's turn-then-straight state machine, and a smooth mode.

Poses are (x m, y m, theta rad) in one frame (map or odometry). For each waypoint in turn:

- TURN: turn in place toward the waypoint, ``w = sign(e) clamp(turn_kp |e|, min_turn, max_turn)``
  with ``e`` the bearing error, until ``|e| < turn_tolerance``;
- DRIVE: drive along the segment from the previous waypoint, steering toward a carrot
  ``lookahead`` m ahead of the robot's projection on the segment (``w = heading_kp e``), at
  ``v = clamp(straight_kp * d_stop, min_forward, max_forward)`` where ``d_stop`` is the distance
  to the next place the robot must stop (the last waypoint or a corner that needs a turn in
  place), so it slows to a stop there and not at waypoints it drives through. The waypoint is
  reached within ``goal_tolerance`` or once the robot has passed it along the segment;
- FINAL_TURN (``final_heading``): turn to the last pose's theta; then DONE.

Smooth mode drives while it turns whenever ``|e| < smooth_heading_limit`` (``v`` scaled by
``cos e``) and turns in place only beyond that, so it stops only at sharp corners. In either
mode a heading error beyond ``2 smooth_heading_limit`` while driving stops it to turn again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import Enum

from botlab.config import MotionControllerConfig
from botlab.geometry import wrap_angle

Pose = tuple[float, float, float]


class Phase(str, Enum):
    IDLE = "idle"
    TURN = "turn"
    DRIVE = "drive"
    FINAL_TURN = "final_turn"
    DONE = "done"


def turn_speed(error: float, cfg: MotionControllerConfig) -> float:
    """Turn-in-place rate (rad/s) for a heading error (rad): proportional, clamped to [min, max]."""
    if error == 0.0:
        return 0.0
    return math.copysign(min(max(cfg.turn_kp * abs(error), cfg.min_turn_speed), cfg.max_turn_speed), error)


def forward_speed(distance_to_stop: float, cfg: MotionControllerConfig) -> float:
    """Forward speed (m/s) that slows to ``min_forward_speed`` as the stopping point nears."""
    return min(max(cfg.straight_kp * distance_to_stop, cfg.min_forward_speed), cfg.max_forward_speed)


def bearing(frm: Sequence[float], to: Sequence[float]) -> float:
    """Direction (rad) from point ``frm`` to point ``to`` (their first two coordinates)."""
    return math.atan2(to[1] - frm[1], to[0] - frm[0])


def segment_progress(pose: Pose, start: tuple[float, float], goal: tuple[float, float],
                     lookahead: float) -> tuple[float, tuple[float, float]]:
    """Along-track distance left to ``goal`` (m, negative once passed) and the steering carrot:
    the point ``lookahead`` m beyond the robot's projection on the segment, capped at ``goal``."""
    sx, sy = goal[0] - start[0], goal[1] - start[1]
    length = math.hypot(sx, sy)
    if length < 1e-9:
        return math.hypot(goal[0] - pose[0], goal[1] - pose[1]), goal
    ux, uy = sx / length, sy / length
    along = (pose[0] - start[0]) * ux + (pose[1] - start[1]) * uy
    s = min(max(along, 0.0) + lookahead, length)
    return length - along, (start[0] + s * ux, start[1] + s * uy)


@dataclass
class MotionController:
    """Follows a list of waypoints; :meth:`update` maps the current pose to a (v, w) command."""

    config: MotionControllerConfig
    path: list[Pose] = field(default_factory=list)
    index: int = 0                         # the waypoint being driven to
    phase: Phase = Phase.IDLE
    segment_start: tuple[float, float] = (0.0, 0.0)

    @property
    def active(self) -> bool:
        return self.phase not in (Phase.IDLE, Phase.DONE)

    @property
    def _align_limit(self) -> float:
        """Heading error beyond which the robot stops to turn in place."""
        c = self.config
        return c.smooth_heading_limit if c.mode == "smooth" else c.turn_tolerance

    def set_path(self, path: list[Pose], pose: Pose) -> None:
        """Replace the path (the first pose is the start); an empty path stops."""
        self.path = [(float(p[0]), float(p[1]), float(p[2])) for p in path]
        self.index = 0
        self.segment_start = (pose[0], pose[1])
        self.phase = Phase.TURN if self.path else Phase.IDLE
        self._skip_reached(pose)

    def stop(self) -> None:
        self.path, self.phase = [], Phase.IDLE

    def _skip_reached(self, pose: Pose) -> None:
        # Waypoints already within tolerance (the path's start pose, duplicates) are done.
        while self.index < len(self.path) and self._distance(pose, self.index) < self.config.goal_tolerance:
            self._advance(pose)

    def _distance(self, pose: Pose, i: int) -> float:
        return math.hypot(self.path[i][0] - pose[0], self.path[i][1] - pose[1])

    def _advance(self, pose: Pose) -> None:
        self.segment_start = self.path[self.index][:2]
        self.index += 1
        if self.index >= len(self.path):
            self.phase = Phase.FINAL_TURN if self.config.final_heading and self.path else Phase.DONE
        else:
            self.phase = Phase.TURN

    def _distance_to_stop(self, remaining: float) -> float:
        """``remaining`` m to the current waypoint, plus the segments after it that the robot
        drives through without stopping (the heading change at each joint is small)."""
        total = remaining
        i = self.index
        while i + 1 < len(self.path):
            a, b, c = self.path[i - 1][:2] if i > 0 else self.segment_start, self.path[i][:2], self.path[i + 1][:2]
            if abs(wrap_angle(bearing(b, c) - bearing(a, b))) >= self._align_limit:
                break
            total += math.hypot(c[0] - b[0], c[1] - b[1])
            i += 1
        return total

    def update(self, pose: Pose) -> tuple[float, float]:
        """The body command (v m/s, w rad/s) for the robot at ``pose``."""
        c = self.config
        if self.phase in (Phase.TURN, Phase.DRIVE):
            self._skip_reached(pose)
        if self.phase == Phase.FINAL_TURN:
            error = wrap_angle(self.path[-1][2] - pose[2])
            if abs(error) < c.turn_tolerance:
                self.phase = Phase.DONE
            else:
                return 0.0, turn_speed(error, c)
        if not self.active:
            return 0.0, 0.0
        goal = self.path[self.index][:2]
        remaining, carrot = segment_progress(pose, self.segment_start, goal, c.lookahead)
        if remaining <= 0.0:  # passed the waypoint along the segment
            self._advance(pose)
            return self.update(pose)
        error = wrap_angle(bearing(pose, carrot) - pose[2])
        if self.phase == Phase.TURN:
            if abs(error) >= self._align_limit:
                return 0.0, turn_speed(error, c)
            self.phase = Phase.DRIVE
        if abs(error) >= 2.0 * c.smooth_heading_limit:
            # Knocked far off the line: stop and turn in place again.
            self.phase = Phase.TURN
            return 0.0, turn_speed(error, c)
        v = forward_speed(self._distance_to_stop(remaining), c)
        if c.mode == "smooth":
            v *= max(math.cos(error), 0.0)
        w = max(-c.max_turn_speed, min(c.max_turn_speed, c.heading_kp * error))
        return v, w
