"""The simulator's random numbers: one seeded ``np.random.Generator``, drawn in blocks.

Handing a Generator to a Numba kernel costs about 10 us per call, a third of what a whole
firmware period of the simulator costs, so it draws standard normals and uniforms from its Generator in blocks
of :data:`BLOCK` and its kernels read them in order through a cursor. The order of draws is
fixed, so a seed still gives the same run.
"""

from __future__ import annotations

import math

from typing import NamedTuple

import numpy as np
from numba import njit

BLOCK = 1 << 15
RESERVE = 1 << 12  # draws left below which a block is refilled before a kernel call (a period uses ~200)


class Noise(NamedTuple):
    """A :class:`RandomStream`'s blocks and cursors as the kernels take them."""

    normals: np.ndarray
    uniforms: np.ndarray
    cursor: np.ndarray


class RandomStream:
    """Blocks of standard normals and uniforms in [0, 1) from ``rng``, with their cursors
    (refilled in place, so that :attr:`arrays` stays valid)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng = rng
        self.normals = np.empty(BLOCK)
        self.uniforms = np.empty(BLOCK)
        self.cursor = np.zeros(2, np.int64)   # next normal, next uniform
        self._refill_normals()
        self._refill_uniforms()
        self.arrays = Noise(self.normals, self.uniforms, self.cursor)

    def _refill_normals(self) -> None:
        self.normals[:] = self.rng.standard_normal(BLOCK)
        self.cursor[0] = 0

    def _refill_uniforms(self) -> None:
        self.uniforms[:] = self.rng.random(BLOCK)
        self.cursor[1] = 0

    def ensure(self) -> None:
        """Refill what runs low, so that a kernel call never reaches the end of a block."""
        if BLOCK - self.cursor[0] < RESERVE:
            self._refill_normals()
        if BLOCK - self.cursor[1] < RESERVE:
            self._refill_uniforms()


@njit(cache=True)
def normal(normals, cursor):
    """The next standard normal (wrapping round the block, which :meth:`RandomStream.ensure`
    makes sure never happens)."""
    i = cursor[0]
    cursor[0] = i + 1 if i + 1 < normals.shape[0] else 0
    return normals[i]


@njit(cache=True)
def uniform(uniforms, cursor):
    """The next uniform in [0, 1)."""
    i = cursor[1]
    cursor[1] = i + 1 if i + 1 < uniforms.shape[0] else 0
    return uniforms[i]


@njit(cache=True)
def truncated_normal(normals, cursor, clip):
    """A standard normal conditioned on ``|z| <= clip`` (by rejection)."""
    z = normal(normals, cursor)
    while abs(z) > clip:
        z = normal(normals, cursor)
    return z


@njit(cache=True)
def ou_step(x, sigma, tau, h, z):
    """Exact Ornstein-Uhlenbeck step of stationary deviation ``sigma`` and correlation time
    ``tau`` (s) over ``h`` s, with a standard normal draw ``z``."""
    a = math.exp(-h / tau)
    return a * x + sigma * math.sqrt(1.0 - a * a) * z
