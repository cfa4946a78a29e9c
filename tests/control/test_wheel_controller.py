"""The wheel-speed controller's saturations and its tracking of a simple motor."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.config import default_config
from botlab.control.calibration import load_calibration
from botlab.control.wheel_controller import WheelController, lowpass_alpha

DT = 0.02


def _controller(**changes) -> WheelController:
    cfg = default_config().replace(wheel_controller=changes) if changes else default_config()
    cal = load_calibration()
    return WheelController(cfg.wheel_controller, lambda s: cal.feedforward("left", s))


@settings(max_examples=60, deadline=None)
@given(setpoint=st.floats(-1.5, 1.5).filter(lambda s: abs(s) > 1e-3),
       ki=st.floats(0.0, 200.0), kp=st.floats(0.0, 20.0), kd=st.floats(0.0, 1.0),
       limit=st.floats(0.01, 0.5), steps=st.integers(1, 400))
def test_integrator_never_exceeds_its_limit_under_a_stalled_wheel(setpoint, ki, kp, kd, limit, steps):
    # A wide integrator band, so that the integrator runs under the stall and meets its clamp.
    wc = _controller(ki=ki, kp=kp, kd=kd, integrator_limit=limit, integrator_band=1e6)
    c = wc.config
    for _ in range(steps):
        duty = wc.step(setpoint, 0.0, DT)   # the wheel is stalled: measured speed stays 0
        assert abs(wc.state.integrator) <= limit + 1e-12
        assert abs(wc.state.pid) <= c.pid_output_limit + 1e-12
        assert abs(duty) <= c.pwm_limit + 1e-12
    if ki > 0 and steps * DT * ki * abs(setpoint) > 2 * limit:
        assert abs(wc.state.integrator) == pytest.approx(limit)  # it saturated, at the limit


def _overshoot_steps_after_stall(wc: WheelController) -> int:
    """Stall the wheel 5 s at 0.5 m/s, release it into a first-order motor (tau 0.05 s), and
    count the steps it then runs more than 10 % too fast."""
    cal = load_calibration()
    for _ in range(250):
        wc.step(0.5, 0.0, DT)
    speed, fast = 0.0, 0
    for _ in range(500):
        duty = wc.step(0.5, speed, DT)
        speed += (1 - math.exp(-DT / 0.05)) * (cal.left_forward.speed(duty) - speed)
        fast += speed > 0.55
    return fast


def test_no_wind_up_after_a_stall():
    limited = _overshoot_steps_after_stall(_controller(integrator_band=1e6))
    unlimited = _overshoot_steps_after_stall(_controller(integrator_limit=100.0, pid_output_limit=100.0,
                                                         integrator_band=1e6))
    assert limited < 50          # under a second too fast
    assert unlimited > 4 * limited
    # With the default band the integrator does not run at all while the error is large.
    assert _overshoot_steps_after_stall(_controller()) < limited


def test_integrator_band_holds_the_integrator_far_from_the_set_point():
    wc = _controller(integrator_band=0.3)
    for _ in range(100):
        wc.step(0.5, 0.0, DT)
    assert wc.state.integrator == 0.0
    for _ in range(100):
        wc.step(0.5, 0.45, DT)     # within 30 % of the set-point: it integrates
    assert wc.state.integrator > 0.0


def test_zero_setpoint_releases_the_motor():
    wc = _controller()
    for _ in range(20):
        wc.step(0.4, 0.1, DT)
    assert wc.step(0.0, 0.3, DT) == 0.0
    assert wc.state.integrator == 0.0 and wc.state.duty == 0.0


def test_feedforward_alone_follows_the_calibration():
    wc = _controller(use_pid=False, pwm_filter_hz=0.0)
    cal = load_calibration()
    assert wc.step(0.3, 0.0, DT) == pytest.approx(cal.left_forward.intercept + cal.left_forward.slope * 0.3)
    assert wc.step(-0.3, 0.0, DT) == pytest.approx(-(cal.left_backward.intercept + cal.left_backward.slope * 0.3))


def test_tracks_a_first_order_motor_with_a_weaker_gain_than_calibrated():
    # Motor: speed relaxes (tau 0.05 s) to 80 % of what the calibration predicts for the duty.
    cal = load_calibration()
    wc = _controller()
    speed = 0.0
    for _ in range(150):
        duty = wc.step(0.5, speed, DT)
        target = 0.8 * cal.left_forward.speed(duty)
        speed += (1 - math.exp(-DT / 0.05)) * (target - speed)
    assert speed == pytest.approx(0.5, abs=0.01)


def test_lowpass_alpha():
    assert lowpass_alpha(DT, 0.0) == 1.0
    assert 0 < lowpass_alpha(DT, 10.0) < 1
    assert lowpass_alpha(DT, 10.0) < lowpass_alpha(DT, 20.0)
