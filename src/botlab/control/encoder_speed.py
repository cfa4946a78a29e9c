"""Wheel speeds measured from ``MBOT_ENCODERS``, as the tools on the laptop see them.

Each message's cumulative ticks, differenced against the previous message and divided by the
difference of the robot's own ``utime`` stamps, give each wheel's mean speed (m/s, positive
forward) over that interval.
"""

from __future__ import annotations

from botlab.config import RobotConfig
from botlab.control.odometry import wheel_travel


class EncoderSpeed:
    """Turns successive encoder messages into wheel travels (m) and speeds (m/s)."""

    def __init__(self, robot: RobotConfig) -> None:
        self.robot = robot
        self._last: tuple[int, int, int] | None = None

    def update(self, utime: int, left_ticks: int, right_ticks: int) -> tuple[float, float, float] | None:
        """(dt s, left travel m, right travel m) since the previous message; None for the first
        message or a repeated or older stamp."""
        last, self._last = self._last, (int(utime), int(left_ticks), int(right_ticks))
        if last is None or utime <= last[0]:
            return None
        dl, dr = wheel_travel(left_ticks - last[1], right_ticks - last[2], self.robot)
        return (utime - last[0]) * 1e-6, dl, dr
