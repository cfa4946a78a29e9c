"""The ``motion_controller`` node: follows ``CONTROLLER_PATH`` and drives ``MBOT_MOTOR_COMMAND``.

Subscribes ``CONTROLLER_PATH`` (``robot_path_t``: a new path replaces the old one, an empty path
stops), ``SLAM_POSE``, ``ODOMETRY`` and ``TRUE_POSE``. Its pose is chosen by
``motion_controller.pose_source``: ``auto`` uses ``SLAM_POSE`` while one has arrived within
``pose_timeout``, else ``ODOMETRY``. Every ``1 / rate_hz`` s while it follows a path it publishes
the command of :class:`~botlab.control.motion_controller.MotionController`; it publishes one stop
command when the path ends, is replaced by an empty one, its pose goes stale or jumps (further
between two ticks than ``pose_jump_distance`` / ``pose_jump_angle``: a relocalization, or a
switch of pose source between frames that differ), and is silent when idle (so that
teleoperation can drive the robot). While the wheels slip (``MBOT_ENCODERS`` against
``MBOT_IMU``, :mod:`botlab.control.slip`) its speeds are scaled by ``slip_speed_scale``: a
slipping wheel moves the robot less than the odometry says, and slower driving gives SLAM's scan
matching more scans per metre to correct it. Whatever the pose says, the latest ``LIDAR`` scan
(no older than ``pose_timeout``), with what earlier scans saw nearer than the lidar's minimum
range, bounds the speed in the direction of travel (:mod:`botlab.control.obstacle_stop`): a robot whose pose is wrong (carried
off, slipped) stops short of the wall it faces instead of driving into it. A command that came
out non-finite is never sent: the controller stops and sends (0, 0) instead.
"""

from __future__ import annotations

import functools
import math

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.motion_controller import MotionController, Phase, Pose
from botlab.control.obstacle_stop import NearField, free_travel, obstacle_speed
from botlab.control.slip import SlipDetector
from botlab.messages import LidarScan, channels
from botlab.geometry import PoseHistory, interpolate_poses, wrap_angle
from botlab.runtime.node import Node


ODOMETRY_TRACK_US = 2_000_000  # odometry kept to place a scan's rays (a turn takes 0.15 s)


