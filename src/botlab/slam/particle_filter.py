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
kernel; no per-particle Python.

Threads: a cloud of at least ``parallel_min_particles`` may run its update on all of numba's
threads (the fused kernel, the random numbers, the normalisation), but only where that is
measured to be faster: its first updates alternate one thread and all threads, timed by the
wall clock, and the filter keeps the faster (threads only when at least 10 % faster), measuring
again every ``REPROBE_UPDATES`` updates, since the machine's load moves. Both ways compute the
same numbers: the noise comes from ``_chunks(n)`` generators, one per fixed block of particles,
and the sums run over the same blocks, so the choice of threads never changes a result.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numba
from numba import njit, prange

from botlab.geometry import compose, wrap_angle
from botlab.runtime.kernel_call import BoundKernel
from botlab.slam.action_model import ActionModel, Motion, sample_motion
from botlab.slam.sensor_model import Field, Rays, SensorModel, pose_log_likelihood

CHUNK_PARTICLES = 16384  # particles per block of the noise generators and of the sums
MAX_CHUNKS = 16
PROBE_UPDATES = 8        # updates timed (alternately) before the thread choice
REPROBE_UPDATES = 500    # updates between two measurements
_POOL: ThreadPoolExecutor | None = None


def _chunks(n: int) -> np.ndarray:
    """Bounds of the fixed blocks of a cloud of ``n`` (one block below 2 * CHUNK_PARTICLES)."""
    k = max(1, min(MAX_CHUNKS, n // CHUNK_PARTICLES))
    return np.linspace(0, n, k + 1).astype(np.int64)


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        threads = numba.config.NUMBA_NUM_THREADS  # type: ignore[attr-defined]  # numba sets it at run time
        _POOL = ThreadPoolExecutor(max_workers=max(1, threads), thread_name_prefix="pf-noise")
    return _POOL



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


class Cloud(NamedTuple):
    """Particle poses as the kernels take them: ``x``, ``y`` (m), ``theta`` (rad)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray


class Resampled(NamedTuple):
    """What resampling chose: each new particle's ``parent`` (an index into the cloud) and its
    prior log-weight."""

    parents: np.ndarray
    prior_logw: np.ndarray


class Posterior(NamedTuple):
    """What the update kernel writes: the moved cloud, its log-weights and the poses each
    particle came from."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    logw: np.ndarray
    parent_x: np.ndarray
    parent_y: np.ndarray
    parent_theta: np.ndarray


@njit(cache=True, fastmath=True)
def _update_range(span, resampled, cloud, noise, motion, rays, field, out):
    """Particles ``span[0]`` to ``span[1]`` (end excluded): each moved from its parent in the
    :class:`Cloud` by the :class:`~botlab.slam.action_model.Motion` with its standard normals
    (column ``i`` of the (3, n) ``noise``), weighed by the
    :class:`~botlab.slam.sensor_model.Rays` on the :class:`~botlab.slam.sensor_model.Field`
    (not at all when there are none), into the :class:`Posterior` ``out``.

    The records' arrays are taken out once, before the loop: numba keeps them loop-invariant
    then, and a parallel loop calling this loses no writes (numba issue 7135)."""
    parents, prior_logw = resampled.parents, resampled.prior_logw
    px, py, pt = cloud.x, cloud.y, cloud.theta
    out_x, out_y, out_t, out_logw = out.x, out.y, out.theta, out.logw
    par_x, par_y, par_t = out.parent_x, out.parent_y, out.parent_theta
    use_sensor = rays.ex.size > 0
    ox, oy, cpm = field.origin_x, field.origin_y, field.cells_per_meter
    for i in range(span[0], span[1]):
        j = parents[i]
        par_x[i] = px[j]
        par_y[i] = py[j]
        par_t[i] = pt[j]
        x, y, t = sample_motion(px[j], py[j], pt[j], motion, noise[0, i], noise[1, i], noise[2, i])
        out_x[i] = x
        out_y[i] = y
        out_t[i] = t
        ll = 0.0
        if use_sensor:
            ll = pose_log_likelihood(np.float32((x - ox) * cpm), np.float32((y - oy) * cpm),
                                     np.float32(math.cos(t)), np.float32(math.sin(t)), rays, field)
        out_logw[i] = prior_logw[j] + ll


# Two kernels, not one function compiled twice: Numba's cache keys on the Python function, so a
# serial and a parallel build of the same function would overwrite each other's cache entry.
@njit(cache=True)
def _update_serial(resampled, cloud, noise, motion, rays, field, out):
    """:func:`_update_range` over every particle."""
    _update_range((0, resampled.parents.size), resampled, cloud, noise, motion, rays, field, out)


@njit(cache=True, parallel=True)
def _update_parallel(resampled, cloud, noise, motion, rays, field, out, threads):
    """:func:`_update_range` over one share of the particles for each of ``threads``."""
    n = resampled.parents.size
    k = threads
    for c in prange(k):
        _update_range((c * n // k, (c + 1) * n // k), resampled, cloud, noise, motion, rays, field, out)


@njit(cache=True, inline="always")
def _block_max(logw, a, b):
    m = -np.inf
    for i in range(a, b):
        if logw[i] > m:
            m = logw[i]
    return m


@njit(cache=True, fastmath=False, inline="always")
def _block_exp(logw, out_w, m, a, b):
    total = 0.0
    for i in range(a, b):
        out_w[i] = math.exp(logw[i] - m)
        total += out_w[i]
    return total


@njit(cache=True, inline="always")
def _block_scale(out_w, f, a, b):
    for i in range(a, b):
        out_w[i] *= f


@njit(cache=True, inline="always")
def _combined_max(part):
    m = -np.inf
    for k in range(part.size):
        if part[k] > m:
            m = part[k]
    return m


# As the update kernel: a serial and a parallel twin over the same blocks (``_chunks``), so
# both give the same sums to the last bit.
@njit(cache=True)
def _normalize_serial(logw, out_w, bounds):
    """Weights from log-weights; returns log of the mean unnormalised weight."""
    k = bounds.size - 1
    part = np.empty(k)
    for c in range(k):
        part[c] = _block_max(logw, bounds[c], bounds[c + 1])
    m = _combined_max(part)
    for c in range(k):
        part[c] = _block_exp(logw, out_w, m, bounds[c], bounds[c + 1])
    total = part.sum()
    for c in range(k):
        _block_scale(out_w, 1.0 / total, bounds[c], bounds[c + 1])
    return m + math.log(total / logw.size)


@njit(cache=True, parallel=True)
def _normalize_parallel(logw, out_w, bounds):
    """:func:`_normalize_serial` over the blocks in parallel."""
    k = bounds.size - 1
    part = np.empty(k)
    for c in prange(k):
        part[c] = _block_max(logw, bounds[c], bounds[c + 1])
    m = _combined_max(part)
    for c in prange(k):
        part[c] = _block_exp(logw, out_w, m, bounds[c], bounds[c + 1])
    total = part.sum()
    for c in prange(k):
        _block_scale(out_w, 1.0 / total, bounds[c], bounds[c + 1])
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


# what the kernel reads when a step has no scan: no rays, of the same types as a scan's, so that
# one compiled kernel serves both
_NO_RAYS = Rays(*(np.zeros(0, np.float32),) * 4)
_NO_FIELD = Field(np.zeros(1, np.float32), 1, 1, 0.0, 0.0, 1.0, 0)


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
        # Clouds this large may run on all of numba's threads, where measured faster (0: never).
        # Smaller ones stay on one: a threaded update waits on whichever thread lost its core.
        self.parallel_min_particles = int(parallel_min_particles)
        self._use_threads = False
        # None: threads where measured faster; True / False: always / never (for benchmarks)
        self.thread_choice: bool | None = None
        self._probe: list[list[float]] = [[], []]  # wall seconds of updates on one / all threads
        self._since_probe = 0
        self.rng = np.random.default_rng(seed)
        self._noise_rngs: list[np.random.Generator] = []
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
        self._bounds = _chunks(self.n)
        # numba's typing of the update's seven records was a tenth of an update of 100 particles
        self._update_serial = BoundKernel(_update_serial)
        self._update_parallel = BoundKernel(_update_parallel)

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

    def move(self, delta) -> None:
        """Every particle (and its parent) carried by the rigid motion ``delta`` (x, y, theta)
        of the map frame, p -> delta ⊕ p; the weights stay."""
        p = compose(delta, np.column_stack((self.x, self.y, self.theta)))
        self.x, self.y, self.theta = (np.ascontiguousarray(p[:, k]) for k in range(3))
        q = compose(delta, np.column_stack((self.parent_x, self.parent_y, self.parent_theta)))
        self.parent_x, self.parent_y, self.parent_theta = (np.ascontiguousarray(q[:, k]) for k in range(3))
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
        self._bounds = _chunks(self.n)
        self._noise_rngs = []
        self._probe, self._since_probe = [[], []], 0
        self.estimate = self._estimate()

    # ----- the update -----------------------------------------------------------------------

    @property
    def threaded(self) -> bool:
        """Whether the cloud is large enough that updates may run on all of numba's threads."""
        return 0 < self.parallel_min_particles <= self.n and numba.get_num_threads() > 1

    @property
    def threads_in_use(self) -> int:
        """Threads the next update runs on (after the measurement: the faster choice)."""
        on = self._use_threads if self.thread_choice is None else self.thread_choice
        return numba.get_num_threads() if self.threaded and on else 1

    def _choose_threads(self) -> bool:
        """Whether this update runs threaded: alternate while measuring, then the faster."""
        if not self.threaded:
            return False
        if self.thread_choice is not None:
            return self.thread_choice
        if self._since_probe >= REPROBE_UPDATES:
            self._probe, self._since_probe = [[], []], 0
        if len(self._probe[1]) < PROBE_UPDATES // 2:
            return len(self._probe[0]) > len(self._probe[1])
        self._since_probe += 1
        return self._use_threads

    def _record(self, threaded: bool, seconds: float) -> None:
        probe = self._probe
        if len(probe[1]) < PROBE_UPDATES // 2 and self.threaded and self.thread_choice is None:
            probe[int(threaded)].append(seconds)
            if len(probe[1]) == PROBE_UPDATES // 2:
                self._use_threads = float(np.median(probe[1])) < 0.9 * float(np.median(probe[0]))

    def _noise(self, threaded: bool) -> np.ndarray:
        """(3, n) standard normal noise, one generator per block (``_chunks``), the blocks
        filled on the thread pool when ``threaded`` (numpy's generators release the GIL)."""
        n = self.n
        bounds = self._bounds
        if bounds.size == 2:
            return self.rng.standard_normal((3, n))
        if len(self._noise_rngs) != bounds.size - 1:
            seeds = self.rng.integers(0, 2**63, size=bounds.size - 1)
            self._noise_rngs = [np.random.default_rng(int(v)) for v in seeds]
        noise = np.empty((3, n))

        def fill(k: int) -> None:
            g = self._noise_rngs[k]
            for r in range(3):
                g.standard_normal(out=noise[r, bounds[k]:bounds[k + 1]])

        if threaded:
            list(_pool().map(fill, range(bounds.size - 1)))
        else:
            for k in range(bounds.size - 1):
                fill(k)
        return noise

    @property
    def lost(self) -> bool:
        return self.w_slow > 0 and self.w_fast / self.w_slow < self.lost_threshold

    def effective_sample_size(self) -> float:
        return float(1.0 / np.sum(self.weights ** 2))

    def update(self, motion: Motion, rays: Rays | None) -> Estimate:
        """Resample, move every particle by ``motion``, weigh by ``rays`` (None: action only)."""
        if not 0 < self.parallel_min_particles <= self.n:
            return self._update(motion, rays, False)
        threaded = self._choose_threads()
        t0 = time.perf_counter()
        estimate = self._update(motion, rays, threaded)
        self._record(threaded, time.perf_counter() - t0)
        return estimate

    def _update(self, motion: Motion, rays: Rays | None, threaded: bool) -> Estimate:
        n = self.n
        resample = (self.resample_threshold >= 1.0
                    or self.effective_sample_size() < self.resample_threshold * n)
        if resample:
            parents = low_variance_indices(self.weights, self.rng.random())
            prior_logw = np.zeros(n)
        else:
            parents = np.arange(n, dtype=np.int64)
            prior_logw = np.log(self.weights)
        noise = self._noise(threaded)
        out_x, out_y, out_t, out_logw = self._buf
        scored = rays if rays is not None and rays.n_rays > 0 else None
        self.parent_x, self.parent_y, self.parent_theta = np.empty(n), np.empty(n), np.empty(n)
        # The kernel runs on the entry point of its first call's types (BoundKernel, with no key):
        # every array below is made here, by the sensor model, or brought to those types.
        cloud = Cloud(*(np.ascontiguousarray(a, np.float64) for a in (self.x, self.y, self.theta)))
        scan = _NO_RAYS if scored is None else Rays(*(np.ascontiguousarray(a, np.float32) for a in scored))
        args = (Resampled(parents, prior_logw), cloud, noise, Motion._make(map(float, motion)), scan,
                _NO_FIELD if scored is None else self.sensor.require_field(),
                Posterior(out_x, out_y, out_t, out_logw, self.parent_x, self.parent_y, self.parent_theta))
        if threaded:
            self._update_parallel((), *args, numba.get_num_threads())
        else:
            self._update_serial((), *args)
        self.x, out_x = out_x, self.x
        self.y, out_y = out_y, self.y
        self.theta, out_t = out_t, self.theta
        self._buf = [out_x, out_y, out_t, out_logw]
        self.injected = 0
        if scored is not None and resample:
            self._inject(out_logw, scored)
        log_mean = (_normalize_parallel if threaded else _normalize_serial)(out_logw, self.weights, self._bounds)
        if scored is not None:
            self._track_fit(self.sensor.fit(log_mean, scored.n_rays))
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
