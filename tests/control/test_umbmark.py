"""Borenstein's UMBmark corrections recover planted wheel-base and wheel-diameter errors."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.control.odometry import odometry_step
from botlab.control.umbmark import return_error, square_path, umbmark
from botlab.geometry import between

B, D, L = 0.155, 0.084, 1.0


def _dead_reckoned_square(clockwise: bool, b_true: float, ed: float, n: int = 50) -> tuple[float, float]:
    """The true return error of a square driven perfectly by odometry that assumes b = B and equal
    wheels, on a robot with wheel base ``b_true`` and D_R / D_L = ``ed`` (mean diameter D)."""
    kl, kr = 2 / (ed + 1), 2 / (1 / ed + 1)  # true travel per odometry metre, left and right
    true = (0.0, 0.0, 0.0)
    turn = -1 if clockwise else 1
    for _ in range(4):
        for _ in range(n):      # straight: equal encoder travel
            ds = L / n
            true = odometry_step(*true, kl * ds, kr * ds, b_true)
        for _ in range(n):      # turn in place by 90 degrees of odometry
            ds = turn * (math.pi / 2) * B / 2 / n
            true = odometry_step(*true, -kl * ds, kr * ds, b_true)
    return return_error((0, 0, 0), true, (0, 0, 0), (0, 0, 0))


def _recover(b_factor: float, ed: float):
    b_true = B * b_factor
    return b_true, umbmark([_dead_reckoned_square(True, b_true, ed)], [_dead_reckoned_square(False, b_true, ed)],
                           L, B, D)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.9, 1.1))
def test_recovers_a_planted_wheel_base_error(b_factor):
    b_true, r = _recover(b_factor, 1.0)
    assert r.wheel_base == pytest.approx(b_true, rel=0.015)
    assert r.wheel_diameter_ratio == pytest.approx(1.0, abs=1e-9)


@settings(max_examples=15, deadline=None)
@given(st.floats(0.95, 1.05), st.floats(0.99, 1.01))
def test_recovers_both_errors_to_first_order(b_factor, ed):
    # The formulas are first order: combined errors leave second-order cross terms.
    b_true, r = _recover(b_factor, ed)
    assert r.wheel_base == pytest.approx(b_true, rel=0.01)
    assert r.wheel_diameter_ratio == pytest.approx(ed, abs=0.002)
    assert (r.left_diameter + r.right_diameter) / 2 == pytest.approx(D)


def test_no_error_no_correction():
    r = umbmark([(0, 0)], [(0, 0)], L, B, D)
    assert r.wheel_base == B and r.wheel_diameter_ratio == 1.0 and r.e_max_systematic == 0.0


def test_signs_of_the_first_order_model():
    # A wheel base 5 % too large under-turns: both runs end behind the start (x < 0), on the
    # side of the first turn (y > 0 for CCW).
    x_cw, y_cw = _dead_reckoned_square(True, 1.05 * B, 1.0)
    x_ccw, y_ccw = _dead_reckoned_square(False, 1.05 * B, 1.0)
    assert x_cw < 0 and x_ccw < 0 and y_ccw > 0 and y_cw < 0
    alpha = math.pi / 2 * (1 - 1 / 1.05)
    assert x_ccw == pytest.approx(-2 * L * alpha, rel=0.1)   # first order in alpha
    assert y_ccw == pytest.approx(2 * L * alpha, rel=0.2)


def test_square_path_and_between():
    path = square_path((1.0, 2.0, math.pi / 2), 1.0, clockwise=True, laps=2)
    assert len(path) == 9
    assert path[1][:2] == pytest.approx((1.0, 3.0))      # straight ahead (north)
    assert path[2][:2] == pytest.approx((2.0, 3.0))      # clockwise: then east
    assert path[-1][:2] == pytest.approx((1.0, 2.0)) and path[-1][2] == pytest.approx(math.pi / 2)
    assert between((1.0, 2.0, math.pi / 2), (1.0, 3.0, math.pi)) == pytest.approx((1.0, 0.0, math.pi / 2))
