"""The rotating lidar: ranges against closed-form geometry, timing, angles, dropouts."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_geometry import PILLAR, true_distance

from botlab.config import default_config
from botlab.messages import lidar_ccw_angles, lidar_msg
from botlab.sim.lidar import cast_rays, noise_bound
from botlab.sim.sim import Sim

CONFIG = default_config()
FLOAT_TOL = 1e-5  # ranges travel as float32


def _free_pose(room, x, y, radius=0.2):
    a0, a1, b0, b1 = PILLAR
    near_pillar = a0 - radius < x < a1 + radius and b0 - radius < y < b1 + radius
    return room.disc_is_free(x, y, radius) and not near_pillar


def _first_scan(sim, steps=20):
    for _ in range(steps):
        r = sim.step(0.0, 0.0)
        if r.scan is not None:
            return r.scan
    raise AssertionError("no scan")


@settings(max_examples=40, deadline=None)
@given(st.floats(-1.3, 1.3), st.floats(-0.8, 0.8), st.floats(-math.pi, math.pi),
       st.integers(0, 2**31 - 1), st.floats(0.0, 0.1))
def test_ranges_never_exceed_truth_plus_noise_bound(room, x, y, theta, seed, offset):
    if not _free_pose(room, x, y):
        return
    config = CONFIG.replace(robot={"lidar_offset_x": offset})
    sim = Sim(config, room, seed)
    sim.reset(seed, pose=(x, y, theta))
    scan = _first_scan(sim)
    lx, ly = x + offset * math.cos(theta), y + offset * math.sin(theta)
    world_angles = theta + lidar_ccw_angles(scan.thetas)
    truth = np.array([true_distance(lx, ly, a) for a in world_angles])
    bound = noise_bound(config, truth)
    ok = scan.ranges > 0
    assert ok.mean() > 0.5
    assert np.all(scan.ranges[ok] <= truth[ok] + bound[ok] + FLOAT_TOL)
    assert np.all(scan.ranges[ok] >= truth[ok] - bound[ok] - FLOAT_TOL)


def test_noise_free_caster_is_exact(room):
    rng = np.random.default_rng(3)
    angles = rng.uniform(-math.pi, math.pi, 2000)
    d, cos_inc = cast_rays(room, -0.4, 0.3, angles)
    truth = np.array([true_distance(-0.4, 0.3, a) for a in angles])
    assert np.allclose(d, truth, atol=1e-9)
    assert np.all((cos_inc >= 0) & (cos_inc <= 1 + 1e-12))


def test_a_scan_taken_while_turning_is_distorted_like_the_robots(room):
    """Each ray is cast from the pose at its own time: ranges match the truth from the pose
    interpolated at ``times[i]``, and not the truth from the pose at the scan's start."""
    config = CONFIG.replace(sim={"motor_noise": 0.0, "traction_noise": 0.0})
    sim = Sim(config, room, 5)
    sim.reset(5, pose=(-0.5, -0.3, 0.0))
    log_t, log_pose = [sim.utime], [sim.pose]
    scans = []
    for _ in range(150):
        r = sim.step(-0.6, -0.6)          # left back, right forward (mirrored): spin CCW
        log_t.append(r.utime)
        log_pose.append(r.pose)
        if r.scan is not None and r.utime > 1e6:
            scans.append(r.scan)
    t = np.array(log_t, float)
    pose = np.array(log_pose)
    pose[:, 2] = np.unwrap(pose[:, 2])
    assert np.diff(pose[:, 2]).mean() / 0.02 > 2.0          # turning faster than 2 rad/s
    worst_static = 0.0
    for scan in scans:
        ok = scan.ranges > 0
        ti = scan.times.astype(float)
        xi, yi, thi = (np.interp(ti, t, pose[:, k]) for k in range(3))
        angles = thi + lidar_ccw_angles(scan.thetas)
        truth = np.array([true_distance(a, b, c) for a, b, c in zip(xi, yi, angles)])
        bound = noise_bound(config, truth) + 2e-3          # + interpolation between steps
        assert np.all(np.abs(scan.ranges[ok] - truth[ok]) <= bound[ok])
        static = np.array([true_distance(xi[0], yi[0], c) for c in thi[0] + lidar_ccw_angles(scan.thetas)])
        worst_static = max(worst_static, np.abs(scan.ranges[ok] - static[ok]).max())
    assert worst_static > 0.1


