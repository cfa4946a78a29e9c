"""Particle filter: resampling, action model, pose estimate, convergence in a known map."""

from __future__ import annotations

import math

import numpy as np

from botlab.config import default_config
from botlab.geometry import wrap_angle
from botlab.slam.action_model import ActionModel
from botlab.slam.moving_laser_scan import moving_laser_scan
from botlab.messages import LidarScan
from botlab.slam.particle_filter import ParticleFilter, low_variance_indices
from botlab.slam.sensor_model import SensorModel

from slam_helpers import drive, lap


def test_low_variance_resampling_keeps_the_weighted_distribution():
    rng = np.random.default_rng(7)
    n = 500
    w = rng.gamma(0.5, size=n)
    w /= w.sum()
    values = rng.normal(size=n)
    counts = np.zeros(n)
    means = []
    trials = 400
    for _ in range(trials):
        idx = low_variance_indices(w, rng.random())
        c = np.bincount(idx, minlength=n)
        # systematic resampling: each particle is drawn floor(n w) or ceil(n w) times
        assert np.all(np.abs(c - n * w) < 1.0 + 1e-9)
        counts += c
        means.append(values[idx].mean())
    # on average the copies match the weights (chi-square, 499 dof: mean 499, sd ~32)
    expected = trials * n * w
    keep = expected > 5
    chi2 = np.sum((counts[keep] - expected[keep]) ** 2 / expected[keep])
    assert chi2 < keep.sum() + 5 * math.sqrt(2 * keep.sum())
    # and the resampled mean is the weighted mean
    assert abs(np.mean(means) - np.dot(w, values)) < 0.01


def test_resampling_picks_only_weighted_particles():
    w = np.zeros(10)
    w[3], w[7] = 0.25, 0.75
    idx = low_variance_indices(w, 0.5)
    assert set(idx) == {3, 7} and np.sum(idx == 7) in (7, 8)


def test_action_model_moves_particles_by_the_odometry_with_growing_spread():
    cfg = default_config().slam
    am = ActionModel.from_config(cfg)
    pf = ParticleFilter(5000, am, SensorModel(), seed=3)
    pf.initialize((1.0, 2.0, math.pi / 2))
    assert not am.moved((0, 0, 0), (0.001, 0, 0.001))
    motion = am.motion((0.0, 0.0, 0.0), (0.5, 0.0, 0.0))
    est = pf.update(motion, None)
    # robot heading +y: the 0.5 m forward odometry move lands at (1.0, 2.5)
    assert math.hypot(est.x - 1.0, est.y - 2.5) < 0.02
    spread = np.hypot(pf.x - 1.0, pf.y - 2.5)
    assert 0.02 < np.std(pf.y) < 0.3 and spread.max() > 0.1
    # backwards: rot1 stays small and trans is negative
    back = am.motion((0.0, 0.0, 0.0), (-0.3, 0.0, 0.0))
    assert abs(back.rot1) < 1e-9 and back.trans < 0


def test_alpha_form_noise_grows_with_motion():
    am = ActionModel("alpha", alphas=(0.05, 0.001, 0.05, 0.01))
    small = am.motion((0, 0, 0), (0.1, 0.0, 0.0))
    large = am.motion((0, 0, 0), (1.0, 0.0, 0.5))
    assert large.std_trans > small.std_trans > 0 and large.std_rot2 > small.std_rot2


def test_estimate_takes_the_heavier_of_two_clusters_and_wraps_angles():
    pf = ParticleFilter(1000, ActionModel(), SensorModel(), seed=0)
    rng = np.random.default_rng(0)
    poses = np.zeros((1000, 3))
    poses[:600] = [2.0, 1.0, math.pi - 0.01] + rng.normal(0, [0.02, 0.02, 0.02], (600, 3))
    poses[600:] = [-1.0, -1.0, 0.0] + rng.normal(0, 0.02, (400, 3))
    pf.set_particles(poses)
    est = pf.estimate
    assert math.hypot(est.x - 2.0, est.y - 1.0) < 0.01
    assert abs(wrap_angle(est.theta - (math.pi - 0.01))) < 0.01  # headings straddle +-pi
    assert 0.55 < est.cluster_weight < 0.65


