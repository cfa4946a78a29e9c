"""Wheel odometry and gyrodometry (the lab's equations; Borenstein and Feng, ICRA 1996).

Per firmware step, from the wheel travels ``dsL``, ``dsR`` (m) and the wheel base ``b`` (m)::

    dtheta = (dsR - dsL) / b
    dd     = (dsR + dsL) / 2
    dx     = dd cos(theta + dtheta/2)
    dy     = dd sin(theta + dtheta/2)

Gyrodometry: with ``dtheta_gyro = (gyro_z - bias) dt``, if ``|dtheta_gyro - dtheta| >
threshold`` the gyro's heading change replaces the odometry's for that step (the wheels
slipped or disagree), else the odometry's is kept (the gyro drifts). A slipping wheel turns
further than it carries the robot, so the step's travel then comes from the wheel that did not
slip, with the other's set to what the gyro's turn leaves it (:func:`traction_corrected`): the
plain mean of the two travels counts the slip as motion. The gyro bias is the mean
of the last ``gyro_bias_samples`` rates read while both wheels stood still (no more than
``standstill_speed`` m of travel a step) for more than ``standstill_steps`` steps; gyrodometry
starts once ``gyro_bias_min_samples`` are in.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from botlab.config import OdometryConfig, RobotConfig
from botlab.geometry import wrap_angle


def wheel_travel(d_left_ticks: int, d_right_ticks: int, robot: RobotConfig) -> tuple[float, float]:
    """Forward-positive wheel travels (m) from encoder tick changes as ``MBOT_ENCODERS`` counts them."""
    k = robot.meters_per_tick
    return d_left_ticks * robot.left_encoder_polarity * k, d_right_ticks * robot.right_encoder_polarity * k


def odometry_step(x: float, y: float, theta: float, ds_left: float, ds_right: float,
                  wheel_base: float, dtheta: float | None = None) -> tuple[float, float, float]:
    """Advance a pose (m, rad) by one step of wheel travel; ``dtheta`` overrides the wheels' turn."""
    if dtheta is None:
        dtheta = (ds_right - ds_left) / wheel_base
    dd = 0.5 * (ds_right + ds_left)
    heading = theta + 0.5 * dtheta
    return x + dd * math.cos(heading), y + dd * math.sin(heading), wrap_angle(theta + dtheta)


TRAVEL_TOLERANCE = 1e-9  # m: rounding in the gyro's turn times the wheel base


def _within(corrected: float, reported: float) -> bool:
    """Whether a wheel that reported ``reported`` m could have carried the robot ``corrected`` m:
    the same direction, no further (traction between 0 and 1), within rounding."""
    return (corrected * reported >= -TRAVEL_TOLERANCE * abs(reported)
            and abs(corrected) <= abs(reported) + TRAVEL_TOLERANCE)


def traction_corrected(ds_left: float, ds_right: float, dtheta: float,
                       wheel_base: float) -> tuple[float, float]:
    """The wheel travels with the slipping wheel's replaced by ``other +- wheel_base dtheta`` (the
    gyro's turn ``dtheta``). Only one of the two replacements can be shorter than what its wheel
    reported; where both or neither are (a turn in place), the travels are kept."""
    right = ds_left + wheel_base * dtheta
    left = ds_right - wheel_base * dtheta
    right_slipped, left_slipped = _within(right, ds_right), _within(left, ds_left)
    if right_slipped and not left_slipped:
        return ds_left, right
    if left_slipped and not right_slipped:
        return left, ds_right
    return ds_left, ds_right


@dataclass
class GyroBias:
    """Mean gyro rate (rad/s) over the last ``samples`` readings taken at standstill; usable
    once ``min_samples`` are in (the estimate's error falls as one over the root of the count)."""

    samples: int
    min_samples: int
    bias: float = 0.0
    count: int = 0

    def __post_init__(self) -> None:
        self._capacity = max(1, self.samples)
        self._window: deque[float] = deque(maxlen=self._capacity)
        self._sum = 0.0

    def add(self, rate: float) -> None:
        if len(self._window) == self._capacity:
            self._sum -= self._window[0]
        self._window.append(rate)
        self._sum += rate
        self.count += 1
        self.bias = self._sum / len(self._window)

    @property
    def ready(self) -> bool:
        return len(self._window) >= min(self.min_samples, self._capacity)


class Odometry:
    """Dead reckoning from wheel travel, optionally fused with the gyro (gyrodometry)."""

    def __init__(self, config: OdometryConfig, wheel_base: float) -> None:
        self.config = config
        self.wheel_base = wheel_base
        self.x = self.y = self.theta = 0.0
        self.gyro_bias = GyroBias(config.gyro_bias_samples, config.gyro_bias_min_samples)
        self.gyro_steps = 0  # steps whose heading change came from the gyro
        self._still_steps = 0

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)

    def reset(self, x: float, y: float, theta: float) -> None:
        self.x, self.y, self.theta = float(x), float(y), wrap_angle(theta)

    def update(self, ds_left: float, ds_right: float, gyro_z: float | None = None,
               dt: float = 0.0) -> tuple[float, float, float]:
        """One step: wheel travels (m), gyro z rate (rad/s, None without an IMU) over ``dt`` s."""
        c = self.config
        dtheta = (ds_right - ds_left) / self.wheel_base
        if gyro_z is not None and dt > 0:
            if abs(ds_left) <= c.standstill_speed and abs(ds_right) <= c.standstill_speed:
                self._still_steps += 1
            else:
                self._still_steps = 0
            # Only a robot still for a while is standing: a slow turn can show no tick in a step.
            if self._still_steps > c.standstill_steps:
                self.gyro_bias.add(gyro_z)
            elif c.use_gyrodometry and self.gyro_bias.ready:
                dtheta_gyro = (gyro_z - self.gyro_bias.bias) * dt
                if abs(dtheta_gyro - dtheta) > c.gyro_threshold:
                    dtheta = dtheta_gyro
                    ds_left, ds_right = traction_corrected(ds_left, ds_right, dtheta, self.wheel_base)
                    self.gyro_steps += 1
        self.x, self.y, self.theta = odometry_step(self.x, self.y, self.theta, ds_left, ds_right,
                                                   self.wheel_base, dtheta)
        return self.pose