def test_scan_timing_angles_and_fields(room):
    sim = Sim(CONFIG, room, 1)
    scans, ends = [], []
    for _ in range(500):                      # 10 s
        r = sim.step(0.0, 0.0)
        if r.scan is not None:
            scans.append(r.scan)
            ends.append(r.utime)
    n = np.array([len(s.ranges) for s in scans])
    assert abs(len(scans) - 10 / CONFIG.lidar.scan_period) <= 2          # ~6.7 Hz
    assert abs(n.mean() - CONFIG.lidar.rays_per_scan) < 5 and n.std() > 0  # ~290, jittered
    for s, published in zip(scans, ends):
        assert np.all(np.diff(s.times) > 0) and np.all(np.diff(s.thetas) > -0.01)
        assert np.all((s.thetas >= 0) & (s.thetas < 2 * math.pi))
        assert s.times[-1] <= s.utime <= published                         # utime: end of turn
        assert np.array_equal(s.intensities > 0, s.ranges > 0)
        m = lidar_msg(s.utime, s.ranges, s.thetas, s.times, s.intensities)
        assert m.num_ranges == len(m.ranges) == len(m.thetas) == len(m.times) == len(m.intensities)
    gaps = np.diff([s.times[0] for s in scans]) * 1e-6
    assert np.all(np.abs(gaps - CONFIG.lidar.scan_period) < 0.02)


def test_dropouts_beyond_max_and_below_min_range(room):
    config = CONFIG.replace(lidar={"max_range": 1.0, "dropout_probability": 0.0,
                                   "grazing_dropout_angle": 1.57})
    sim = Sim(config, room, 2)
    sim.reset(2, pose=(-0.6, 0.0, 0.0))
    scan = _first_scan(sim)
    angles = lidar_ccw_angles(scan.thetas)
    truth = np.array([true_distance(-0.6, 0.0, a) for a in angles])
    assert np.all(scan.ranges[truth > 1.0 + 0.02] == 0)
    assert np.all(scan.ranges[truth < 0.98] > 0)
    # against a wall nearer than min_range everything there reads 0
    config = CONFIG.replace(lidar={"min_range": 0.15, "dropout_probability": 0.0})
    sim = Sim(config, room, 2)
    sim.reset(2, pose=(-1.39, 0.0, 0.0))     # 0.11 m from the left wall
    scan = _first_scan(sim)
    back = np.abs(np.angle(np.exp(1j * (lidar_ccw_angles(scan.thetas) - math.pi)))) < 0.3
    assert np.all(scan.ranges[back] == 0)


def test_grazing_rays_drop(room):
    config = CONFIG.replace(lidar={"dropout_probability": 0.0, "grazing_dropout_angle": 1.2})
    sim = Sim(config, room, 4)
    sim.reset(4, pose=(-1.3, -0.8, 0.0))       # near a corner: long walls seen at grazing angles
    scan = _first_scan(sim)
    angles = lidar_ccw_angles(scan.thetas)
    along_bottom = (np.abs(angles) < 0.15) | (np.abs(angles - math.pi / 2) < 0.15)
    # rays nearly parallel to the two long walls next to the robot hit the far wall head-on,
    # while rays at 10-20 degrees to the bottom wall meet it at more than 1.2 rad from its normal
    shallow = (angles < -0.1) & (angles > -0.35)
    assert np.all(scan.ranges[shallow] == 0)
    assert np.any(scan.ranges[along_bottom] > 0)