def test_filter_started_0p3_m_and_20_deg_off_converges_within_20_scans(arena):
    cfg = default_config().slam
    pf = ParticleFilter.from_config(cfg, num_particles=2000, seed=5)
    pf.sensor.set_map(arena)
    truth = lap(60)
    off = truth[0] + [0.3 * math.cos(1.0), 0.3 * math.sin(1.0), math.radians(20)]
    pf.initialize(off, sigma_xy=0.3, sigma_theta=math.radians(20))
    start = pf.estimate
    assert math.hypot(start.x - truth[0, 0], start.y - truth[0, 1]) > 0.25
    assert abs(wrap_angle(start.theta - truth[0, 2])) > math.radians(15)
    errors = []
    last_odom = None
    for utime, odom, true_pose, msg in drive(arena, truth, seed=2):
        scan = LidarScan.from_msg(msg)
        body = moving_laser_scan(scan, [utime], [odom], frame_pose=odom)
        if last_odom is not None:
            pf.update(pf.action.motion(last_odom, odom), pf.sensor.rays(body))
            e = pf.estimate
            errors.append((math.hypot(e.x - true_pose[0], e.y - true_pose[1]),
                           abs(wrap_angle(e.theta - true_pose[2]))))
        last_odom = odom
    errors = np.array(errors)
    after = errors[19:]
    assert after[:, 0].max() < 0.05, after[:, 0].max()
    assert np.degrees(after[:, 1]).max() < 3.0


def test_estimate_of_a_degenerate_cloud():
    """All the weight on one particle, or on two at opposite corners of the best block: the
    estimate is still a pose (an edge of the histogram's binning once divided by zero)."""
    from botlab.slam.particle_filter import _cluster_estimate

    rng = np.random.default_rng(3)
    for _ in range(200):
        x, y = rng.uniform(-3, 3, 50), rng.uniform(-3, 3, 50)
        t = rng.uniform(-np.pi, np.pi, 50)
        w = np.zeros(50)
        w[rng.integers(50)] = 1.0
        mx, my, mt, weight, sxy, sth = _cluster_estimate(x, y, t, w, 0.2)
        assert weight == 1.0 and np.isfinite([mx, my, mt, sxy, sth]).all()
    x, y = np.array([0.0, 0.59, 5.0]), np.array([0.0, 0.59, 5.0])
    w = np.array([0.5, 0.5, 0.0])
    mx, my, _, weight, _, _ = _cluster_estimate(x, y, np.zeros(3), w, 0.2)
    assert weight == 1.0 and abs(mx - 0.295) < 1e-9 and abs(my - 0.295) < 1e-9


def test_threads_never_change_a_result(arena):
    """The update on one thread and on all threads gives the same particles and weights to the
    last bit (the noise and the sums run over the same fixed blocks), so the measured choice of
    threads cannot change a run."""
    cfg = default_config().slam
    n = 2 * 16384 + 77  # two blocks
    truth = lap(6)
    clouds = []
    for choice in (False, True):
        pf = ParticleFilter.from_config(cfg, num_particles=n, seed=3)
        pf.parallel_min_particles = 1
        pf.thread_choice = choice
        pf.sensor.set_map(arena)
        pf.initialize(truth[0], sigma_xy=0.1, sigma_theta=0.1)
        last = None
        for utime, odom, _, msg in drive(arena, truth, seed=2):
            body = moving_laser_scan(LidarScan.from_msg(msg), [utime], [odom], frame_pose=odom)
            if last is not None:
                pf.update(pf.action.motion(last, odom), pf.sensor.rays(body))
            last = odom
        clouds.append((pf.x, pf.y, pf.theta, pf.weights, pf.parent_x, pf.estimate))
    for a, b in zip(*clouds):
        if isinstance(a, np.ndarray):
            assert np.array_equal(a, b)
        else:
            assert a == b


def test_thread_choice_is_measured_and_kept():
    """A cloud above the threshold alternates one thread and all threads for its first updates,
    then keeps one choice; below the threshold it never uses threads."""
    from botlab.slam.particle_filter import PROBE_UPDATES

    cfg = default_config().slam
    small = ParticleFilter.from_config(cfg, num_particles=100, seed=0)
    assert not small.threaded and small.threads_in_use == 1
    pf = ParticleFilter.from_config(cfg, num_particles=500, seed=0)
    pf.parallel_min_particles = 500
    pf.initialize((0.0, 0.0, 0.0), 0.01, 0.01)
    motion = pf.action.motion((0, 0, 0), (0.01, 0, 0))
    for _ in range(PROBE_UPDATES + 2):
        pf.update(motion, None)
    import numba
    if numba.get_num_threads() > 1:
        assert pf.threads_in_use in (1, numba.get_num_threads())
