"""Global localization: particles spread over the known free space, and when to trust the result.

The robot does not know where it starts in a known map: the particles are drawn uniformly over
the map's free cells (log-odds < 0) with uniform headings, and the filter runs as usual while
the robot turns in place and moves. Most particles die at the first resamplings; the survivors
gather where the scans fit.

Whether the estimate can be trusted is decided from the data, never from the truth, in two
steps. :class:`ConvergenceMonitor` watches the cloud: the best cluster must hold
``converged_weight`` of the weight with a position spread under ``converged_xy`` and a heading
spread under ``converged_theta``, for ``converged_updates`` filter updates in a row during
which the estimate did not jump. A tight cloud only says the particles agree, and in a maze
that repeats itself they can all have died at a look-alike place before the view that tells
the places apart came in. So a converged cloud is then checked by :func:`judge` against an
exhaustive search of the whole map for the scans seen so far
(:class:`~botlab.slam.pose_search.PoseSearch`): the estimate is trusted only when it is the
best place and every other place fits at least ``search_margin`` (log-likelihood) worse.
Otherwise the particles are spread over every place within the margin (:func:`reseed`) and the
robot drives on until one of them wins. In a map with an exact symmetry (the regular hexagon)
the places never separate, and the estimate is never trusted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.errors import BotlabError
from botlab.maps.grid import OccupancyGrid
from botlab.slam.particle_filter import Estimate, ParticleFilter
from botlab.slam.pose_search import Hypothesis


class FreeSpaceSampler:
    """Uniform random poses over the free cells of a grid."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self.cells = np.flatnonzero(grid.cells.ravel() < 0)
        if self.cells.size == 0:
            raise BotlabError("the map has no free space (no cell with log-odds < 0) to spread particles over")
        self.width = grid.width
        self.origin = (grid.origin_x, grid.origin_y)
        self.mpc = grid.meters_per_cell

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` poses (n, 3): a free cell each, a uniform point inside it, a uniform heading."""
        pick = self.cells[rng.integers(0, self.cells.size, n)]
        cy, cx = np.divmod(pick, self.width)
        out = np.empty((n, 3))
        out[:, 0] = self.origin[0] + (cx + rng.random(n)) * self.mpc
        out[:, 1] = self.origin[1] + (cy + rng.random(n)) * self.mpc
        out[:, 2] = rng.uniform(-math.pi, math.pi, n)
        return out

    __call__ = sample


def spread_uniformly(pf: ParticleFilter, grid: OccupancyGrid) -> FreeSpaceSampler:
    """Put every particle of ``pf`` at a random free pose of ``grid``; the sampler is also set
    as the filter's source of random particles."""
    sampler = FreeSpaceSampler(grid)
    pf.set_particles(sampler.sample(pf.n, pf.rng))
    pf.sampler = sampler
    return sampler


class ConvergenceMonitor:
    """Says when a filter's estimate can be trusted (see the module docstring)."""

    def __init__(self, max_xy: float = 0.05, max_theta: float = 0.05, min_weight: float = 0.9,
                 updates: int = 5) -> None:
        self.max_xy, self.max_theta = float(max_xy), float(max_theta)
        self.min_weight, self.updates = float(min_weight), int(updates)
        self.streak = 0
        self._last: Estimate | None = None

    @classmethod
    def from_config(cls, slam) -> "ConvergenceMonitor":
        return cls(slam.converged_xy, slam.converged_theta, slam.converged_weight, slam.converged_updates)

    @property
    def converged(self) -> bool:
        return self.streak >= self.updates

    def update(self, estimate: Estimate, odometry_step: float = 0.0) -> bool:
        """Feed the estimate after a filter update (``odometry_step``: how far the odometry moved
        since the previous one, m); returns whether the estimate is now trusted."""
        tight = (estimate.cluster_weight >= self.min_weight and estimate.std_xy <= self.max_xy
                 and estimate.std_theta <= self.max_theta)
        steady = True
        if self._last is not None:
            jump = math.hypot(estimate.x - self._last.x, estimate.y - self._last.y)
            steady = jump <= 2 * self.max_xy + odometry_step
        self.streak = self.streak + 1 if (tight and steady) else 0
        self._last = estimate
        return self.converged

    def reset(self) -> None:
        self.streak = 0
        self._last = None


@dataclass(frozen=True)
class Verdict:
    """What an exhaustive search says of the filter's estimate: ``unique`` when the estimate is
    the best place and every distinct place fits at least ``margin`` worse; ``hypotheses``
    the places within ``margin`` of the best (best first), for the filter to keep alive."""

    unique: bool
    hypotheses: tuple[Hypothesis, ...]
    best: Hypothesis
    estimate: Hypothesis
    same_distance: float = 0.3
    same_angle: float = 0.5

    def place_of(self, h: Hypothesis) -> Hypothesis | None:
        """The kept hypothesis that is the same place as ``h``, if any."""
        return next((k for k in self.hypotheses if h.near(k.pose, self.same_distance, self.same_angle)), None)


def judge(found: list[Hypothesis], estimate: Hypothesis, margin: float,
          same_distance: float = 0.3, same_angle: float = 0.5) -> Verdict:
    """Compare the estimate's score with the search's places (see :class:`Verdict`); two poses
    within ``same_distance`` m and ``same_angle`` rad are one place."""
    places = sorted([*found, estimate], key=lambda h: -h.score)
    best = places[0]
    kept: list[Hypothesis] = []
    for h in places:
        if h.score >= best.score - margin and not any(h.near(k.pose, same_distance, same_angle) for k in kept):
            kept.append(h)
    unique = len(kept) == 1 and estimate.near(best.pose, same_distance, same_angle)
    return Verdict(unique, tuple(kept), best, estimate, same_distance, same_angle)


def reseed(pf: ParticleFilter, hypotheses, sigma_xy: float = 0.02, sigma_theta: float = 0.03) -> None:
    """Spread the filter's particles evenly over ``hypotheses`` (poses), normally around each."""
    poses = np.array([h.pose for h in hypotheses], float)
    which = np.arange(pf.n) % len(poses)
    noise = pf.rng.standard_normal((pf.n, 3)) * (sigma_xy, sigma_xy, sigma_theta)
    pf.set_particles(poses[which] + noise)
