"""Odometry for the lab's 2017 Maebot logs: ``MAEBOT_ENCODERS`` (encoder totals) -> ``ODOMETRY``
with the lab's odometry equations and the Maebot's geometry (its team's code)."""

from __future__ import annotations

import mbot_lcm_msgs as msgs
from botlab.control.odometry import odometry_step
from botlab.messages import channels, pose_msg
from botlab.runtime.node import Node

# Wheel base (m), and wheel circumference / ticks per wheel turn (m per tick).
MAEBOT_WHEEL_BASE = 0.08
MAEBOT_METERS_PER_TICK = 0.100528 / 1200


class MaebotOdometry(Node):
    """MAEBOT_ENCODERS (encoder totals) -> ODOMETRY, starting at (0, 0, 0)."""

    name = "maebot_odometry"

    def __init__(self, wheel_base: float = MAEBOT_WHEEL_BASE,
                 meters_per_tick: float = MAEBOT_METERS_PER_TICK) -> None:
        super().__init__()
        self.wheel_base, self.meters_per_tick = wheel_base, meters_per_tick
        self.pose = (0.0, 0.0, 0.0)
        self._last: tuple[int, int] | None = None
        self.subscribe(channels.MAEBOT_ENCODERS, msgs.maebot_encoder_t, self._on_encoders)

    def _on_encoders(self, msg) -> None:
        ticks = (msg.left_ticks_total, msg.right_ticks_total)
        if self._last is not None:
            dl = (ticks[0] - self._last[0]) * self.meters_per_tick
            dr = (ticks[1] - self._last[1]) * self.meters_per_tick
            self.pose = odometry_step(*self.pose, dl, dr, self.wheel_base)
        self._last = ticks
        self.publish(channels.ODOMETRY, pose_msg(msg.utime, *self.pose, t=msgs.odometry_t))
