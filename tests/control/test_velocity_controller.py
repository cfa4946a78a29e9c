"""Body speeds to wheel set-points: kinematics, limits, smoothing and the command timeout."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from botlab.config import default_config
from botlab.control.velocity_controller import VelocityController, body_speeds, wheel_setpoints

B = 0.155


@given(st.floats(-2, 2), st.floats(-5, 5))
def test_setpoints_invert_the_kinematics(v, w):
    vl, vr = wheel_setpoints(v, w, B)
    assert body_speeds(vl, vr, B) == pytest.approx((v, w), abs=1e-9)


def _vc(**changes) -> VelocityController:
    cfg = default_config().replace(velocity_controller=changes) if changes else default_config()
    return VelocityController(cfg.velocity_controller, B)


def test_limits_clamp_the_command():
    vc = _vc(moving_average_length=1)
    vc.set_command(3.0, -9.0, 0)
    vl, vr = vc.step(20_000, 0.02)
    assert body_speeds(vl, vr, B) == pytest.approx((0.8, -2.5))


def test_moving_average_ramps_over_its_length():
    vc = _vc(moving_average_length=4)
    vc.set_command(0.4, 0.0, 0)
    seen = [vc.step(20_000 * k, 0.02)[0] for k in range(1, 6)]
    assert seen == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.4])


def test_an_old_command_stops_the_wheels():
    vc = _vc(moving_average_length=1, command_timeout=1.0)
    vc.set_command(0.3, 0.5, 0)
    assert vc.step(1_000_000, 0.02) != (0.0, 0.0)
    assert vc.step(1_000_001, 0.02) == (0.0, 0.0)
    assert _vc().step(0, 0.02) == (0.0, 0.0)  # nothing commanded yet


def test_body_pid_corrects_a_slow_robot():
    vc = _vc(moving_average_length=1, use_body_pid=True, forward_kp=0.5, turn_kp=0.0)
    vc.set_command(0.4, 0.0, 0)
    vl, vr = vc.step(20_000, 0.02, measured=(0.2, 0.0))
    assert body_speeds(vl, vr, B)[0] == pytest.approx(0.4 + 0.5 * 0.2)
