"""The one lidar convention conversion (clockwise on the wire, counter-clockwise inside)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from botlab.messages import lidar_ccw_angles, lidar_cw_angles

@given(st.lists(st.floats(min_value=0, max_value=2 * math.pi - 1e-6), min_size=1, max_size=50))
def test_cw_ccw_round_trip(cw):
    back = lidar_cw_angles(lidar_ccw_angles(cw))
    assert np.allclose(np.mod(back - np.array(cw) + math.pi, 2 * math.pi) - math.pi, 0, atol=1e-9)


def test_clockwise_quarter_turn_is_minus_half_pi():
    assert np.isclose(lidar_ccw_angles([math.pi / 2])[0], -math.pi / 2)
