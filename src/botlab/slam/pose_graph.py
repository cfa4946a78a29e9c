"""The pose graph of graph SLAM, optimized incrementally by GTSAM's iSAM2.

Nodes are the scans' poses (x, y, theta in the map frame). Factors (Lu and Milios 1997; Grisetti
et al., "A tutorial on graph-based SLAM", 2010): a prior on the first node, a between factor
from each node to the next (the scan matcher's relative motion), and loop closures (a scan
matched against an older submap: a between factor from the submap's anchor node to the scan's
node). Loop closures carry a Huber kernel, so one wrong constraint pulls with bounded force;
after each optimization a loop closure whose residual stays beyond ``max_residual`` (m, rad) is
taken out again (the graph disagrees with it: a false match that the robust kernel alone would
only soften).

iSAM2 (Kaess et al., IJRR 2012) relinearizes only what a new factor touches, so adding a node
costs little and a loop closure costs about what the loop spans. GTSAM is the standard
well-kept library for this (Dellaert and Kaess, "Factor graphs for robot perception", 2017).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np


@dataclass(frozen=True)
class Sigmas:
    """Standard deviations of a relative pose: translation (m) and rotation (rad)."""

    translation: float
    rotation: float

    def noise(self):
        return gtsam.noiseModel.Diagonal.Sigmas(np.array([self.translation, self.translation, self.rotation]))


@dataclass(frozen=True)
class LoopClosure:
    """A loop-closure constraint: node ``target`` seen at ``relative`` from node ``anchor``."""

    anchor: int
    target: int
    relative: tuple[float, float, float]
    score: float


def _pose(p) -> gtsam.Pose2:
    return gtsam.Pose2(float(p[0]), float(p[1]), float(p[2]))


def residual(a: gtsam.Pose2, b: gtsam.Pose2, relative) -> tuple[float, float]:
    """How far (m, rad) ``b`` lies from where ``relative`` from ``a`` puts it."""
    e = _pose(relative).between(a.between(b))
    return math.hypot(e.x(), e.y()), abs(e.theta())


class PoseGraph:
    """Nodes 0, 1, ... added in order; see the module docstring."""

    def __init__(self, odometry: Sigmas, loop: Sigmas, huber: float = 1.0,
                 max_residual: tuple[float, float] = (0.3, 0.1)) -> None:
        self.odometry_noise = odometry.noise()
        self.loop_noise = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Huber.Create(huber), loop.noise())
        self.max_residual = max_residual
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(0.01)
        # relinearized at every 10th update (GTSAM's default; at every one, fr079's graph took
        # 13 CPU s more of 29) and wherever a loop closure needs it (:meth:`add_loop`)
        params.relinearizeSkip = 10
        self.isam = gtsam.ISAM2(params)
        self.count = 0
        self.loops: list[LoopClosure] = []
        self.rejected: list[LoopClosure] = []
        self._factors: dict[int, gtsam.NonlinearFactor] = {}  # iSAM2's index -> factor, those in force
        self._estimate: gtsam.Values | None = None

    def add_node(self, guess, relative=None) -> int:
        """A node at ``guess`` (map frame); ``relative``: its pose from the previous node
        (None for the first node, which gets a prior)."""
        i = self.count
        graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
        if i == 0:
            graph.add(gtsam.PriorFactorPose2(0, _pose(guess), self.odometry_noise))
        else:
            graph.add(gtsam.BetweenFactorPose2(i - 1, i, _pose(relative), self.odometry_noise))
        values.insert(i, _pose(guess))
        result = self.isam.update(graph, values)
        self._factors[result.getNewFactorsIndices()[0]] = graph.at(0)
        self.count += 1
        self._estimate = None
        return i

    def add_loop(self, loop: LoopClosure, iterations: int = 3) -> bool:
        """Add ``loop`` and optimize (``iterations`` iSAM2 steps); False (and the constraint taken
        out again) when the graph cannot agree with it. A loop the graph seems to disagree with
        gets one more step, relinearizing everything that moved (a big correction is not judged
        on a stale linearization), before it is taken out."""
        graph = gtsam.NonlinearFactorGraph()
        graph.add(gtsam.BetweenFactorPose2(loop.anchor, loop.target, _pose(loop.relative), self.loop_noise))
        result = self.isam.update(graph, gtsam.Values())
        index = result.getNewFactorsIndices()[0]
        self._factors[index] = graph.at(0)
        for _ in range(iterations - 1):
            self.isam.update()
        agrees = self._agrees(loop)
        if not agrees:
            self._step()
            agrees = self._agrees(loop)
        self._estimate = None
        if not agrees:
            self.isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), [index])
            del self._factors[index]
            self._step()
            self.rejected.append(loop)
            return False
        self.loops.append(loop)
        return True

    def _agrees(self, loop: LoopClosure) -> bool:
        """Whether iSAM2's estimate meets ``loop`` within ``max_residual``."""
        t, r = residual(self.isam.calculateEstimatePose2(loop.anchor),
                        self.isam.calculateEstimatePose2(loop.target), loop.relative)
        return t <= self.max_residual[0] and r <= self.max_residual[1]

    def estimate_values(self) -> gtsam.Values:
        if self._estimate is None:
            self._estimate = self.isam.calculateEstimate()
        return self._estimate

    def pose(self, i: int) -> tuple[float, float, float]:
        p = self.isam.calculateEstimatePose2(i) if self._estimate is None else self._estimate.atPose2(i)
        return (p.x(), p.y(), p.theta())

    def poses(self) -> np.ndarray:
        """Every node's optimized pose, (n, 3)."""
        if self.count == 0:
            return np.empty((0, 3))
        return gtsam.utilities.extractPose2(self.estimate_values()).reshape(-1, 3)

    def optimize(self, iterations: int = 5) -> None:
        """More iSAM2 steps (relinearization); a final batch polish is :meth:`polish`."""
        for _ in range(iterations):
            self._step()
        self._estimate = None

    def _step(self) -> None:
        """One more iSAM2 step, relinearizing every variable that moved past the threshold."""
        self.isam.update(gtsam.NonlinearFactorGraph(), gtsam.Values(), [], None, None, None, True)

    def polish(self, priors: tuple[np.ndarray, Sigmas] | None = None) -> np.ndarray:
        """A batch Levenberg-Marquardt optimization of the whole graph from iSAM2's estimate
        (what an offline run ends with); with ``priors`` (poses (n, 3) and their sigmas), started
        from those poses and each node also held to its own by a prior factor. Returns the
        poses; iSAM2's own estimate stays as it was."""
        graph = gtsam.NonlinearFactorGraph()
        for factor in self._factors.values():
            graph.add(factor)
        start = self.estimate_values()
        if priors is not None:
            poses, sigmas = priors
            noise = sigmas.noise()
            start = gtsam.Values()
            for i, p in enumerate(poses):
                graph.add(gtsam.PriorFactorPose2(i, _pose(p), noise))
                start.insert(i, _pose(p))
        lm = gtsam.LevenbergMarquardtOptimizer(graph, start)
        result = lm.optimize()
        return gtsam.utilities.extractPose2(result).reshape(-1, 3)
