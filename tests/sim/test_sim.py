"""The simulated robot: motors, encoders, drive, collisions, IMU, faults and determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.config import ConfigError, default_config
from botlab.sim.motors import RPM_TO_RAD_S, MotorModel
from botlab.sim.sim import Sim
from botlab.sim.worlds import load_world

CONFIG = default_config()
QUIET = CONFIG.replace(sim={"motor_noise": 0.0, "traction_noise": 0.0})


def _run(sim, left, right, steps):
    r = None
    for _ in range(steps):
        r = sim.step(left, right)
    return r


def test_motor_shape_follows_the_lab_tables():
    """No motion below the dead band, then a straight line to about 250 RPM at full duty,
    different per motor and direction; the right motor is mirrored."""
    left = MotorModel.from_config(CONFIG, "left")
    right = MotorModel.from_config(CONFIG, "right")
    assert left.steady_speed(0.09) == 0.0 and left.steady_speed(-0.09) == 0.0
    full = left.steady_speed(1.0) / RPM_TO_RAD_S
    assert 230 < full < 270
    assert left.steady_speed(1.0) != -left.steady_speed(-1.0)          # per direction
    assert left.steady_speed(0.6) != right.steady_speed(-0.6)          # per motor
    assert right.steady_speed(-0.6) > 0                                # mirrored: -duty is forward
    duties = np.linspace(0.2, 1.0, 9)
    speeds = [left.steady_speed(d) for d in duties]
    assert np.allclose(np.diff(speeds, 2), 0, atol=1e-9)                # linear above the band


def test_first_order_response_reaches_steady_state():
    sim = Sim(QUIET, load_world("hexagon"), 0)
    target = MotorModel.from_config(QUIET, "left").steady_speed(0.5) * sim.wheel_radii[0]
    r = sim.step(0.5, -0.5)
    assert 0 < r.wheel_speeds[0] < 0.5 * target                        # tau = 50 ms, 20 ms step
    r = _run(sim, 0.5, -0.5, 20)
    assert r.wheel_speeds[0] == pytest.approx(target, rel=1e-3)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.integers(1, 30)), min_size=1, max_size=8),
       st.integers(0, 1000))
def test_encoder_ticks_integrate_to_the_true_wheel_travel(commands, seed):
    config = CONFIG
    sim = Sim(config, load_world("hexagon"), seed)
    m_per_tick = config.robot.meters_per_tick
    pol = (config.robot.left_encoder_polarity, config.robot.right_encoder_polarity)
    r0 = sim.reset(seed)
    for left, right, steps in commands:
        for _ in range(steps):
            r = sim.step(left, right)
            rim = np.array(sim.wheel_rotation) * np.array(sim.wheel_radii)
            ticks = np.array([(r.left_ticks - r0.left_ticks) * pol[0],
                              (r.right_ticks - r0.right_ticks) * pol[1]])
            assert np.all(np.abs(ticks * m_per_tick - rim) <= m_per_tick + 1e-12)


def test_dead_reckoning_from_ticks_matches_truth_without_traction_noise():
    """With perfect traction the ticks alone (the lab's odometry equations) give the true path."""
    config = QUIET
    sim = Sim(config, load_world("hexagon"), 3)
    robot = config.robot
    r0 = sim.reset(3)
    x, y, th = r0.pose
    last = (r0.left_ticks, r0.right_ticks)
    rng = np.random.default_rng(0)
    for _ in range(8):
        left, right = rng.uniform(0.15, 0.4), -rng.uniform(0.15, 0.4)
        for _ in range(25):
            r = sim.step(left, right)
            dl = (r.left_ticks - last[0]) * robot.left_encoder_polarity * robot.meters_per_tick
            dr = (r.right_ticks - last[1]) * robot.right_encoder_polarity * robot.meters_per_tick
            last = (r.left_ticks, r.right_ticks)
            dth = (dr - dl) / robot.wheel_base
            x += 0.5 * (dl + dr) * math.cos(th + dth / 2)
            y += 0.5 * (dl + dr) * math.sin(th + dth / 2)
            th += dth
    assert sim.collisions == 0
    tx, ty, tth = sim.pose
    assert math.hypot(x - tx, y - ty) < 0.01
    assert abs(math.remainder(th - tth, 2 * math.pi)) < 0.01


@pytest.mark.parametrize("world", ["maze", "obstacle_arena"])
@settings(max_examples=12, deadline=None)
@given(commands=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.integers(1, 60)),
                         min_size=1, max_size=10), seed=st.integers(0, 10_000))
