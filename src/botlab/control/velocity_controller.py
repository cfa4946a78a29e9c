"""Robot-frame velocity controller: ``MBOT_MOTOR_COMMAND`` (v, w) -> wheel-speed set-points.

Differential drive with wheel base ``b`` (m): ``v = (vR + vL) / 2``, ``w = (vR - vL) / b``, so
``vL = v - w b / 2`` and ``vR = v + w b / 2``. The command is clamped to the limits, smoothed
by a moving average over the last ``moving_average_length`` firmware steps, and optionally
corrected by a PID on the measured forward and turn speeds (body-frame PID, as the lab's
``mbot_firmware`` offered). A command older than ``command_timeout`` seconds stops the wheels,
and so does a command that is not finite (NaN or infinite): it never becomes wheel motion.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from botlab.config import VelocityControllerConfig
from botlab.control.wheel_controller import clamp


def wheel_setpoints(v: float, w: float, wheel_base: float) -> tuple[float, float]:
    """Left and right wheel speeds (m/s) for body speeds ``v`` (m/s) and ``w`` (rad/s)."""
    half = 0.5 * w * wheel_base
    return v - half, v + half


def body_speeds(v_left: float, v_right: float, wheel_base: float) -> tuple[float, float]:
    """Body forward speed (m/s) and turn rate (rad/s) from wheel speeds (m/s)."""
    return 0.5 * (v_right + v_left), (v_right - v_left) / wheel_base


@dataclass
class _Pid:
    kp: float
    ki: float
    kd: float
    limit: float
    integrator: float = 0.0
    error: float | None = None

    def step(self, error: float, dt: float) -> float:
        self.integrator = clamp(self.integrator + self.ki * error * dt, self.limit)
        d = self.kd * (error - self.error) / dt if self.error is not None and dt > 0 else 0.0
        self.error = error
        return self.kp * error + self.integrator + d

    def reset(self) -> None:
        self.integrator, self.error = 0.0, None


class VelocityController:
    """Turns the latest body-speed command into wheel set-points each firmware step."""

    def __init__(self, config: VelocityControllerConfig, wheel_base: float) -> None:
        self.config = config
        self.wheel_base = wheel_base
        self.command = (0.0, 0.0)
        self.command_utime: int | None = None
        n = config.moving_average_length
        self._v: deque[float] = deque([0.0] * n, maxlen=n)
        self._w: deque[float] = deque([0.0] * n, maxlen=n)
        lim = config.body_integrator_limit
        self._forward = _Pid(config.forward_kp, config.forward_ki, config.forward_kd, lim)
        self._turn = _Pid(config.turn_kp, config.turn_ki, config.turn_kd, lim)

    def set_command(self, trans_v: float, angular_v: float, utime: int) -> None:
        """A new body-speed command (m/s, rad/s) received at ``utime`` (us); one that is not
        finite is a stop."""
        c = self.config
        if not (math.isfinite(trans_v) and math.isfinite(angular_v)):
            trans_v = angular_v = 0.0
        self.command = (clamp(float(trans_v), c.max_forward_speed), clamp(float(angular_v), c.max_turn_speed))
        self.command_utime = int(utime)

    def stale(self, utime: int) -> bool:
        return self.command_utime is None or utime - self.command_utime > self.config.command_timeout * 1e6

    def step(self, utime: int, dt: float, measured: tuple[float, float] | None = None) -> tuple[float, float]:
        """Wheel set-points (m/s) at ``utime``; ``measured`` = (v, w) for the body PID."""
        c = self.config
        v_cmd, w_cmd = (0.0, 0.0) if self.stale(utime) else self.command
        self._v.append(v_cmd)
        self._w.append(w_cmd)
        v = sum(self._v) / len(self._v)
        w = sum(self._w) / len(self._w)
        if v_cmd == 0.0 and w_cmd == 0.0 and not any(self._v) and not any(self._w):
            self._forward.reset()
            self._turn.reset()
            return 0.0, 0.0
        if c.use_body_pid and measured is not None:
            v += self._forward.step(v - measured[0], dt)
            w += self._turn.step(w - measured[1], dt)
        v = clamp(v, c.max_forward_speed)
        w = clamp(w, c.max_turn_speed)
        return wheel_setpoints(v, w, self.wheel_base)