class MotionControllerNode(Node):
    name = "motion_controller"

    def __init__(self, config: Config) -> None:
        super().__init__()
        self.config = config
        self.controller = MotionController(config.motion_controller)
        # channel -> (receipt time us, pose)
        self._poses: dict[str, tuple[int, Pose]] = {}
        self._pending_path: list[Pose] | None = None
        self._moving = False
        self._last_pose: Pose | None = None
        self.jumps = 0
        self.last_command = (0.0, 0.0)
        c = config.motion_controller
        self.slip = SlipDetector(config.robot.wheel_base, c.slip_threshold, c.slip_window, c.slip_hold)
        self.subscribe(channels.MBOT_ENCODERS, msgs.mbot_encoder_t, self._on_encoders)
        self.subscribe(channels.MBOT_IMU, msgs.mbot_imu_t, lambda m: self.slip.on_gyro(float(m.gyro[2])))
        for ch in (channels.SLAM_POSE, channels.ODOMETRY, channels.TRUE_POSE):
            self.subscribe(ch, msgs.pose_xyt_t if ch != channels.ODOMETRY else msgs.odometry_t,
                           functools.partial(self._on_pose, ch))
        self.subscribe(channels.CONTROLLER_PATH, msgs.robot_path_t, self._on_path)
        self.obstacle_slowdowns = 0  # ticks whose speed the lidar bounded
        self._near = NearField(config.robot.lidar_offset_x, config.lidar.min_range)
        self._scan_utime: int | None = None
        self._odometry_poses = PoseHistory(ODOMETRY_TRACK_US)  # at the robot's utimes
        if c.stop_half_width > 0:
            self.subscribe(channels.LIDAR, msgs.lidar_t, self._on_lidar)
        self.every(1.0 / config.motion_controller.rate_hz, self._tick, "motion_controller")

    def _on_pose(self, channel: str, msg) -> None:
        self._poses[channel] = (self.now(), (msg.x, msg.y, msg.theta))
        if channel == channels.ODOMETRY:
            self._odometry_poses.add(int(msg.utime), (msg.x, msg.y, msg.theta))

    def _on_encoders(self, m) -> None:
        r = self.config.robot
        self.slip.on_wheels(int(m.utime), m.left_delta * r.left_encoder_polarity * r.meters_per_tick,
                            m.right_delta * r.right_encoder_polarity * r.meters_per_tick)

    def _odometry(self) -> Pose:
        got = self._poses.get(channels.ODOMETRY)
        return got[1] if got is not None else (0.0, 0.0, 0.0)

    def _on_lidar(self, msg) -> None:
        scan = LidarScan.from_msg(msg)
        self._scan_utime = self.now()
        if len(self._odometry_poses):
            ray_poses = interpolate_poses(scan.times, *self._odometry_poses.arrays())
        else:
            ray_poses = np.zeros((scan.ranges.size, 3))
        self._near.add_scan(ray_poses, self._odometry(), scan.ranges, scan.angles)

    def _obstacle_bounded(self, v: float) -> float:
        """``v`` no faster than the lidar's returns let the robot stop in time."""
        c = self.config.motion_controller
        if v == 0.0 or self._scan_utime is None or self.now() - self._scan_utime > c.pose_timeout * 1e6:
            return v
        points = self._near.around(self._odometry())
        sign = 1.0 if v > 0 else -1.0
        limit = obstacle_speed(free_travel(sign * points[:, 0], sign * points[:, 1], self.config.robot.radius,
                                           c.stop_half_width), c)
        if abs(v) <= limit:
            return v
        self.obstacle_slowdowns += 1
        return sign * limit

    def _on_path(self, msg) -> None:
        self._pending_path = [(p.x, p.y, p.theta) for p in msg.path[:msg.path_length]]

    def current_pose(self) -> Pose | None:
        """The pose from the configured source, None when none is fresh."""
        timeout_us = self.config.motion_controller.pose_timeout * 1e6
        source = self.config.motion_controller.pose_source
        order = (channels.SLAM_POSE, channels.ODOMETRY) if source == "auto" else (source,)
        now = self.now()
        for ch in order:
            got = self._poses.get(ch)
            if got is not None and now - got[0] <= timeout_us:
                return got[1]
        return None

    @property
    def phase(self) -> Phase:
        return self.controller.phase

    def _send(self, utime: int, v: float, w: float) -> None:
        if not (math.isfinite(v) and math.isfinite(w)):
            self.controller.stop()
            v = w = 0.0
        m = msgs.mbot_motor_command_t()
        m.utime, m.trans_v, m.angular_v = int(utime), float(v), float(w)
        self.last_command = (m.trans_v, m.angular_v)
        self.publish(channels.MBOT_MOTOR_COMMAND, m)

    def _jumped(self, pose: Pose | None) -> bool:
        """Whether the pose moved further since the last tick than the robot can (a
        relocalization, or a switch between pose sources whose frames differ): the path was
        planned from a pose that no longer holds."""
        last, self._last_pose = self._last_pose, pose
        if pose is None or last is None:
            return False
        c = self.config.motion_controller
        return (math.hypot(pose[0] - last[0], pose[1] - last[1]) > c.pose_jump_distance
                or abs(wrap_angle(pose[2] - last[2])) > c.pose_jump_angle)

    def _slowed(self, v: float, w: float) -> tuple[float, float]:
        """Speeds scaled by ``slip_speed_scale``, not below the controller's least speeds."""
        c = self.config.motion_controller
        k = c.slip_speed_scale
        v2 = math.copysign(max(abs(v) * k, min(abs(v), c.min_forward_speed)), v)
        w2 = math.copysign(max(abs(w) * k, min(abs(w), c.min_turn_speed)), w) if v == 0.0 else w * (v2 / v)
        return v2, w2

    def _tick(self, utime: int) -> None:
        pose = self.current_pose()
        if self._jumped(pose) and self.controller.active:
            self.jumps += 1
            self.controller.stop()  # never follow a path from a pose that no longer holds
        if self._pending_path is not None:
            path, self._pending_path = self._pending_path, None
            if path and pose is not None:
                self.controller.set_path(path, pose)
            else:
                self.controller.stop()
        if pose is None or not self.controller.active:
            if pose is None and self.controller.active:
                self.controller.stop()  # stale pose: never drive blind
            if self._moving:
                self._send(utime, 0.0, 0.0)
                self._moving = False
            return
        v, w = self.controller.update(pose)  # (0, 0) once the path is done
        if self.slip.slipping(utime):
            v, w = self._slowed(v, w)
        self._send(utime, self._obstacle_bounded(v), w)
        self._moving = self.controller.active
