"""The simulated MBot as an environment: ``reset(seed=...)``, then ``step(left, right)`` per
firmware period, in simulated time (the shape of Gymnasium's API, without rewards).

One step takes the motor driver's duties (what the firmware sends, motor polarity applied) and
advances ``1 / sim.firmware_rate_hz`` s: ``sim.physics_rate_hz`` sub-steps of motors, traction,
drive and collision, then the IMU and encoder readings, then every lidar ray due in the period,
each cast from the pose it was taken at; all in one Numba kernel call. It returns a
:class:`SimReading`: what the firmware reads (encoder counters, gyro, accelerometer), the finished
lidar scan if a turn ended, and the ground truth (pose, collisions).

All randomness comes from one ``np.random.Generator`` seeded by :meth:`Sim.reset`, drawn in
blocks (:mod:`botlab.sim.noise`) and used in a fixed order, so a seed gives the same run,
reading for reading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from botlab.config import Config, ConfigError
from botlab.sim import lidar
from botlab.sim.lidar import LidarScan
from botlab.sim.motors import MotorModel, first_order, steady_speed
from botlab.sim.noise import RandomStream, normal, ou_step, uniform
from botlab.geometry import wrap, wrap_angle
from botlab.sim.robot import arc_step, move_disc
from botlab.sim.sensors import GRAVITY, counts_per_radian, encoder_reading, glitch_step, gyro_z
from botlab.sim.world import World, disc_is_free

# state vector
(S_X, S_Y, S_TH, S_WL, S_WR, S_NL, S_NR, S_GL, S_GR, S_SLIP_L, S_SLIP_R, S_CL, S_CR,
 S_GLITCH_L, S_GLITCH_R, S_ROT_L, S_ROT_R, S_DRIFT, S_YAW, S_V, S_TOUCH, S_COLLISIONS,
 S_GYRO_X, S_GYRO_Y, S_GYRO_Z, S_ACC_X, S_ACC_Y, S_ACC_Z, S_TICKS_L, S_TICKS_R) = range(30)
STATE_SIZE = 30

# parameter vector (the left motor's six, then the right's, then the rest)
(P_L_POL, P_L_DBF, P_L_DBB, P_L_KF, P_L_KB, P_L_GAIN,
 P_R_POL, P_R_DBF, P_R_DBB, P_R_KF, P_R_KB, P_R_GAIN,
 P_TAU, P_MOTOR_NOISE, P_MOTOR_NOISE_TIME, P_RADIUS_L, P_RADIUS_R, P_BASE, P_BODY_RADIUS,
 P_TRACTION_NOISE, P_TRACTION_TIME, P_TRACTION_L, P_TRACTION_R, P_SLIP_RATE, P_SLIP_FRACTION,
 P_SLIP_DURATION, P_COUNTS_PER_RAD, P_GLITCH_P, P_GLITCH_TICKS, P_GYRO_BIAS, P_GYRO_NOISE,
 P_GYRO_DRIFT, P_ACCEL_NOISE, P_ENC_POL_L, P_ENC_POL_R) = range(35)
PARAM_SIZE = 35

CONTACT_MARGIN = 0.005  # m from a wall within which a contact lasts


@dataclass(frozen=True, slots=True)
class SimReading:
    """What one step produced: the robot's sensors as its firmware reads them, and the truth.

    ``left_ticks`` / ``right_ticks``: cumulative encoder counters as on ``MBOT_ENCODERS`` (robot
    encoder polarity); ``gyro`` rad/s and ``accel`` m/s^2 body frame as on ``MBOT_IMU``; ``yaw``
    the IMU's integrated heading (rad); ``scan`` the lidar turn that ended in this step, if any.
    Truth: ``pose`` (x, y, theta) of the axle centre, ``wheel_speeds`` rim speeds (m/s, positive
    forward), ``collisions`` contacts so far, ``touching`` whether the robot is in contact: a wall
    stopped it and it has not yet backed off by :data:`CONTACT_MARGIN`.
    """

    utime: int
    left_ticks: int
    right_ticks: int
    gyro: tuple[float, float, float]
    accel: tuple[float, float, float]
    yaw: float
    pose: tuple[float, float, float]
    wheel_speeds: tuple[float, float]
    collisions: int
    touching: bool
    scan: LidarScan | None


def _params(config: Config) -> np.ndarray:
    s, robot = config.sim, config.robot
    p = np.zeros(PARAM_SIZE)
    p[P_L_POL:P_L_GAIN + 1] = MotorModel.from_config(config, "left").params()
    p[P_R_POL:P_R_GAIN + 1] = MotorModel.from_config(config, "right").params()
    p[P_TAU] = s.motor_time_constant
    p[P_MOTOR_NOISE] = s.motor_noise
    p[P_MOTOR_NOISE_TIME] = s.motor_noise_time
    p[P_RADIUS_L] = robot.wheel_diameter * s.wheel_diameter_scale_left / 2
    p[P_RADIUS_R] = robot.wheel_diameter * s.wheel_diameter_scale_right / 2
    p[P_BASE] = s.wheel_base_true
    p[P_BODY_RADIUS] = robot.radius
    p[P_TRACTION_NOISE] = s.traction_noise
    p[P_TRACTION_TIME] = s.traction_noise_time
    p[P_TRACTION_L] = s.weak_wheel_traction if s.weak_wheel == "left" else 1.0
    p[P_TRACTION_R] = s.weak_wheel_traction if s.weak_wheel == "right" else 1.0
    p[P_SLIP_RATE] = s.slip_probability
    p[P_SLIP_FRACTION] = s.slip_fraction
    p[P_SLIP_DURATION] = s.slip_duration
    p[P_COUNTS_PER_RAD] = counts_per_radian(robot.gear_ratio, robot.encoder_resolution)
    p[P_GLITCH_P] = s.encoder_glitch_probability
    p[P_GLITCH_TICKS] = s.encoder_glitch_ticks
    p[P_GYRO_BIAS] = s.gyro_bias
    p[P_GYRO_NOISE] = s.gyro_noise
    p[P_GYRO_DRIFT] = s.gyro_drift
    p[P_ACCEL_NOISE] = s.accel_noise
    p[P_ENC_POL_L] = robot.left_encoder_polarity
    p[P_ENC_POL_R] = robot.right_encoder_polarity
    return p


@njit(cache=True)
def _slip(remaining, rate, duration, h, uniforms, cursor):
    """Seconds of slip left on a wheel after a sub-step (slips start at ``rate`` per second)."""
    if remaining > 0.0:
        return remaining - h
    if rate > 0.0 and uniform(uniforms, cursor) < rate * h:
        return duration
    return 0.0


@njit(cache=True)
def _advance(s, p, duty_l, duty_r, span, world, noise, lid):
    """One firmware period (:class:`~botlab.sim.lidar.Span`) of physics, sensors and lidar in
    ``world`` (:class:`~botlab.sim.world.WorldArrays`); updates the state ``s`` and the lidar."""
    t0, t1, h, hist = span.t0, span.t1, span.h, span.hist
    n_sub = hist.shape[0] - 1
    rn, ru, cur = noise.normals, noise.uniforms, noise.cursor
    alpha = 1.0 - math.exp(-h / p[P_TAU]) if p[P_TAU] > 0.0 else 1.0
    s[S_TH] = wrap(s[S_TH])
    x, y, th = s[S_X], s[S_Y], s[S_TH]
    th_start, v_start = th, s[S_V]
    hist[0, 0], hist[0, 1], hist[0, 2] = x, y, th
    for j in range(n_sub):
        if p[P_MOTOR_NOISE] > 0.0:
            s[S_NL] = ou_step(s[S_NL], p[P_MOTOR_NOISE], p[P_MOTOR_NOISE_TIME], h, normal(rn, cur))
            s[S_NR] = ou_step(s[S_NR], p[P_MOTOR_NOISE], p[P_MOTOR_NOISE_TIME], h, normal(rn, cur))
        target_l = steady_speed(duty_l, p[P_L_POL], p[P_L_DBF], p[P_L_DBB], p[P_L_KF], p[P_L_KB], p[P_L_GAIN])
        target_r = steady_speed(duty_r, p[P_R_POL], p[P_R_DBF], p[P_R_DBB], p[P_R_KF], p[P_R_KB], p[P_R_GAIN])
        s[S_WL] = first_order(s[S_WL], target_l * (1.0 + s[S_NL]), alpha)
        s[S_WR] = first_order(s[S_WR], target_r * (1.0 + s[S_NR]), alpha)
        s[S_ROT_L] += s[S_WL] * h
        s[S_ROT_R] += s[S_WR] * h
        s[S_CL] += s[S_WL] * h * p[P_COUNTS_PER_RAD]
        s[S_CR] += s[S_WR] * h * p[P_COUNTS_PER_RAD]
        if p[P_TRACTION_NOISE] > 0.0:
            s[S_GL] = ou_step(s[S_GL], p[P_TRACTION_NOISE], p[P_TRACTION_TIME], h, normal(rn, cur))
            s[S_GR] = ou_step(s[S_GR], p[P_TRACTION_NOISE], p[P_TRACTION_TIME], h, normal(rn, cur))
        s[S_SLIP_L] = _slip(s[S_SLIP_L], p[P_SLIP_RATE], p[P_SLIP_DURATION], h, ru, cur)
        s[S_SLIP_R] = _slip(s[S_SLIP_R], p[P_SLIP_RATE], p[P_SLIP_DURATION], h, ru, cur)
        grip_l = (1.0 + s[S_GL]) * p[P_TRACTION_L] * (1.0 - p[P_SLIP_FRACTION] if s[S_SLIP_L] > 0.0 else 1.0)
        grip_r = (1.0 + s[S_GR]) * p[P_TRACTION_R] * (1.0 - p[P_SLIP_FRACTION] if s[S_SLIP_R] > 0.0 else 1.0)
        v_l = s[S_WL] * p[P_RADIUS_L] * grip_l
        v_r = s[S_WR] * p[P_RADIUS_R] * grip_r
        v = 0.5 * (v_l + v_r)
        nx, ny, nth = arc_step(x, y, th, v, (v_r - v_l) / p[P_BASE], h)
        x2, y2, blocked = move_disc(world, p[P_BODY_RADIUS], x, y, nx, ny)
        if blocked:
            if s[S_TOUCH] == 0.0:
                s[S_COLLISIONS] += 1.0
            s[S_TOUCH] = 1.0
        elif s[S_TOUCH] != 0.0 and disc_is_free(world, x2, y2, p[P_BODY_RADIUS] + CONTACT_MARGIN):
            s[S_TOUCH] = 0.0   # a contact ends once the robot is clear of the wall, not at a bounce
        moved = math.hypot(x2 - x, y2 - y) / h
        s[S_V] = moved if v >= 0.0 else -moved
        x, y, th = x2, y2, nth
        hist[j + 1, 0], hist[j + 1, 1], hist[j + 1, 2] = x, y, th
    s[S_X], s[S_Y], s[S_TH] = x, y, th
    dt = t1 - t0
    rate = (th - th_start) / dt
    if p[P_GYRO_DRIFT] > 0.0:
        s[S_DRIFT] += p[P_GYRO_DRIFT] * math.sqrt(dt) * normal(rn, cur)
    s[S_GYRO_Z] = gyro_z(rate, p[P_GYRO_BIAS], s[S_DRIFT], p[P_GYRO_NOISE], rn, cur)
    s[S_GYRO_X] = p[P_GYRO_NOISE] * normal(rn, cur)
    s[S_GYRO_Y] = p[P_GYRO_NOISE] * normal(rn, cur)
    s[S_YAW] = wrap(s[S_YAW] + s[S_GYRO_Z] * dt)
    an = p[P_ACCEL_NOISE]
    s[S_ACC_X] = (s[S_V] - v_start) / dt + an * normal(rn, cur)
    s[S_ACC_Y] = s[S_V] * rate + an * normal(rn, cur)
    s[S_ACC_Z] = GRAVITY + an * normal(rn, cur)
    s[S_GLITCH_L] += glitch_step(ru, cur, p[P_GLITCH_P], int(p[P_GLITCH_TICKS]))
    s[S_GLITCH_R] += glitch_step(ru, cur, p[P_GLITCH_P], int(p[P_GLITCH_TICKS]))
    s[S_TICKS_L] = encoder_reading(s[S_CL], s[S_GLITCH_L], p[P_ENC_POL_L])
    s[S_TICKS_R] = encoder_reading(s[S_CR], s[S_GLITCH_R], p[P_ENC_POL_R])
    lidar.sample_rays(lid, world, span, noise)


class Sim:
    """The simulated MBot in ``world``; call :meth:`reset` (done once here) then :meth:`step`."""

    def __init__(self, config: Config, world: World, seed: int | None = 0) -> None:
        if 1.0 / config.sim.firmware_rate_hz > 0.5 * config.lidar.scan_period:
            raise ConfigError("config key sim.firmware_rate_hz: the firmware period must be under half "
                              "of lidar.scan_period (one scan at most per period)")
        self.config = config
        self.world = world
        self.period_us = max(1, round(1e6 / config.sim.firmware_rate_hz))
        self._max_step_us = int(0.5 * config.lidar.scan_period * 1e6)
        self._params = _params(config)
        self._radii = (float(self._params[P_RADIUS_L]), float(self._params[P_RADIUS_R]))
        self._physics_rate = config.sim.physics_rate_hz
        self._hist = np.zeros((2, 3))
        self.reset(seed)

    def reset(self, seed: int | None = None, pose: tuple[float, float, float] | None = None,
              utime: int = 0) -> SimReading:
        """Start over at ``pose`` (default the world's start, moved to the nearest spot where the
        robot fits) at ``utime`` us, standing still, with a generator seeded by ``seed``."""
        self.rng = np.random.default_rng(seed)
        self._noise = RandomStream(self.rng)
        self._params = _params(self.config)   # undoes faults stepped in since
        x, y, theta = self.world.start if pose is None else pose
        x, y = self.world.place(x, y, self.config.robot.radius)
        self._state = np.zeros(STATE_SIZE)
        self._state[S_X], self._state[S_Y], self._state[S_TH] = x, y, wrap(theta)
        self._lidar = lidar.new_lidar(self.config)
        self.start_utime = int(utime)
        self.utime = int(utime)
        return self._reading(None)

    def step(self, left_duty: float, right_duty: float, dt: float | None = None) -> SimReading:
        """Apply driver duties (in [-1, 1], motor polarity applied) for ``dt`` s (default one
        firmware period, rounded to whole microseconds; at most half a lidar turn, so that a step
        ends one turn at most) and read the sensors."""
        dt_us = self.period_us if dt is None else max(1, round(dt * 1e6))
        if dt_us > self._max_step_us:
            raise ValueError(f"step of {dt_us} us: at most {self._max_step_us} us (half a lidar turn)")
        t0 = (self.utime - self.start_utime) * 1e-6
        self.utime += dt_us
        t1 = (self.utime - self.start_utime) * 1e-6
        n_sub = max(1, math.ceil(dt_us * 1e-6 * self._physics_rate - 1e-9))
        if n_sub + 1 > self._hist.shape[0]:
            self._hist = np.zeros((n_sub + 1, 3))
        self._noise.ensure()
        span = lidar.Span(t0, t1, (t1 - t0) / n_sub, self.start_utime, self._hist[:n_sub + 1])
        _advance(self._state, self._params, float(left_duty), float(right_duty), span,
                 self.world.arrays, self._noise.arrays, self._lidar)
        return self._reading(lidar.take_scan(self._lidar, self.start_utime))

    def _reading(self, scan: LidarScan | None) -> SimReading:
        v = self._state.tolist()
        th = v[S_TH]
        return SimReading(
            utime=self.utime,
            left_ticks=int(v[S_TICKS_L]),
            right_ticks=int(v[S_TICKS_R]),
            gyro=(v[S_GYRO_X], v[S_GYRO_Y], v[S_GYRO_Z]),
            accel=(v[S_ACC_X], v[S_ACC_Y], v[S_ACC_Z]),
            yaw=v[S_YAW],
            pose=(v[S_X], v[S_Y], wrap_angle(th)),
            wheel_speeds=(v[S_WL] * self._radii[0], v[S_WR] * self._radii[1]),
            collisions=int(v[S_COLLISIONS]),
            touching=v[S_TOUCH] != 0.0,
            scan=scan,
        )

    def teleport(self, x: float, y: float, theta: float) -> tuple[float, float, float]:
        """Carry the robot to (x, y, theta) (moved to the nearest spot where it fits), as a
        hand lifting it would: the wheels and the sensors know nothing of it (the kidnapped
        robot). Returns the pose it was put down at."""
        x, y = self.world.place(x, y, self.config.robot.radius)
        s = self._state
        s[S_X], s[S_Y], s[S_TH], s[S_TOUCH] = x, y, wrap(theta), 0.0
        return self.pose

    def step_gyro_bias(self, delta: float) -> None:
        """Add ``delta`` rad/s to the gyro's bias from the next step on (a bias step, as after a
        knock or a temperature jump), on top of the drift; :meth:`reset` undoes it."""
        self._params[P_GYRO_BIAS] += float(delta)

    @property
    def gyro_bias(self) -> float:
        """The gyro's present bias (rad/s)."""
        return float(self._params[P_GYRO_BIAS])

    @property
    def pose(self) -> tuple[float, float, float]:
        """True pose (x m, y m, theta rad in (-pi, pi]) of the axle centre."""
        s = self._state
        return float(s[S_X]), float(s[S_Y]), wrap_angle(float(s[S_TH]))

    @property
    def collisions(self) -> int:
        return int(self._state[S_COLLISIONS])

    @property
    def wheel_rotation(self) -> tuple[float, float]:
        """Each wheel's total rotation since reset (rad, positive forward)."""
        return float(self._state[S_ROT_L]), float(self._state[S_ROT_R])

    @property
    def wheel_radii(self) -> tuple[float, float]:
        """The true wheel radii (m)."""
        return self._radii
