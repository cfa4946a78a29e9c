"""Rise time, overshoot and steady-state error of known responses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.control.step_response import step_response


def test_first_order_response():
    tau = 0.1
    t = np.arange(0, 3, 0.001)
    y = np.where(t >= 1.0, 0.5 * (1 - np.exp(-(t - 1.0) / tau)), 0.0)
    r = step_response(t, y, 0.5, 1.0, 3.0)
    assert r.rise_time == pytest.approx(tau * math.log(9), rel=0.01)
    assert r.overshoot_percent == 0.0
    assert r.steady_state_error == pytest.approx(0.0, abs=1e-6)


def test_second_order_overshoot_and_negative_steps():
    zeta, wn = 0.3, 20.0
    t = np.arange(0, 2, 0.0005)
    wd = wn * math.sqrt(1 - zeta ** 2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * t))
    expected = 100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta ** 2))
    for k in (2.0, -2.0):
        r = step_response(t, k * 0.9 * y, k, 0.0, 2.0)
        assert r.overshoot_percent == pytest.approx(100 * (0.9 * (1 + expected / 100) - 1), rel=0.01)
        assert r.steady_state_error == pytest.approx(k * 0.1, rel=1e-3)


def test_never_reaching_the_target_has_no_rise_time():
    t = np.linspace(0, 1, 100)
    r = step_response(t, 0.5 * np.ones_like(t), 1.0, 0.0, 1.0)
    assert math.isnan(r.rise_time) and r.to_dict()["rise_time"] is None
