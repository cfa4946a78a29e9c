"""The global-localization driver: turn in place, then wander carefully until SLAM is sure.

Subscribes ``LIDAR``, ``ODOMETRY`` and ``SLAM_STATUS``; publishes ``MBOT_MOTOR_COMMAND``. The
robot first stands ``settle`` seconds (the firmware samples the gyro's bias while the wheels are
still; without it the odometry's heading is the encoders' alone, which drifts). Phase one then
turns a full turn in place; phase two wanders with
:func:`botlab.planning.wander.wander_step`. SLAM says converged only once its estimate is the
one place in the map where the scans seen so far fit (an exhaustive search checks it); the
driver is *sure* once SLAM has said so without a break while the robot drove ``sure_distance``
metres more. Then it stops.
"""

from __future__ import annotations

import math

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.messages import channels, lidar_ccw_angles
from botlab.planning.wander import WanderParams, WanderState, wander_step
from botlab.runtime.node import Node


class WanderNode(Node):
    name = "wander"

    def __init__(self, config: Config, rate_hz: float = 10.0, turn_speed: float = 1.0,
                 sure_hold: float = 1.0, settle: float = 1.5) -> None:
        super().__init__()
        self.params = WanderParams(robot_radius=config.robot.radius)
        self.turn_speed = turn_speed
        self.sure_hold_us = round(sure_hold * 1e6)
        self.settle_us = round(settle * 1e6)
        self._start: int | None = None
        self.turned = 0.0
        self.scan: msgs.lidar_t | None = None
        self.converged_since: int | None = None  # utime SLAM last became converged
        self.sure_utime: int | None = None
        self._odom: tuple[float, float, float] | None = None
        self.state = WanderState()
        self.period = 1.0 / rate_hz
        self.subscribe(channels.LIDAR, msgs.lidar_t, self.on_lidar)
        self.subscribe(channels.ODOMETRY, msgs.odometry_t, self.on_odometry)
        self.subscribe(channels.SLAM_STATUS, msgs.slam_status_t, self.on_status)
        self.every(self.period, self.tick)

    @property
    def sure(self) -> bool:
        return self.sure_utime is not None

    def on_lidar(self, m: msgs.lidar_t) -> None:
        self.scan = m

    def on_odometry(self, m: msgs.odometry_t) -> None:
        self._odom = (m.x, m.y, m.theta)

    def on_status(self, m: msgs.slam_status_t) -> None:
        if not m.converged or self.turned < 2 * math.pi:
            self.converged_since = None
            return
        if self.converged_since is None:
            self.converged_since = m.utime
        if self.sure_utime is None and m.utime - self.converged_since >= self.sure_hold_us:
            self.sure_utime = m.utime

    def command(self, utime: int, v: float, w: float) -> None:
        c = msgs.mbot_motor_command_t()
        c.utime, c.trans_v, c.angular_v = utime, v, w
        self.publish(channels.MBOT_MOTOR_COMMAND, c)

    def tick(self, utime: int) -> None:
        self._start = utime if self._start is None else self._start
        if self.sure or utime - self._start < self.settle_us:
            self.command(utime, 0.0, 0.0)
        elif self.turned < 2 * math.pi:
            self.turned += self.turn_speed * self.period
            self.command(utime, 0.0, self.turn_speed)
        elif self.scan is not None and self.scan.num_ranges > 0 and self._odom is not None:
            v, w = wander_step(self.state, self.scan.ranges, lidar_ccw_angles(self.scan.thetas),
                               self._odom[2], self.params)
            self.command(utime, v, w)
