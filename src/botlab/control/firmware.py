"""The MBot firmware loop: encoders and gyro in, motor duties out, odometry kept on the way.

One :meth:`Firmware.step` per control period (``wheel_controller.rate_hz``), as the robot's
firmware does in its timer interrupt:

1. encoder deltas (ticks times ``robot.*_encoder_polarity``, so forward is positive) -> wheel
   travel (m) and speed (m/s);
2. odometry, or gyrodometry with the IMU's z rate (:mod:`botlab.control.odometry`);
3. the latest ``MBOT_MOTOR_COMMAND`` -> wheel set-points (:mod:`botlab.control.velocity_controller`);
4. per-wheel feed-forward + PID (:mod:`botlab.control.wheel_controller`) -> duty, or, in
   calibration mode, the raw duties of the latest ``MBOT_MOTOR_PWM``;
5. ``robot.*_motor_polarity`` applied to the duties sent to the motor driver.

Nothing that is not finite reaches the motors: a NaN or infinite motor command or duty stops
the wheels, a NaN odometry reset is ignored, and a duty that came out non-finite is sent as 0.

The simulator runs this class as the simulated robot's firmware; a real MBot runs its own.
"""

from __future__ import annotations

import math
from pathlib import Path

from botlab.config import Config
from botlab.control.calibration import MotorCalibration, load_calibration
from botlab.control.odometry import Odometry, wheel_travel
from botlab.control.velocity_controller import VelocityController, body_speeds
from botlab.control.wheel_controller import WheelController, clamp


class Firmware:
    """Wheel control and odometry of one MBot, stepped by its caller with sensor readings."""

    def __init__(self, config: Config, calibration: MotorCalibration | str | Path | None = None) -> None:
        """``calibration``: a :class:`MotorCalibration`, a calibration file, or None for
        ``wheel_controller.calibration_file`` (empty: the packaged default)."""
        self.config = config
        if not isinstance(calibration, MotorCalibration):
            calibration = load_calibration(calibration or config.wheel_controller.calibration_file or None)
        self.calibration = calibration
        robot = config.robot
        self.odometry = Odometry(config.odometry, robot.wheel_base)
        self.velocity = VelocityController(config.velocity_controller, robot.wheel_base)
        self.left = WheelController(config.wheel_controller, lambda s: calibration.feedforward("left", s))
        self.right = WheelController(config.wheel_controller, lambda s: calibration.feedforward("right", s))
        self._pwm: tuple[float, float] | None = None
        self._pwm_utime = 0
        self._last: tuple[int, int, int] | None = None  # utime, left ticks, right ticks
        self.wheel_state: dict[str, float] = dict.fromkeys(
            ("left_setpoint", "right_setpoint", "left_speed", "right_speed", "left_pwm", "right_pwm"), 0.0)

    @property
    def calibration_steps(self) -> int:
        """Firmware periods a robot must stand at power-up before gyrodometry starts: the
        standstill wait, then the gyro bias's first samples (0 without gyrodometry)."""
        c = self.config.odometry
        return c.standstill_steps + c.gyro_bias_min_samples + 1 if c.use_gyrodometry else 0

    @property
    def pose(self) -> tuple[float, float, float]:
        """Odometry pose (x m, y m, theta rad), gyrodometry when enabled."""
        return self.odometry.pose

    def on_motor_command(self, trans_v: float, angular_v: float, utime: int) -> None:
        """``MBOT_MOTOR_COMMAND`` received at ``utime``: leaves calibration mode."""
        self._pwm = None
        self.velocity.set_command(trans_v, angular_v, utime)

    def on_pwm_command(self, left: float, right: float, utime: int) -> None:
        """``MBOT_MOTOR_PWM``: raw duties in [-1, 1], positive forward, bypassing the controllers
        until a motor command arrives or ``velocity_controller.command_timeout`` passes; duties
        that are not finite stop the wheels."""
        if not (math.isfinite(left) and math.isfinite(right)):
            self.on_motor_command(0.0, 0.0, utime)
            return
        self._pwm = (clamp(float(left), 1.0), clamp(float(right), 1.0))
        self._pwm_utime = int(utime)

    def on_reset_odometry(self, x: float, y: float, theta: float) -> None:
        """``RESET_ODOMETRY``: the odometry pose becomes (x, y, theta); ignored unless finite."""
        if all(map(math.isfinite, (x, y, theta))):
            self.odometry.reset(x, y, theta)

    def step(self, utime: int, left_ticks: int, right_ticks: int, gyro_z: float) -> tuple[float, float]:
        """One firmware period: cumulative encoder ticks as on ``MBOT_ENCODERS``, gyro z rate (rad/s)
        as on ``MBOT_IMU``; returns the (left, right) duties for the motor driver, polarity applied."""
        robot = self.config.robot
        if self._last is None or utime <= self._last[0]:
            dt, ds_l, ds_r = 0.0, 0.0, 0.0
        else:
            dt = (utime - self._last[0]) * 1e-6
            ds_l, ds_r = wheel_travel(left_ticks - self._last[1], right_ticks - self._last[2], robot)
        self._last = (int(utime), int(left_ticks), int(right_ticks))
        if dt <= 0:
            return self._output(self.wheel_state["left_pwm"], self.wheel_state["right_pwm"])
        self.odometry.update(ds_l, ds_r, gyro_z, dt)
        speed_l, speed_r = ds_l / dt, ds_r / dt
        if self._pwm is not None and utime - self._pwm_utime > self.config.velocity_controller.command_timeout * 1e6:
            self._pwm = None
        if self._pwm is not None:
            set_l = set_r = 0.0
            duty_l, duty_r = self._pwm
            self.left.reset()
            self.right.reset()
        else:
            set_l, set_r = self.velocity.step(utime, dt, body_speeds(speed_l, speed_r, robot.wheel_base))
            duty_l = self.left.step(set_l, speed_l, dt)
            duty_r = self.right.step(set_r, speed_r, dt)
        self.wheel_state = {"left_setpoint": set_l, "right_setpoint": set_r,
                            "left_speed": speed_l, "right_speed": speed_r,
                            "left_pwm": duty_l, "right_pwm": duty_r}
        return self._output(duty_l, duty_r)

    def _output(self, duty_l: float, duty_r: float) -> tuple[float, float]:
        robot = self.config.robot
        if not (math.isfinite(duty_l) and math.isfinite(duty_r)):
            duty_l = duty_r = 0.0
            self.left.reset()
            self.right.reset()
        return duty_l * robot.left_motor_polarity, duty_r * robot.right_motor_polarity
