"""Moving laser scan: per-ray poses interpolated at each ray's time."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, strategies as st

import mbot_lcm_msgs as msgs
from botlab.messages import LidarScan, lidar_cw_angles
from botlab.geometry import wrap_angle
from botlab.geometry import between, compose, interpolate_poses
from botlab.runtime.validation import DEFAULT_LIMITS
from botlab.slam.moving_laser_scan import (
    ODOMETRY_MAX_JUMP,
    ODOMETRY_MAX_SPEED,
    OdometryHistory,
    moving_laser_scan,
)


def lidar_msg(angles_ccw, ranges, times):
    m = msgs.lidar_t()
    m.num_ranges = len(ranges)
    m.ranges = [float(r) for r in ranges]
    m.thetas = [float(t) for t in lidar_cw_angles(angles_ccw)]
    m.times = [int(t) for t in times]
    m.intensities = [0.0] * len(ranges)
    m.utime = int(times[0])
    return m


def test_interpolation_is_linear_and_takes_the_short_way_round():
    t = [0, 100]
    p = [[0.0, 0.0, 3.0], [1.0, 2.0, -3.0]]
    out = interpolate_poses([0, 50, 100, 200, -5], t, p)
    assert np.allclose(out[1, :2], [0.5, 1.0])
    # 3.0 -> -3.0 rad crosses pi, not zero
    assert abs(abs(out[1, 2]) - np.pi) < 1e-9
    assert np.allclose(out[3], p[1]) and np.allclose(out[4], p[0])


def test_rays_of_a_scan_taken_while_driving_end_on_the_wall():
    # The robot drives along +x at 1 m/s for 0.15 s while the lidar turns; a wall at x = 2 m.
    n = 100
    times = np.linspace(0, 150_000, n).astype(np.int64)
    angles = np.linspace(-0.5, 0.5, n)
    xs = times * 1e-6
    ranges = (2.0 - xs) / np.cos(angles)
    scan = LidarScan.from_msg(lidar_msg(angles, ranges, times))
    assert np.allclose(scan.angles, angles, atol=1e-6)
    pose_t = [0, 150_000]
    poses = [[0.0, 0.0, 0.0], [0.15, 0.0, 0.0]]
    ex, _ = moving_laser_scan(scan, pose_t, poses).endpoints()
    assert np.allclose(ex, 2.0, atol=1e-5)
    # a scan taken as if from one pose is wrong by up to 15 cm
    ex_static, _ = moving_laser_scan(scan, [0], [[0.15, 0.0, 0.0]]).endpoints()
    assert np.abs(ex_static - 2.0).max() > 0.1


def test_body_frame_scan_placed_at_the_end_pose_equals_the_map_frame_scan():
    rng = np.random.default_rng(3)
    n = 50
    times = np.linspace(0, 150_000, n).astype(np.int64)
    scan = LidarScan.from_msg(lidar_msg(rng.uniform(-3, 3, n), rng.uniform(0.2, 4, n), times))
    pose_t = [0, 60_000, 150_000]
    poses = [[1.0, 2.0, 0.3], [1.05, 2.02, 0.5], [1.1, 2.1, 0.9]]
    world = moving_laser_scan(scan, pose_t, poses, lidar_offset_x=0.05)
    body = moving_laser_scan(scan, pose_t, poses, lidar_offset_x=0.05, frame_pose=poses[-1])
    placed = body.transformed(poses[-1])
    assert np.allclose(placed.x, world.x) and np.allclose(placed.y, world.y)
    assert np.allclose(wrap_angle(placed.theta - world.theta), 0.0, atol=1e-9)
    assert np.allclose(between(poses[-1], poses[-1:]), 0.0)


def test_a_scan_without_ray_times_uses_its_utime():
    m = lidar_msg([0.0, 1.0], [1.0, 1.0], [0, 0])
    m.utime = 42
    assert list(LidarScan.from_msg(m).times) == [42, 42]


@given(st.floats(-1e5, 1e5), st.floats(-1e5, 1e5), st.floats(-3.0, 3.0), st.integers(1, 30))
def test_an_odometry_reset_is_no_motion_and_later_steps_keep_their_shape(x, y, th, at):
    """Odometry driving a curve, reset at step ``at`` to (x, y, th) far away (more than the
    wheels can drive): the history stands still across the reset, and every later step is the
    raw one (the relative motion kept), so SLAM sees the drive and not the jump."""
    raw = [np.array([0.02 * k, 0.001 * k * k, 0.05 * k]) for k in range(40)]
    jumped = [p if k < at else compose(np.array([x, y, th]), between(raw[at], p)) for k, p in enumerate(raw)]
    assume(np.hypot(*(jumped[at][:2] - raw[at - 1][:2])) > 2.0)
    h = OdometryHistory()
    for k, p in enumerate(jumped):
        h.add(20_000 * k, p)
    _, kept = h.arrays()
    assert h.resets == 1
    assert np.allclose(kept[at], kept[at - 1])
    for k in range(at + 1, 40):
        assert np.allclose(between(kept[k - 1], kept[k]), between(raw[k - 1], raw[k]), atol=1e-9)
    assert np.allclose(kept[:at], raw[:at])
    assert ODOMETRY_MAX_SPEED == DEFAULT_LIMITS.max_odometry_speed


def test_an_odometry_jump_at_the_last_poses_time_is_a_reset_too():
    """A pose 500 km off with the same time as the last one (no time to drive it) is a reset:
    graph SLAM fed it as motion gave iSAM2 an indeterminate system and raised."""
    h = OdometryHistory()
    h.add(1_000_000, (0.4, 0.0, 0.0))
    h.add(1_000_000, (500_000.0, 0.0, 0.0))
    h.add(1_200_000, (500_000.2, 0.0, 0.0))
    _, kept = h.arrays()
    assert h.resets == 1
    assert np.allclose(kept[-1], (0.6, 0.0, 0.0))
    assert ODOMETRY_MAX_JUMP == DEFAULT_LIMITS.max_odometry_jump