def test_robot_never_ends_inside_a_wall(world, commands, seed):
    w = load_world(world)
    sim = Sim(CONFIG, w, seed)
    radius = CONFIG.robot.radius
    for left, right, steps in commands:
        for _ in range(steps):
            r = sim.step(left, right)
            assert w.disc_is_free(r.pose[0], r.pose[1], radius)


def test_touching_a_wall_stops_the_robot_and_counts_one_collision():
    w = load_world("square")         # room x in [-0.75, 1.75]; walls 5 cm thick
    sim = Sim(QUIET, w, 0)
    sim.reset(0, pose=(0.0, 0.0, math.pi))            # facing the wall at x = -0.75
    r = _run(sim, 0.6, -0.6, 150)
    assert r.touching and r.collisions == 1
    assert w.disc_is_free(r.pose[0], r.pose[1], QUIET.robot.radius)
    assert r.pose[0] < -0.75 + 0.025 + QUIET.robot.radius + 0.01       # against it
    assert abs(r.pose[1]) < 0.05
    assert abs(r.wheel_speeds[0]) > 0.3                                 # the wheels still spin
    _run(sim, -0.6, 0.6, 25)                                            # back off
    r = _run(sim, 0.6, -0.6, 100)                                       # and hit it again
    assert r.collisions == 2


def test_gyro_reads_rate_plus_bias_and_accel_reads_gravity():
    sim = Sim(CONFIG, load_world("hexagon"), 1)
    still = [sim.step(0.0, 0.0) for _ in range(200)]
    gz = np.array([r.gyro[2] for r in still])
    assert gz.mean() == pytest.approx(CONFIG.sim.gyro_bias, abs=5e-4)
    assert gz.std() == pytest.approx(CONFIG.sim.gyro_noise, rel=0.3)
    assert np.mean([r.accel[2] for r in still]) == pytest.approx(9.81, abs=0.01)
    _run(sim, -0.5, -0.5, 50)                                           # spin up
    th0, t0 = sim.pose[2], sim.utime
    turning = [sim.step(-0.5, -0.5) for _ in range(50)]
    true_rate = math.remainder(sim.pose[2] - th0 + 2 * math.pi * 100, 2 * math.pi)
    rates = np.unwrap([th0] + [r.pose[2] for r in turning])
    true_rate = (rates[-1] - rates[0]) / ((sim.utime - t0) * 1e-6)
    measured = np.mean([r.gyro[2] for r in turning])
    assert measured == pytest.approx(true_rate + CONFIG.sim.gyro_bias, abs=0.01)
    assert abs(true_rate) > 1.0


def test_same_seed_same_run_other_seed_other_run():
    w = load_world("obstacle_arena")

    def trace(seed):
        sim = Sim(CONFIG, w, seed)
        out = []
        for k in range(120):
            r = sim.step(0.4 + 0.2 * math.sin(k / 10), -0.35)
            scan = None if r.scan is None else r.scan.ranges.tobytes()
            out.append((r.pose, r.left_ticks, r.right_ticks, r.gyro, scan))
        return out

    assert trace(7) == trace(7)
    assert trace(7) != trace(8)
    sim = Sim(CONFIG, w, 7)
    first = _run(sim, 0.3, -0.3, 40)
    sim.reset(7)
    assert _run(sim, 0.3, -0.3, 40) == first


