"""A BoundKernel gives what its kernel gives, and types a call again when the key changes."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from botlab.runtime.kernel_call import BoundKernel


class Pair(NamedTuple):
    a: np.ndarray
    scale: float


@njit
def _weighted_sum(pair, offset):
    return pair.a.sum() * pair.scale + offset


def test_a_bound_kernel_returns_what_the_kernel_returns():
    call = BoundKernel(_weighted_sum)
    a = np.arange(5.0)
    p = Pair(a, 2.0)
    assert call((a,), p, 1.0) == _weighted_sum(p, 1.0) == 21.0
    entry = call._entry
    assert call((a,), Pair(a, 3.0), 0.5) == 30.5  # same key: the same entry point
    assert call._entry is entry


def test_a_new_key_types_the_call_again():
    call = BoundKernel(_weighted_sum)
    f64 = np.arange(4.0)
    call((f64,), Pair(f64, 1.0), 0.0)
    i32 = np.arange(4, dtype=np.int32) * 10
    assert call((i32,), Pair(i32, 1.0), 0.0) == 60.0  # read as int32, not as float64 memory
    assert len(_weighted_sum.signatures) == 2
