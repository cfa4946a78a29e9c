"""The calibration sweep (the lab's ``mbot_calibrate``): duty steps in, loaded wheel speeds out.

The robot spins in place so that it stays where it is: first the left wheel forward and the
right backward, then the reverse, each with the duty magnitude stepped up from 0 to 1 and back
down (``MBOT_MOTOR_PWM``, republished every 0.05 s so the firmware's command timeout never
fires). Each step is held ``settle_s`` for the wheels to reach their loaded steady state, then
``measure_s`` during which the wheel speeds from ``MBOT_ENCODERS`` are averaged.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.calibration import DIRECTIONS, WHEELS, CalibrationError, MotorCalibration, fit_sweep
from botlab.control.encoder_speed import EncoderSpeed
from botlab.messages import channels
from botlab.runtime.node import Node

REPUBLISH_S = 0.05


def sweep_duties(step: float) -> np.ndarray:
    """Duty magnitudes 0, step, ..., 1, ..., step, 0 (up, then down)."""
    up = np.round(np.arange(0.0, 1.0 + 1e-9, step), 6)
    if up[-1] < 1.0:
        up = np.append(up, 1.0)
    return np.concatenate([up, up[-2::-1]])


@dataclass
class SweepStep:
    left_duty: float
    right_duty: float
    t_measure: int   # us: measuring starts
    t_end: int       # us
    travel: list = field(default_factory=lambda: [0.0, 0.0, 0.0])  # dt, left m, right m

    def speeds(self) -> tuple[float, float]:
        dt, dl, dr = self.travel
        return (dl / dt, dr / dt) if dt > 0 else (float("nan"), float("nan"))


class CalibrationSweepNode(Node):
    name = "calibration_sweep"

    def __init__(self, config: Config, duty_step: float = 0.05, settle_s: float = 0.4,
                 measure_s: float = 0.3, pause_s: float = 1.0) -> None:
        super().__init__()
        self.config = config
        self.duties = sweep_duties(duty_step)
        self.settle_us, self.measure_us, self.pause_us = (round(s * 1e6) for s in (settle_s, measure_s, pause_s))
        self.steps: list[SweepStep] = []
        self.done = False
        self._speed = EncoderSpeed(config.robot)
        self._end = 0  # us, set with the steps at start
        self.subscribe(channels.MBOT_ENCODERS, msgs.mbot_encoder_t, self._on_encoders)
        self.every(REPUBLISH_S, self._tick)

    @property
    def duration_s(self) -> float:
        per = self.settle_us + self.measure_us
        return (2 * (len(self.duties) * per + self.pause_us)) * 1e-6

    def start(self, utime: int) -> None:
        t = utime + self.pause_us  # stand still first: the encoders start counting
        per = self.settle_us + self.measure_us
        for sign in (1.0, -1.0):   # left forward / right backward, then the reverse
            for d in self.duties:
                self.steps.append(SweepStep(sign * d, -sign * d, t + self.settle_us, t + per))
                t += per
            t += self.pause_us     # a pause at zero between the directions
        self._end = t

    def _current(self, now: int) -> SweepStep | None:
        for s in self.steps:
            if s.t_measure - self.settle_us <= now < s.t_end:
                return s
        return None

    def _tick(self, utime: int) -> None:
        if self.done:
            return
        step = self._current(utime)
        if utime >= self._end:
            self.done = True
        m = msgs.mbot_motor_pwm_t()
        m.utime = utime
        m.left_motor_pwm, m.right_motor_pwm = (step.left_duty, step.right_duty) if step and not self.done else (0.0, 0.0)
        self.publish(channels.MBOT_MOTOR_PWM, m)
        if self.done:  # hand the motors back to the velocity controller, stopped
            c = msgs.mbot_motor_command_t()
            c.utime = utime
            self.publish(channels.MBOT_MOTOR_COMMAND, c)

    def _on_encoders(self, msg) -> None:
        got = self._speed.update(msg.utime, msg.leftticks, msg.rightticks)
        if got is None:
            return
        now = self.now()
        for s in self.steps:
            if s.t_measure <= now < s.t_end:
                for i, v in enumerate(got):
                    s.travel[i] += v
                break

    def samples(self) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
        """Per (wheel, direction): duty magnitudes and measured speed magnitudes (m/s)."""
        out: dict[tuple[str, str], tuple[list, list]] = {}
        for s in self.steps:
            vl, vr = s.speeds()
            for wheel, duty, v in (("left", s.left_duty, vl), ("right", s.right_duty, vr)):
                if duty == 0.0 or not np.isfinite(v):
                    continue
                d = "forward" if duty > 0 else "backward"
                out.setdefault((wheel, d), ([], []))
                out[(wheel, d)][0].append(abs(duty))
                out[(wheel, d)][1].append(v * np.sign(duty))
        return {k: (np.array(a), np.array(b)) for k, (a, b) in out.items()}

    def calibration(self, source: str) -> MotorCalibration:
        """Fit the four lines; CalibrationError names a wheel that never moved or ran backward."""
        samples = self.samples()
        for (wheel, d) in ((w, d) for w in WHEELS for d in DIRECTIONS):
            if (wheel, d) not in samples:
                raise CalibrationError(f"sweep: no measurements of the {wheel} wheel {d} (no MBOT_ENCODERS?)")
            speed = samples[(wheel, d)][1]
            if speed.min() < -0.05 and -speed.min() > speed.max():
                raise CalibrationError(
                    f"sweep: the {wheel} wheel turned the wrong way for {d} duty: check "
                    f"robot.{wheel}_motor_polarity and robot.{wheel}_encoder_polarity")
        fits = {k: fit_sweep(dv, np.maximum(sp, 0.0)) for k, (dv, sp) in samples.items()}
        return MotorCalibration.from_fits(fits, source=source)
