"""Speed step tests (the lab's ``plot_step``): a body-speed step, and what the robot did.

Publishes ``MBOT_MOTOR_COMMAND`` every 0.05 s: zero for ``before_s``, then ``(trans_v,
angular_v)`` for ``hold_s``, then zero for ``after_s``. Records the body speeds measured from
``MBOT_ENCODERS``, the firmware's set-points and duties from ``MBOT_WHEEL_SPEEDS`` (botlab's own
channel; absent on a lab MBot), and the poses on ``ODOMETRY`` and ``TRUE_POSE`` (simulator).
"""

from __future__ import annotations

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.encoder_speed import EncoderSpeed
from botlab.control.step_response import StepResponse, step_response
from botlab.control.velocity_controller import body_speeds
from botlab.messages import channels
from botlab.runtime.node import Node

PERIOD_S = 0.05


class StepTestNode(Node):
    name = "step_test"

    def __init__(self, config: Config, trans_v: float, angular_v: float, before_s: float = 0.5,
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

    def response(self) -> StepResponse:
        """Figures of the measured forward speed (a forward step) or turn rate (a turn step)."""
        speed = self.arrays()["speed"]
        if len(speed) < 3:
            raise ValueError("no encoder data")
        forward = self.trans_v != 0.0
        # An encoder interval's mean speed belongs to its middle: shift by half the interval.
        t = speed[:, 0] - 0.5 * np.median(np.diff(speed[:, 0]))
        return step_response(t, speed[:, 1] if forward else speed[:, 2],
                             self.trans_v if forward else self.angular_v,
                             self.before_s, self.before_s + self.hold_s)
