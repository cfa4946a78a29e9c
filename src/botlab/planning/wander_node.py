"""The global-localization driver: turn in place, then wander carefully until SLAM converges.

Subscribes ``LIDAR`` and ``SLAM_STATUS``; publishes ``MBOT_MOTOR_COMMAND``. Phase one turns a
full turn in place (every direction seen from the unknown start); phase two wanders with
:func:`botlab.planning.wander.wander_command`; once ``SLAM_STATUS`` says converged it stops.
"""

from __future__ import annotations

import math

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.messages import channels, lidar_ccw_angles
from botlab.planning.wander import WanderParams, wander_command
from botlab.runtime.node import Node


class WanderNode(Node):
    name = "wander"

    def __init__(self, config: Config, rate_hz: float = 10.0, turn_speed: float = 1.0) -> None:
        super().__init__()
        self.params = WanderParams(robot_radius=config.robot.radius)
        self.turn_speed = turn_speed
        self.turned = 0.0
        self.scan: msgs.lidar_t | None = None
        self.converged = False
        self.converged_utime: int | None = None
        self.period = 1.0 / rate_hz
        self.subscribe(channels.LIDAR, msgs.lidar_t, self.on_lidar)
        self.subscribe(channels.SLAM_STATUS, msgs.slam_status_t, self.on_status)
        self.every(self.period, self.tick)

    def on_lidar(self, m: msgs.lidar_t) -> None:
        self.scan = m

    def on_status(self, m: msgs.slam_status_t) -> None:
        if m.converged and not self.converged:
            self.converged, self.converged_utime = True, m.utime

    def command(self, utime: int, v: float, w: float) -> None:
        c = msgs.mbot_motor_command_t()
        c.utime, c.trans_v, c.angular_v = utime, v, w
        self.publish(channels.MBOT_MOTOR_COMMAND, c)

    def tick(self, utime: int) -> None:
        if self.converged:
            self.command(utime, 0.0, 0.0)
        elif self.turned < 2 * math.pi:
            self.turned += self.turn_speed * self.period
            self.command(utime, 0.0, self.turn_speed)
        elif self.scan is not None and self.scan.num_ranges > 0:
            v, w = wander_command(self.scan.ranges, lidar_ccw_angles(self.scan.thetas), self.params)
            self.command(utime, v, w)
