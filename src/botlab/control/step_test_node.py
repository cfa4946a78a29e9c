"""Speed step tests (the lab's ``plot_step``): a body-speed step, and what the robot did.

Publishes ``MBOT_MOTOR_COMMAND`` every 0.05 s: zero for ``before_s`` (long enough for the
firmware to estimate its gyro bias), then ``(trans_v,
angular_v)`` for ``hold_s``, then zero for ``after_s``. Records the body speeds measured from
``MBOT_ENCODERS``, the firmware's set-points and duties from ``MBOT_WHEEL_SPEEDS`` (botlab's own
channel; absent on a lab MBot), and the poses on ``ODOMETRY`` and ``TRUE_POSE`` (simulator).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.encoder_speed import EncoderSpeed
from botlab.control.step_response import StepResponse, step_response
from botlab.control.velocity_controller import body_speeds
from botlab.messages import channels
from botlab.geometry import wrap_angle
from botlab.runtime.node import Node


def step_config(config: Config, forward: bool, value: float) -> Config:
    """The simulated robot's configuration for a step of ``value`` (m/s forward, else rad/s):
    the velocity controller's limits raised to the step's size."""
    vc = config.velocity_controller
    return config.replace(velocity_controller={
        "max_forward_speed": max(vc.max_forward_speed, abs(value) if forward else 0.0),
        "max_turn_speed": max(vc.max_turn_speed, 0.0 if forward else abs(value))})

PERIOD_S = 0.05


def speeds_from_poses(pose: np.ndarray) -> np.ndarray:
    """Rows (t s, v m/s, w rad/s) from pose rows (t s, x, y, theta): each interval's mean
    forward speed in the robot frame and turn rate, placed at the interval's middle."""
    if len(pose) < 3:
        return np.zeros((0, 3))
    dt = np.diff(pose[:, 0])
    dx, dy = np.diff(pose[:, 1]), np.diff(pose[:, 2])
    th = pose[:-1, 3]
    v = (dx * np.cos(th) + dy * np.sin(th)) / dt
    w = wrap_angle(np.diff(pose[:, 3])) / dt
    return np.column_stack([pose[1:, 0] - 0.5 * dt, v, w])


class StepTestNode(Node):
    name = "step_test"

    def __init__(self, config: Config, trans_v: float, angular_v: float, before_s: float = 1.5,
                 hold_s: float = 2.0, after_s: float = 1.0) -> None:
        super().__init__()
        self.config = config
        self.trans_v, self.angular_v = float(trans_v), float(angular_v)
        self.before_s, self.hold_s, self.after_s = before_s, hold_s, after_s
        self.done = False
        self._t0: int | None = None
        self._speed = EncoderSpeed(config.robot)
        self.series: dict[str, list] = {k: [] for k in ("command", "speed", "wheels", "odometry", "true_pose")}
        self.subscribe(channels.MBOT_ENCODERS, msgs.mbot_encoder_t, self._on_encoders)
        self.subscribe(channels.MBOT_WHEEL_SPEEDS, msgs.mbot_wheel_speeds_t, self._on_wheels)
        self.subscribe(channels.ODOMETRY, msgs.odometry_t, lambda m: self._on_pose("odometry", m))
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, lambda m: self._on_pose("true_pose", m))
        self.every(PERIOD_S, self._tick)

    @property
    def duration_s(self) -> float:
        return self.before_s + self.hold_s + self.after_s

    def _t(self) -> float:
        return (self.now() - self._t0) * 1e-6 if self._t0 is not None else 0.0

    def start(self, utime: int) -> None:
        self._t0 = utime

    def _tick(self, utime: int) -> None:
        if self.done:
            return
        t = self._t()
        on = self.before_s <= t < self.before_s + self.hold_s
        m = msgs.mbot_motor_command_t()
        m.utime = utime
        m.trans_v, m.angular_v = (self.trans_v, self.angular_v) if on else (0.0, 0.0)
        self.publish(channels.MBOT_MOTOR_COMMAND, m)
        self.series["command"].append((t, m.trans_v, m.angular_v))
        if t >= self.duration_s:
            self.done = True

    def _on_encoders(self, msg) -> None:
        got = self._speed.update(msg.utime, msg.leftticks, msg.rightticks)
        if got is not None and not self.done:
            dt, dl, dr = got
            v, w = body_speeds(dl / dt, dr / dt, self.config.robot.wheel_base)
            self.series["speed"].append((self._t(), v, w, dl / dt, dr / dt))

    def _on_wheels(self, m) -> None:
        if not self.done:
            self.series["wheels"].append((self._t(), m.left_setpoint, m.right_setpoint, m.left_speed,
                                          m.right_speed, m.left_pwm, m.right_pwm))

    def _on_pose(self, key: str, m) -> None:
        if not self.done:
            self.series[key].append((self._t(), m.x, m.y, m.theta))

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.array(v, dtype=float).reshape(len(v), -1) for k, v in self.series.items()}

    def measured_speed(self, source: str = "encoders") -> np.ndarray:
        """Rows (t s, v m/s, w rad/s): from the encoders, or (simulation) from ``TRUE_POSE``
        differences, which carry no tick quantization. Each interval's mean speed is placed at
        the interval's middle."""
        a = self.arrays()
        if source == "encoders":
            speed = a["speed"]
            if len(speed) < 3:
                return np.zeros((0, 3))
            t = speed[:, 0] - 0.5 * np.diff(speed[:, 0], prepend=2 * speed[0, 0] - speed[1, 0])
            return np.column_stack([t, speed[:, 1], speed[:, 2]])
        return speeds_from_poses(a["true_pose"])

    def response(self, source: str = "encoders", smooth: int = 3) -> StepResponse:
        """Figures of the measured forward speed (a forward step) or turn rate (a turn step).

        The encoders count whole ticks: at 50 Hz one tick of one wheel is 8.5 mm/s of wheel speed
        (0.055 rad/s of turn), so the overshoot and the steady-state figures are taken on the
        speed averaged over ``smooth`` intervals (centred, so a ramp keeps its timing); the rise
        time is taken on the raw samples."""
        m = self.measured_speed(source)
        if len(m) < 3:
            raise ValueError(f"no {source} data")
        forward = self.trans_v != 0.0
        col = 1 if forward else 2
        target = self.trans_v if forward else self.angular_v
        t_end = self.before_s + self.hold_s
        raw = step_response(m[:, 0], m[:, col], target, self.before_s, t_end)
        if smooth <= 1:
            return raw
        y = np.convolve(m[:, col], np.ones(smooth) / smooth, mode="same")
        avg = step_response(m[:, 0], y, target, self.before_s, t_end)
        return replace(avg, rise_time=raw.rise_time)
