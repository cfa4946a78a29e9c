"""The MBot's encoders and IMU, as the firmware reads them once per control period.

Encoders: each motor shaft's quadrature encoder counts ``robot.encoder_resolution`` per motor
turn, ``robot.gear_ratio`` motor turns per wheel turn, so a wheel turn is
``gear_ratio * encoder_resolution`` ticks. The counters are integers (the floor of the shaft's
turned counts) with the robot's encoder polarity applied (``robot.*_encoder_polarity``: the
mirrored right motor counts down when its wheel turns forward). Optional glitches
(``sim.encoder_glitch_probability`` per reading per encoder) gain or lose up to
``sim.encoder_glitch_ticks`` counts for good, as a noisy encoder line does.

IMU: gyro z is the true yaw rate over the period plus a constant bias (``sim.gyro_bias``), a
random-walk drift (``sim.gyro_drift`` rad/s per sqrt(s)) and white noise (``sim.gyro_noise``);
x and y carry noise only (the floor is flat). The accelerometer reads the body-frame
acceleration (forward: change of speed; left: centripetal ``v * w``; up: gravity) plus white
noise (``sim.accel_noise``). The yaw in ``tb_angles`` is the integrated gyro, as the IMU's
motion processor reports it.
"""

from __future__ import annotations

import math

from numba import njit

from botlab.sim.noise import normal, uniform

GRAVITY = 9.80665  # m/s^2


def counts_per_radian(gear_ratio: float, encoder_resolution: int) -> float:
    """Encoder ticks per radian of wheel rotation."""
    return gear_ratio * encoder_resolution / (2.0 * math.pi)


@njit(cache=True)
def encoder_reading(counts, glitch, polarity):
    """The integer counter the firmware reads: floor of the turned counts plus glitches,
    with polarity."""
    return int(polarity) * (int(math.floor(counts)) + int(glitch))


@njit(cache=True)
def glitch_step(uniforms, cursor, probability, max_ticks):
    """Counts gained (+) or lost (-) by a glitch on this reading (0 most of the time)."""
    if probability <= 0.0 or uniform(uniforms, cursor) >= probability:
        return 0
    n = 1 + int(uniform(uniforms, cursor) * max(1, max_ticks))
    return n if uniform(uniforms, cursor) < 0.5 else -n


@njit(cache=True)
def gyro_z(true_rate, bias, drift, noise, normals, cursor):
    """Measured yaw rate (rad/s): truth + bias + drift + white noise."""
    return true_rate + bias + drift + noise * normal(normals, cursor)
