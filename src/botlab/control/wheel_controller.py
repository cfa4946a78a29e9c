"""The firmware's wheel-speed controller, one per wheel, as the lab built it on ``rc_filter``.

Each step (period ``dt`` s)::

    v_f   = lowpass(v_measured, speed_filter_hz)            # measured wheel speed, m/s
    e     = v_set - v_f
    I     = clamp(I + ki * e * dt, +-integrator_limit)      # saturated: cannot wind up;
                                                            # only while |e| < integrator_band |v_set|
    D     = lowpass(kd * de/dt, d_filter_hz)                # filtered derivative
    u_pid = clamp(kp * e + I + D, +-pid_output_limit)
    u     = feedforward(v_set) + u_pid                      # feed-forward from the calibration
    duty  = clamp(lowpass(u, pwm_filter_hz), +-pwm_limit)

First-order low-pass: ``y += a * (x - y)`` with ``a = dt / (dt + 1 / (2 pi f_c))``. A zero
set-point releases the motor (duty 0) and clears the controller state, so a robot at rest
does not creep and the gyro bias can be estimated while it stands still.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from botlab.config import WheelControllerConfig


def lowpass_alpha(dt: float, cutoff_hz: float) -> float:
    """Smoothing factor of the discrete first-order low-pass at ``cutoff_hz`` for step ``dt`` s."""
    if cutoff_hz <= 0:
        return 1.0  # no filtering
    return dt / (dt + 1.0 / (2.0 * math.pi * cutoff_hz))


def clamp(x: float, limit: float) -> float:
    return max(-limit, min(limit, x))


@dataclass
class WheelControllerState:
    speed: float = 0.0        # filtered measured speed, m/s
    error: float = 0.0        # last error, m/s
    integrator: float = 0.0   # duty
    derivative: float = 0.0   # filtered derivative term, duty
    pid: float = 0.0          # saturated PID output, duty
    feedforward: float = 0.0  # duty
    duty: float = 0.0         # filtered, clamped output duty
    primed: bool = False      # the error history exists (no derivative kick on the first step)


class WheelController:
    """Feed-forward + PID wheel-speed controller for one wheel (duty positive forward)."""

    def __init__(self, config: WheelControllerConfig, feedforward=None) -> None:
        """``feedforward(speed_m_s) -> signed duty``; None disables the feed-forward."""
        self.config = config
        self.feedforward = feedforward if config.use_feedforward else None
        self.state = WheelControllerState()

    def reset(self) -> None:
        self.state = WheelControllerState(speed=self.state.speed)

    def step(self, setpoint: float, measured_speed: float, dt: float) -> float:
        """One control step: set-point and measured wheel speed in m/s -> duty in [-pwm_limit, pwm_limit]."""
        c, s = self.config, self.state
        s.speed += lowpass_alpha(dt, c.speed_filter_hz) * (measured_speed - s.speed)
        if setpoint == 0.0:
            self.reset()
            return 0.0
        error = setpoint - s.speed
        if c.use_pid:
            if abs(error) < c.integrator_band * abs(setpoint):
                # Integral separation: the feed-forward carries the step, the integrator only
                # trims the calibration's error near the set-point, so it does not charge
                # during the rise and overshoot.
                s.integrator = clamp(s.integrator + c.ki * error * dt, c.integrator_limit)
            raw_d = c.kd * (error - s.error) / dt if s.primed and dt > 0 else 0.0
            s.derivative += lowpass_alpha(dt, c.d_filter_hz) * (raw_d - s.derivative)
            s.pid = clamp(c.kp * error + s.integrator + s.derivative, c.pid_output_limit)
        else:
            s.pid = 0.0
        s.error, s.primed = error, True
        s.feedforward = self.feedforward(setpoint) if self.feedforward is not None else 0.0
        u = s.feedforward + s.pid
        s.duty = clamp(s.duty + lowpass_alpha(dt, c.pwm_filter_hz) * (u - s.duty), c.pwm_limit)
        return s.duty