def test_weak_wheel_turns_slower_and_slips():
    w = load_world("hexagon")
    normal = Sim(QUIET, w, 0)
    weak = Sim(QUIET.replace(sim={"weak_wheel": "left"}), w, 0)
    a, b = _run(normal, 0.4, -0.4, 50), _run(weak, 0.4, -0.4, 50)
    assert b.wheel_speeds[0] == pytest.approx(a.wheel_speeds[0] * QUIET.sim.weak_wheel_factor, rel=1e-6)
    # the weak wheel's floor travel falls short of its rim travel, so the robot curves left...
    # ...more than its rim speeds alone explain
    rim_rate = (b.wheel_speeds[1] - b.wheel_speeds[0]) / QUIET.sim.wheel_base_true
    rates = np.unwrap([weak.pose[2]] + [weak.step(0.4, -0.4).pose[2] for _ in range(25)])
    assert (rates[-1] - rates[0]) / 0.5 > rim_rate * 1.05


def test_slips_lose_floor_travel_the_encoders_do_not_see():
    w = load_world("hexagon")
    config = QUIET.replace(sim={"slip_probability": 1.0, "slip_fraction": 0.5})
    plain, slipping = Sim(QUIET, w, 0), Sim(config, w, 0)
    a, b = _run(plain, 0.3, -0.3, 60), _run(slipping, 0.3, -0.3, 60)
    assert a.left_ticks == b.left_ticks and a.right_ticks == b.right_ticks
    assert math.hypot(*b.pose[:2]) < math.hypot(*a.pose[:2]) * 0.97


def test_encoder_glitches_gain_or_lose_counts():
    w = load_world("hexagon")
    config = QUIET.replace(sim={"encoder_glitch_probability": 0.2, "encoder_glitch_ticks": 30})
    a, b = Sim(QUIET, w, 0), Sim(config, w, 0)
    ra, rb = _run(a, 0.3, -0.3, 100), _run(b, 0.3, -0.3, 100)
    assert ra.pose == rb.pose
    assert ra.left_ticks != rb.left_ticks or ra.right_ticks != rb.right_ticks
    assert abs(ra.left_ticks - rb.left_ticks) <= 100 * 30


def test_firmware_period_must_fit_in_a_lidar_turn():
    with pytest.raises(ConfigError, match="sim.firmware_rate_hz"):
        Sim(CONFIG.replace(sim={"firmware_rate_hz": 5.0}), load_world("hexagon"))


def test_start_in_a_wall_is_moved_to_the_nearest_free_spot():
    w = load_world("square")
    sim = Sim(CONFIG, w, 0)
    r = sim.reset(0, pose=(0.5, 0.5, 0.0))       # inside the central block
    assert w.disc_is_free(r.pose[0], r.pose[1], CONFIG.robot.radius)
    assert math.hypot(r.pose[0] - 0.5, r.pose[1] - 0.5) < 0.45


def test_teleport_and_gyro_bias_step():
    w = load_world("hexagon")
    sim = Sim(CONFIG, w, 0)
    _run(sim, 0.3, -0.3, 20)
    pose = sim.teleport(0.5, -0.4, 4.0)
    assert pose == pytest.approx((0.5, -0.4, 4.0 - 2 * math.pi))
    assert sim.teleport(10.0, 10.0, 0.0)[:2] != (10.0, 10.0)               # outside: nearest free spot
    sim.reset(0)
    sim.step_gyro_bias(0.1)
    assert sim.gyro_bias == pytest.approx(CONFIG.sim.gyro_bias + 0.1)
    gz = np.mean([sim.step(0.0, 0.0).gyro[2] for _ in range(100)])
    assert gz == pytest.approx(CONFIG.sim.gyro_bias + 0.1, abs=1e-3)
    sim.reset(0)
    assert sim.gyro_bias == CONFIG.sim.gyro_bias
