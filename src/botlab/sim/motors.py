"""The MBot's gear motors as the simulator drives them: duty cycle in, wheel speed out.

Each motor has, per direction, a dead band (the largest duty at which the loaded wheel does not
turn) and a slope above it (wheel RPM per unit duty), the shape of the lab's measured tables
``calibrationMotor{1,3}.txt`` (no motion below about 0.1 duty, then a nearly linear rise to
about 250 RPM at full duty). The wheel follows that steady-state speed with a first-order lag
(``sim.motor_time_constant``), scaled by a load factor (``1 - sim.motor_load``) and by a slowly
varying multiplicative noise (an Ornstein-Uhlenbeck process of standard deviation
``sim.motor_noise`` and correlation time ``sim.motor_noise_time``). The driver's duty reaches the
wheel through the motor's mounting polarity (``robot.*_motor_polarity``: the right motor is
mounted mirrored), so positive wheel speed always means the robot's forward.

A weak wheel (``sim.weak_wheel``) turns at ``sim.weak_wheel_factor`` of its speed for a duty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from numba import njit

from botlab.config import Config

RPM_TO_RAD_S = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class MotorModel:
    """One wheel's motor: polarity, and per direction the dead band (duty) and slope
    (wheel rad/s per unit duty above the dead band), load and weakness folded into ``gain``."""

    polarity: float
    dead_band_forward: float
    dead_band_backward: float
    slope_forward: float
    slope_backward: float
    gain: float

    @classmethod
    def from_config(cls, config: Config, side: str) -> "MotorModel":
        s = config.sim
        weak = s.weak_wheel_factor if s.weak_wheel == side else 1.0
        return cls(
            polarity=float(getattr(config.robot, f"{side}_motor_polarity")),
            dead_band_forward=getattr(s, f"{side}_dead_band_forward"),
            dead_band_backward=getattr(s, f"{side}_dead_band_backward"),
            slope_forward=getattr(s, f"{side}_slope_forward") * RPM_TO_RAD_S,
            slope_backward=getattr(s, f"{side}_slope_backward") * RPM_TO_RAD_S,
            gain=(1.0 - s.motor_load) * weak,
        )

    def params(self) -> tuple[float, float, float, float, float, float]:
        return (self.polarity, self.dead_band_forward, self.dead_band_backward,
                self.slope_forward, self.slope_backward, self.gain)

    def steady_speed(self, duty: float) -> float:
        """Loaded steady-state wheel speed (rad/s, positive forward) for a driver duty."""
        return steady_speed(duty, *self.params())


@njit(cache=True)
def steady_speed(duty, polarity, db_forward, db_backward, slope_forward, slope_backward, gain):
    """Wheel rad/s (positive forward) the motor settles at for a driver duty in [-1, 1]."""
    u = min(1.0, max(-1.0, duty)) * polarity
    if u > db_forward:
        return gain * slope_forward * (u - db_forward)
    if u < -db_backward:
        return -gain * slope_backward * (-u - db_backward)
    return 0.0


@njit(cache=True)
def first_order(value, target, alpha):
    """One step of a first-order lag: ``alpha = 1 - exp(-h / tau)``."""
    return value + (target - value) * alpha
