"""Wheel slip detection: the heading change the wheels report against the gyro's.

A wheel that slips turns without carrying the robot, so the heading change from the wheel
travels, ``(ds_right - ds_left) / wheel_base``, leaves the gyro's ``gyro_z dt`` (Borenstein and
Feng's gyrodometry test, ICRA 1996, summed over a short window instead of judged per step: one
firmware step's disagreement is within the gyro's noise). The robot is slipping while the two
disagree by more than ``slip_threshold`` rad over the last ``slip_window`` s, and counts as
slipping for ``slip_hold`` s after.
"""

from __future__ import annotations

from collections import deque


class SlipDetector:
    """Feed encoder travels and gyro rates as they come; ask :meth:`slipping` at time ``utime``."""

    def __init__(self, wheel_base: float, threshold: float, window: float, hold: float) -> None:
        self.wheel_base = wheel_base
        self.threshold = threshold
        self.window_us = int(window * 1e6)
        self.hold_us = int(hold * 1e6)
        self.detections = 0           # slips detected (each a run of slipping steps)
        self._gyro: float | None = None
        self._last_utime: int | None = None
        self._steps: deque[tuple[int, float]] = deque()  # (utime, wheel minus gyro heading change)
        self._sum = 0.0
        self._slip_utime: int | None = None

    def on_gyro(self, rate: float) -> None:
        """The latest gyro z rate (rad/s)."""
        self._gyro = rate

    def on_wheels(self, utime: int, ds_left: float, ds_right: float) -> bool:
        """One encoder step: wheel travels (m) since the last one; returns whether slipping."""
        last, self._last_utime = self._last_utime, utime
        if last is None or self._gyro is None or utime <= last:
            return self.slipping(utime)
        dt = (utime - last) * 1e-6
        step = (ds_right - ds_left) / self.wheel_base - self._gyro * dt
        self._steps.append((utime, step))
        self._sum += step
        while self._steps and self._steps[0][0] <= utime - self.window_us:
            self._sum -= self._steps.popleft()[1]
        if abs(self._sum) > self.threshold:
            if not self.slipping(utime):
                self.detections += 1
            self._slip_utime = utime
        return self.slipping(utime)

    def slipping(self, utime: int) -> bool:
        return self._slip_utime is not None and utime - self._slip_utime <= self.hold_us
