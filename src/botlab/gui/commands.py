"""What the GUI's controls send, as plain functions: teleop speeds, the odometry-frame path of
a modified click, and where a saved map may go. Messages are built with ``utime`` 0; the bridge
node stamps them with the runtime clock when it publishes them.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import RobotConfig
from botlab.errors import BotlabError
from botlab.geometry import wrap_angle
from botlab.messages import path_message

Pose = tuple[float, float, float]


def teleop_command(forward: float, turn: float, speed: float, trim: float,
                   robot: RobotConfig) -> tuple[float, float]:
    """Key state -> (trans_v m/s, angular_v rad/s), as the lab's botgui drove the wheels.

    ``forward`` and ``turn`` in [-1, 1] (arrow keys / WASD; turn > 0 is left), ``speed`` the
    command-speed slider (m/s at each wheel), ``trim`` the right-wheel trim (fraction: the right
    wheel runs at (1 + trim) times its share). Wheel speeds are ``speed * (forward -+ turn)``,
    each clipped to [-speed, speed], then turned into body speeds with the wheel base and
    clipped to the robot's limits.
    """
    left = speed * max(-1.0, min(1.0, forward - turn))
    right = speed * max(-1.0, min(1.0, forward + turn)) * (1.0 + trim)
    v = (left + right) / 2.0
    w = (right - left) / robot.wheel_base
    v = max(-robot.max_forward_speed, min(robot.max_forward_speed, v))
    w = max(-robot.max_turn_speed, min(robot.max_turn_speed, w))
    return v, w


def motor_command(v: float, w: float) -> msgs.mbot_motor_command_t:
    m = msgs.mbot_motor_command_t()
    m.trans_v, m.angular_v = float(v), float(w)
    return m


def odometry_goal_path(target: tuple[float, float], odometry: Pose, slam: Pose | None) -> msgs.robot_path_t:
    """The lab's Ctrl-click path: two poses in the odometry frame, from the robot's odometry
    pose to the clicked map point carried into the odometry frame.

    The map -> odometry transform is the one that takes the current SLAM pose onto the current
    odometry pose (identity without SLAM, where the map is drawn in the odometry frame). Each
    theta points to the next pose, the last keeps that heading.
    """
    x, y = target
    if slam is not None:
        # T = odom * slam^-1: rotate the point about the SLAM pose into the odometry frame.
        dth = wrap_angle(odometry[2] - slam[2])
        dx, dy = x - slam[0], y - slam[1]
        c, s = math.cos(dth), math.sin(dth)
        x, y = odometry[0] + c * dx - s * dy, odometry[1] + s * dx + c * dy
    heading = math.atan2(y - odometry[1], x - odometry[0])
    return path_message(np.array([(odometry[0], odometry[1], heading), (x, y, heading)]))


def exploration_command(name: str) -> msgs.exploration_command_t:
    m = msgs.exploration_command_t()
    m.command = {"start": m.START, "stop": m.STOP, "reset": m.RESET}[name]
    return m


_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
MAP_SUFFIXES = (".map", ".png", ".pgm", ".yaml")


def map_save_path(folder: str | Path, name: str) -> Path:
    """Where a map called ``name`` is saved: a plain file name (letters, digits, ``._-``, no
    folders) with a map suffix (``.map`` when it has none), inside ``folder``."""
    if not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise BotlabError(f"map name {name[:40]!r}: use letters, digits, '.', '_' and '-' "
                          "(up to 100, no folders)")
    if Path(name).suffix.lower() not in MAP_SUFFIXES:
        name += ".map"
    base = Path(folder).resolve()
    path = (base / name).resolve()
    if path.parent != base:
        raise BotlabError(f"map name {name!r} leaves the folder {base}")
    return path
