"""The particle filter (the lab's ``ParticleFilter``): Monte Carlo localization against a map.

One update, when the odometry says the robot moved (Thrun, Probabilistic Robotics, table 8.2):
low-variance resampling of the previous posterior (table 4.4, when its effective sample size
fell below ``resample_threshold`` of the particle count), the action model applied to every
particle, the sensor model's log-likelihood of the scan from every particle, normalisation in
log space, and the pose estimate.

Augmented MCL (table 8.3): ``w_slow`` and ``w_fast`` follow the cloud's per-ray fit with rates
``alpha_slow`` and ``alpha_fast``; at resampling each particle is replaced by a random pose
from the free space of the map with probability ``max(0, 1 - w_fast / w_slow)``, and the filter
calls itself lost while ``w_fast / w_slow < lost_threshold``.

The estimate is the weighted mean of the best cluster: particles are binned on a coarse grid
(``cluster_radius``), the 3 x 3 block of bins holding the most weight picks the mode, and the
mean is taken over the particles within ``1.5 cluster_radius`` of it, headings by their
circular mean. A cloud split between two places thus reports the heavier place, not the
empty middle.

Resampling, action and sensor models run fused, one pass over the particles in a Numba
kernel (threaded over particles for large clouds); no per-particle Python.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from botlab.geometry import wrap_angle
from botlab.slam.action_model import ActionModel, Motion, sample_motion
from botlab.slam.sensor_model import Rays, SensorModel, pose_log_likelihood



@dataclass(frozen=True)
class Estimate:
    """The pose estimate and how concentrated the cloud is around it."""

    x: float
    y: float
    theta: float
    cluster_weight: float  # fraction of the total weight in the best cluster
    std_xy: float  # m, weighted RMS distance of the cluster's particles from its mean
    std_theta: float  # rad, circular standard deviation of the cluster's headings

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.theta)


@njit(cache=True)
def low_variance_indices(weights: np.ndarray, u: float, count: int = 0) -> np.ndarray:
    """Low-variance (systematic) resampling: indices of the ``count`` (default: as many as
    there are weights) particles drawn at the pointers ``(u + m) / count``, ``u`` uniform in
    [0, 1); ``weights`` normalised."""
    n = weights.size
    k = count if count > 0 else n
    out = np.empty(k, dtype=np.int64)
    c = weights[0]
    i = 0
    step = 1.0 / k
    for m in range(k):
        target = (u + m) * step
        while target > c and i < n - 1:
            i += 1
            c += weights[i]
        out[m] = i
    return out


@njit(cache=True, fastmath=True, inline="always")
def _update_particle(i, parents, prior_logw, px, py, pt, noise, motion, use_sensor, kind, ex, ey,
                     dx, dy, table, width, height, ox, oy, cpm, out_x, out_y, out_t, out_logw):
    rot1, trans, rot2, s_rot1, s_trans, s_rot2 = motion
    j = parents[i]
    x, y, t = sample_motion(px[j], py[j], pt[j], rot1, trans, rot2, s_rot1 * noise[0, i],
                            s_trans * noise[1, i], s_rot2 * noise[2, i])
    out_x[i] = x
    out_y[i] = y
    out_t[i] = t
    ll = 0.0
    if use_sensor:
        ll = pose_log_likelihood(kind, np.float32((x - ox) * cpm), np.float32((y - oy) * cpm),
                                 np.float32(math.cos(t)), np.float32(math.sin(t)),
                                 ex, ey, dx, dy, table, width, height)
    out_logw[i] = prior_logw[j] + ll


# Two kernels, not one function compiled twice: Numba's cache keys on the Python function, so a
# serial and a parallel build of the same function would overwrite each other's cache entry.
@njit(cache=True, fastmath=True)
def _update_serial(parents, prior_logw, px, py, pt, noise, motion, use_sensor, kind, ex, ey, dx,
                   dy, table, width, height, ox, oy, cpm, out_x, out_y, out_t, out_logw):
    for i in range(parents.size):
        _update_particle(i, parents, prior_logw, px, py, pt, noise, motion, use_sensor, kind, ex,
                         ey, dx, dy, table, width, height, ox, oy, cpm, out_x, out_y, out_t, out_logw)


@njit(cache=True, fastmath=True, parallel=True)
def _update_parallel(parents, prior_logw, px, py, pt, noise, motion, use_sensor, kind, ex, ey, dx,
                     dy, table, width, height, ox, oy, cpm, out_x, out_y, out_t, out_logw):
    for i in prange(parents.size):
        _update_particle(i, parents, prior_logw, px, py, pt, noise, motion, use_sensor, kind, ex,
                         ey, dx, dy, table, width, height, ox, oy, cpm, out_x, out_y, out_t, out_logw)


@njit(cache=True)
def _normalize(logw, out_w):
    """Weights from log-weights; returns log of the mean unnormalised weight."""
    m = -np.inf
    for i in range(logw.size):
        if logw[i] > m:
            m = logw[i]
    total = 0.0
    for i in range(logw.size):
        out_w[i] = math.exp(logw[i] - m)
        total += out_w[i]
    for i in range(logw.size):
        out_w[i] /= total
    return m + math.log(total / logw.size)


@njit(cache=True, inline="always")
def _in_block(x, y, xmin, ymin, size, bx, by):
    """Whether (x, y) falls in the 3 x 3 bins round bin (bx, by), binned as the histogram is."""
    return abs(int((x - xmin) / size) + 1 - bx) <= 1 and abs(int((y - ymin) / size) + 1 - by) <= 1


@njit(cache=True)
def _cluster_estimate(x, y, t, w, bin_size):
    n = x.size
    xmin, xmax, ymin, ymax = x[0], x[0], y[0], y[0]
    for i in range(n):
        xmin = min(xmin, x[i])
        xmax = max(xmax, x[i])
        ymin = min(ymin, y[i])
        ymax = max(ymax, y[i])
    size = max(bin_size, (xmax - xmin) / 255.0, (ymax - ymin) / 255.0)
    nbx = int((xmax - xmin) / size) + 1
    nby = int((ymax - ymin) / size) + 1
    hist = np.zeros((nby + 2, nbx + 2))
    for i in range(n):
        hist[int((y[i] - ymin) / size) + 1, int((x[i] - xmin) / size) + 1] += w[i]
    best, bx, by = -1.0, 1, 1
    for j in range(1, nby + 1):
        for i in range(1, nbx + 1):
            s = 0.0
            for dj in range(-1, 2):
                for di in range(-1, 2):
                    s += hist[j + dj, i + di]
            if s > best:
                best, bx, by = s, i, j
    sw = sx = sy = 0.0
    for i in range(n):
        if _in_block(x[i], y[i], xmin, ymin, size, bx, by):
            sw += w[i]
            sx += w[i] * x[i]
            sy += w[i] * y[i]
    mx, my = sx / sw, sy / sw
    radius2 = (1.5 * size) ** 2
    rw = rx = ry = rs = rc = 0.0
    for i in range(n):
        if (x[i] - mx) ** 2 + (y[i] - my) ** 2 <= radius2:
            rw += w[i]
            rx += w[i] * x[i]
            ry += w[i] * y[i]
            rs += w[i] * math.sin(t[i])
            rc += w[i] * math.cos(t[i])
    if rw > 0:
        sw, ss, sc = rw, rs, rc
        mx, my = rx / rw, ry / rw
    else:  # all the weight at the block's far corners, none near its mean: the block's figures
        radius2 = 2 * (3 * size) ** 2
        ss = sc = 0.0
        for i in range(n):
            if _in_block(x[i], y[i], xmin, ymin, size, bx, by):
                ss += w[i] * math.sin(t[i])
                sc += w[i] * math.cos(t[i])
    var = 0.0
    for i in range(n):
        d2 = (x[i] - mx) ** 2 + (y[i] - my) ** 2
        if d2 <= radius2:
            var += w[i] * d2
    resultant = min(1.0, math.hypot(ss, sc) / sw)
    std_theta = math.sqrt(-2.0 * math.log(resultant)) if resultant > 0 else math.pi
    return mx, my, math.atan2(ss, sc), sw, math.sqrt(var / sw), std_theta


class ParticleFilter:
    """Particles (x, y, theta arrays, float64), their normalised weights, and the update."""

    def __init__(self, num_particles: int, action: ActionModel, sensor: SensorModel,
                 alpha_slow: float = 0.001, alpha_fast: float = 0.1, lost_threshold: float = 0.2,
                 resample_threshold: float = 1.0, cluster_radius: float = 0.2,
                 random_injection: bool = True, seed: int = 0,
                 parallel_min_particles: int = 20000) -> None:
        if num_particles < 1:
            raise ValueError("num_particles must be positive")
        self.n = int(num_particles)
        self.action, self.sensor = action, sensor
        self.alpha_slow, self.alpha_fast = float(alpha_slow), float(alpha_fast)
        self.lost_threshold = float(lost_threshold)
        self.resample_threshold = float(resample_threshold)
        self.cluster_radius = float(cluster_radius)
        self.random_injection = bool(random_injection)
        # Clouds this large run on all of numba's threads (0: never). Smaller ones stay on one:
        # on a busy 2-core machine a threaded update waits on whichever thread lost its core.
        self.parallel_min_particles = int(parallel_min_particles)
        self.rng = np.random.default_rng(seed)
        self.x = np.zeros(self.n)
        self.y = np.zeros(self.n)
        self.theta = np.zeros(self.n)
        self.weights = np.full(self.n, 1.0 / self.n)
        self.parent_x, self.parent_y, self.parent_theta = self.x.copy(), self.y.copy(), self.theta.copy()
        self.w_slow = self.w_fast = 0.0
        self.injected = 0
        self.estimate: Estimate | None = None
        # Random poses for augmented MCL: ``sampler(k, rng) -> (k, 3)``; None disables injection.
        self.sampler: Callable[[int, np.random.Generator], np.ndarray] | None = None
        self._buf = [np.empty(self.n) for _ in range(4)]

    @classmethod
    def from_config(cls, slam, num_particles: int | None = None, seed: int | None = None) -> "ParticleFilter":
        return cls(num_particles or slam.num_particles, ActionModel.from_config(slam),
                   SensorModel.from_config(slam), slam.alpha_slow, slam.alpha_fast,
                   slam.lost_threshold, slam.resample_threshold, slam.cluster_radius,
                   slam.random_injection, slam.seed if seed is None else seed,
                   slam.parallel_min_particles)

    # ----- initialisation -------------------------------------------------------------------

    def initialize(self, pose, sigma_xy: float = 0.0, sigma_theta: float = 0.0) -> None:
        """Every particle at ``pose`` (x, y, theta), or normally spread around it."""
        px, py, pt = (float(v) for v in pose)
        self.set_particles(np.column_stack([
            px + sigma_xy * self.rng.standard_normal(self.n),
            py + sigma_xy * self.rng.standard_normal(self.n),
            pt + sigma_theta * self.rng.standard_normal(self.n)]))

    def set_particles(self, poses) -> None:
        """Particles at ``poses`` (n, 3), equally weighted."""
        p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if p.shape[0] != self.n:
            raise ValueError(f"expected {self.n} poses, got {p.shape[0]}")
        self.x, self.y = p[:, 0].copy(), p[:, 1].copy()
        self.theta = wrap_angle(p[:, 2])
        self.parent_x, self.parent_y, self.parent_theta = self.x.copy(), self.y.copy(), self.theta.copy()
        self.weights = np.full(self.n, 1.0 / self.n)
        self.w_slow = self.w_fast = 0.0
        self.estimate = self._estimate()

    def resize(self, num_particles: int) -> None:
        """Draw ``num_particles`` from the current cloud by low-variance resampling (a global
        localization's large cloud, once converged, down to the tracking count)."""
        idx = low_variance_indices(self.weights, self.rng.random(), int(num_particles))
        self.n = int(num_particles)
        self.x, self.y, self.theta = self.x[idx], self.y[idx], self.theta[idx]
        self.parent_x, self.parent_y, self.parent_theta = self.x.copy(), self.y.copy(), self.theta.copy()
        self.weights = np.full(self.n, 1.0 / self.n)
        self._buf = [np.empty(self.n) for _ in range(4)]
        self.estimate = self._estimate()

    # ----- the update -----------------------------------------------------------------------

    @property
    def threaded(self) -> bool:
        """Whether updates run on all of numba's threads."""
        return 0 < self.parallel_min_particles <= self.n

    @property
    def lost(self) -> bool:
        return self.w_slow > 0 and self.w_fast / self.w_slow < self.lost_threshold

    def effective_sample_size(self) -> float:
        return float(1.0 / np.sum(self.weights ** 2))

    def update(self, motion: Motion, rays: Rays | None) -> Estimate:
        """Resample, move every particle by ``motion``, weigh by ``rays`` (None: action only)."""
        n = self.n
        resample = (self.resample_threshold >= 1.0
                    or self.effective_sample_size() < self.resample_threshold * n)
        if resample:
            parents = low_variance_indices(self.weights, self.rng.random())
            prior_logw = np.zeros(n)
        else:
            parents = np.arange(n)
            prior_logw = np.log(self.weights)
        noise = self.rng.standard_normal((3, n))
        out_x, out_y, out_t, out_logw = self._buf
        use_sensor = rays is not None and len(rays) > 0
        if use_sensor:
            f = self.sensor.field
            ex, ey, dx, dy = rays.ex, rays.ey, rays.dx, rays.dy
            table, width, height, ox, oy, cpm = (f.table, f.width, f.height, f.origin_x,
                                                 f.origin_y, f.cells_per_meter)
        else:
            ex = ey = dx = dy = table = np.zeros(1, np.float32)
            width = height = 1
            ox = oy = 0.0
            cpm = 1.0
        kernel = _update_parallel if self.threaded else _update_serial
        m = (float(motion.rot1), float(motion.trans), float(motion.rot2), float(motion.std_rot1),
             float(motion.std_trans), float(motion.std_rot2))
        kernel(parents, prior_logw, self.x, self.y, self.theta, noise, m, use_sensor,
               self.sensor.kind_id, ex, ey, dx, dy, table, width, height, ox, oy, cpm,
               out_x, out_y, out_t, out_logw)
        self.parent_x, self.parent_y, self.parent_theta = self.x[parents], self.y[parents], self.theta[parents]
        self.x, out_x = out_x, self.x
        self.y, out_y = out_y, self.y
        self.theta, out_t = out_t, self.theta
        self._buf = [out_x, out_y, out_t, out_logw]
        self.injected = 0
        if use_sensor and resample:
            self._inject(out_logw, rays)
        log_mean = _normalize(out_logw, self.weights)
        if use_sensor:
            self._track_fit(self.sensor.fit(log_mean, len(rays)))
        self.estimate = self._estimate()
        return self.estimate

    def _track_fit(self, fit: float) -> None:
        if self.w_slow <= 0.0:
            self.w_slow = self.w_fast = fit
        else:
            self.w_slow += self.alpha_slow * (fit - self.w_slow)
            self.w_fast += self.alpha_fast * (fit - self.w_fast)

    def _inject(self, logw: np.ndarray, rays: Rays) -> None:
        """Augmented MCL: replace a share ``1 - w_fast / w_slow`` of the particles by random ones."""
        if not self.random_injection or self.sampler is None or self.w_slow <= 0.0:
            return
        p = max(0.0, 1.0 - self.w_fast / self.w_slow)
        k = int(self.rng.binomial(self.n, p)) if p > 0 else 0
        if k == 0:
            return
        which = self.rng.choice(self.n, size=k, replace=False)
        poses = self.sampler(k, self.rng)
        self.x[which], self.y[which], self.theta[which] = poses[:, 0], poses[:, 1], poses[:, 2]
        self.parent_x[which], self.parent_y[which], self.parent_theta[which] = poses[:, 0], poses[:, 1], poses[:, 2]
        logw[which] = self.sensor.log_likelihood(poses[:, 0], poses[:, 1], poses[:, 2], rays)
        self.injected = k

    def _estimate(self) -> Estimate:
        return Estimate(*_cluster_estimate(self.x, self.y, self.theta, self.weights, self.cluster_radius))
