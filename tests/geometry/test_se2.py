"""SE(2): wrapping, composition, inverse and relative pose, on tuples, arrays and in kernels."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from botlab.geometry import between, compose, inverse, transform_points, wrap, wrap_angle

finite = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)
coord = st.floats(min_value=-50, max_value=50, allow_nan=False)
pose = st.tuples(coord, coord, st.floats(min_value=-10, max_value=10, allow_nan=False))


@njit
def _wrap_in_kernel(a):
    out = np.empty_like(a)
    for i in range(a.size):
        out[i] = wrap(a[i])
    return out


@given(finite)
def test_wrap_is_in_range_and_equivalent(theta):
    w = wrap_angle(theta)
    assert isinstance(w, float)
    assert -math.pi < w <= math.pi
    assert abs(math.remainder(w - theta, 2 * math.pi)) < 1e-9


def test_wrap_edges_and_shapes():
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(np.float32(4.0)) == wrap_angle(float(np.float32(4.0)))
    assert np.array_equal(wrap_angle([math.pi, -math.pi, 3 * math.pi]), [math.pi] * 3)


@settings(deadline=None)  # the first example compiles the kernel
@given(st.lists(finite, min_size=1, max_size=40))
def test_the_kernel_twin_is_the_same_expression(thetas):
    a = np.array(thetas)
    assert np.array_equal(_wrap_in_kernel(a), wrap_angle(a))


@given(pose, pose)
def test_between_undoes_compose(a, b):
    back = between(a, compose(a, b))
    assert isinstance(back, tuple)
    assert np.allclose(back[:2], b[:2], atol=1e-6)
    assert abs(wrap_angle(back[2] - b[2])) < 1e-9


@given(pose)
def test_inverse_composes_to_the_identity(a):
    assert np.allclose(compose(a, inverse(a)), 0.0, atol=1e-6)


@given(st.lists(pose, min_size=1, max_size=10), pose)
def test_stacked_poses_match_single_ones(many, b):
    arr = np.array(many)
    stacked = compose(arr, np.array(b))
    assert stacked.shape == (len(many), 3)
    for row, a in zip(stacked, many):
        assert np.allclose(row, compose(a, b))
    rel = between(np.array(b), arr)
    for row, a in zip(rel, many):
        assert np.allclose(row, between(b, a))


def test_a_quarter_turn():
    assert np.allclose(compose((1.0, 2.0, math.pi / 2), (1.0, 0.0, 0.0)), (1.0, 3.0, math.pi / 2))
    assert np.allclose(between((1.0, 2.0, math.pi / 2), (1.0, 3.0, math.pi)), (1.0, 0.0, math.pi / 2))
    pts = transform_points((1.0, 2.0, math.pi / 2), [[1.0, 0.0], [0.0, 1.0]])
    assert np.allclose(pts, [[1.0, 3.0], [0.0, 2.0]])
