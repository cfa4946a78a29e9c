"""Odometry equations on known wheel motions, angle wrapping, and gyrodometry."""

from __future__ import annotations

import math

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from botlab.config import default_config
from botlab.control.odometry import Odometry, odometry_step, traction_corrected
from botlab.geometry import wrap_angle

B = 0.155


def _odo(**changes) -> Odometry:
    cfg = default_config().replace(odometry=changes) if changes else default_config()
    return Odometry(cfg.odometry, B)


def test_straight_line():
    odo = _odo()
    for _ in range(100):
        odo.update(0.01, 0.01)
    assert odo.pose == pytest.approx((1.0, 0.0, 0.0), abs=1e-12)


def test_turn_in_place_quarter_turn():
    odo = _odo()
    step = (math.pi / 2) * B / 2 / 50  # each wheel's travel per step for 90 degrees in 50 steps
    for _ in range(50):
        odo.update(-step, step)
    assert odo.pose == pytest.approx((0.0, 0.0, math.pi / 2), abs=1e-12)


def test_circle_arc_matches_exact_geometry():
    # Radius R about (0, R): wheels at R -+ b/2; a quarter circle ends at (R, R, pi/2).
    odo, radius, n = _odo(), 0.5, 200
    dphi = (math.pi / 2) / n
    for _ in range(n):
        odo.update((radius - B / 2) * dphi, (radius + B / 2) * dphi)
    x, y, th = odo.pose
    assert th == pytest.approx(math.pi / 2, abs=1e-12)
    # The midpoint heading lays each step along the arc's chord, with the arc's length.
    stretch = dphi / (2 * math.sin(dphi / 2))
    assert x == pytest.approx(radius * stretch, abs=1e-12)
    assert y == pytest.approx(radius * stretch, abs=1e-12)


def test_single_step_equations():
    x, y, th = odometry_step(1.0, 2.0, 0.3, 0.02, 0.04, B)
    dth, dd = (0.04 - 0.02) / B, 0.03
    assert (x, y, th) == pytest.approx((1.0 + dd * math.cos(0.3 + dth / 2), 2.0 + dd * math.sin(0.3 + dth / 2),
                                        0.3 + dth))


def test_reset_odometry():
    odo = _odo()
    odo.update(0.1, 0.12)
    odo.reset(1.0, -2.0, 4.0)
    assert odo.pose == pytest.approx((1.0, -2.0, wrap_angle(4.0)))


@given(st.lists(st.tuples(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05)), min_size=1, max_size=60),
       st.floats(-10, 10))
def test_heading_stays_wrapped_and_equals_the_sum_of_turns(steps, theta0):
    odo = _odo()
    odo.reset(0.0, 0.0, theta0)
    total = theta0
    for dl, dr in steps:
        odo.update(dl, dr)
        total += (dr - dl) / B
        assert -math.pi < odo.theta <= math.pi
    assert abs(math.remainder(odo.theta - total, 2 * math.pi)) < 1e-9


@given(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-math.pi, math.pi), st.integers(-3, 3))
def test_step_is_invariant_to_full_turns_of_the_heading(dl, dr, theta, k):
    a = odometry_step(0.0, 0.0, theta, dl, dr, B)
    b = odometry_step(0.0, 0.0, theta + 2 * math.pi * k, dl, dr, B)
    assert a[:2] == pytest.approx(b[:2], abs=1e-9)
    assert abs(math.remainder(a[2] - b[2], 2 * math.pi)) < 1e-9


def _stand(odo: Odometry, rate: float, n: int, dt: float = 0.02) -> None:
    """Stand still long enough for ``n`` gyro samples to count toward the bias."""
    for _ in range(odo.config.standstill_steps + n):
        odo.update(0.0, 0.0, rate, dt)


def test_gyro_bias_is_estimated_while_standing_still():
    odo = _odo(gyro_bias_samples=40, gyro_bias_min_samples=20)
    _stand(odo, 0.01, 19)
    assert not odo.gyro_bias.ready
    _stand(odo, 0.01, 1)
    assert odo.gyro_bias.ready and odo.gyro_bias.bias == pytest.approx(0.01)
    _stand(odo, 0.03, 40)      # the window keeps the last 40 samples
    assert odo.gyro_bias.bias == pytest.approx(0.03)
    assert odo.theta == 0.0  # standing still never turns the pose


def test_a_slow_turn_with_tickless_steps_is_not_standing_still():
    # Turning at 0.1 rad/s the wheels move under a tick in most steps: the gyro then reads the
    # turn, which must not be taken for bias.
    odo = _odo(gyro_bias_samples=5, gyro_bias_min_samples=5, standstill_steps=10)
    _stand(odo, 0.0, 5)
    tick = 1.7e-4
    for k in range(200):
        d = tick if k % 5 == 0 else 0.0
        odo.update(-d, d, 0.1, 0.02)
    assert odo.gyro_bias.bias == pytest.approx(0.0)


def test_gyrodometry_uses_the_gyro_when_the_wheels_slip():
    # The left wheel spins in place (slips): the encoders claim a turn, the gyro (biased) says none.
    dt, bias = 0.02, 0.01
    gyro, plain = _odo(gyro_bias_min_samples=10), _odo(use_gyrodometry=False, gyro_bias_min_samples=10)
    for odo in (gyro, plain):
        _stand(odo, bias, 10, dt)
        for _ in range(50):
            odo.update(0.02, 0.01, bias, dt)
    assert plain.theta == pytest.approx(wrap_angle(-50 * 0.01 / B))
    assert gyro.theta == pytest.approx(0.0, abs=1e-12)
    assert gyro.gyro_steps == 50 and plain.gyro_steps == 0


def test_gyrodometry_keeps_the_wheels_below_the_threshold():
    dt = 0.02
    odo = _odo(gyro_bias_min_samples=5, gyro_threshold=0.002)
    _stand(odo, 0.0, 5, dt)
    wheel_turn = (0.0101 - 0.01) / B           # 0.00065 rad per step
    for _ in range(10):
        odo.update(0.01, 0.0101, 0.0, dt)       # the gyro disagrees by less than the threshold
    assert odo.theta == pytest.approx(10 * wheel_turn)
    assert odo.gyro_steps == 0


def test_gyrodometry_waits_for_a_bias_estimate():
    odo = _odo(gyro_bias_min_samples=50)
    odo.update(0.02, 0.01, 0.5, 0.02)
    assert odo.theta == pytest.approx(-0.01 / B)


def test_a_slipping_wheels_travel_comes_from_the_gyro_and_the_other_wheel():
    # The left wheel's rim turns twice as far as it carries the robot: the robot drove 0.01 m a
    # step straight ahead, not the 0.015 m the mean of the encoders says.
    dt = 0.02
    odo = _odo(gyro_bias_min_samples=5)
    _stand(odo, 0.0, 5, dt)
    for _ in range(50):
        odo.update(0.02, 0.01, 0.0, dt)
    assert odo.pose == pytest.approx((0.5, 0.0, 0.0), abs=1e-12)


travel = st.floats(0.001, 0.05)


@example(0.03125, 0.05, 0.0, False, False)  # a wheel that carried nothing: the gyro's turn rounds
@given(travel, travel, st.floats(0.0, 0.95), st.booleans(), st.booleans())
def test_the_travels_of_one_slipping_wheel_are_recovered(rim_left, rim_right, traction, right_slips, backward):
    # Wheels turning the same way; one carries the robot only ``traction`` of its rim's travel.
    sign = -1.0 if backward else 1.0
    rim_left, rim_right = sign * rim_left, sign * rim_right
    floor_left = rim_left if right_slips else traction * rim_left
    floor_right = traction * rim_right if right_slips else rim_right
    gyro_turn = (floor_right - floor_left) / B
    assert traction_corrected(rim_left, rim_right, gyro_turn, B) == pytest.approx((floor_left, floor_right), abs=1e-12)


@given(st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-0.5, 0.5))
def test_a_corrected_wheel_never_went_further_than_it_turned(ds_left, ds_right, dtheta):
    left, right = traction_corrected(ds_left, ds_right, dtheta, B)
    assert (left, right) == (ds_left, ds_right) or left == ds_left or right == ds_right
    for corrected, reported in ((left, ds_left), (right, ds_right)):
        assert corrected * reported >= -1e-9 * abs(reported) and abs(corrected) <= abs(reported) + 1e-9
