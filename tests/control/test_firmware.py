"""The firmware loop on the simulated MBot: speeds, timeouts, raw duties, polarity, saturation."""

from __future__ import annotations

import math

import pytest

from botlab.config import default_config
from botlab.control.firmware import Firmware
from botlab.sim.sim import Sim
from botlab.sim.worlds import load_world

PERIOD_US = 20_000


def _loop(cfg, fw: Firmware, sim: Sim, seconds: float, on_step=None):
    r = sim.step(0.0, 0.0)
    for k in range(round(seconds * 1e6 / PERIOD_US)):
        if on_step:
            on_step(k, r.utime)
        duties = fw.step(r.utime, r.left_ticks, r.right_ticks, r.gyro[2])
        r = sim.step(*duties)
    return r


@pytest.fixture
def setup():
    cfg = default_config()
    sim = Sim(cfg, load_world("hexagon"), seed=3)
    return cfg, Firmware(cfg), sim


def test_drives_at_the_commanded_body_speeds(setup):
    cfg, fw, sim = setup
    fw.on_motor_command(0.3, 0.5, 0)
    _loop(cfg, fw, sim, 1.5, lambda k, t: fw.on_motor_command(0.3, 0.5, t))
    ws = fw.wheel_state
    v = 0.5 * (ws["left_speed"] + ws["right_speed"])
    w = (ws["right_speed"] - ws["left_speed"]) / cfg.robot.wheel_base
    assert v == pytest.approx(0.3, abs=0.02) and w == pytest.approx(0.5, abs=0.12)   # one tick is 0.055 rad/s
    assert ws["left_setpoint"] == pytest.approx(0.3 - 0.5 * cfg.robot.wheel_base / 2)
    x, y, th = fw.pose
    tx, ty, tth = sim.pose
    # Dead reckoning over 0.45 m; the floor's traction noise is what the encoders cannot see.
    assert math.hypot(x - tx, y - ty) < 0.03 and abs(th - tth) < 0.1


def test_a_command_older_than_the_timeout_stops_the_robot(setup):
    cfg, fw, sim = setup
    fw.on_motor_command(0.3, 0.0, sim.utime)   # sent once, never again
    r = _loop(cfg, fw, sim, cfg.velocity_controller.command_timeout + 0.5)
    assert fw.wheel_state["left_setpoint"] == 0.0 and fw.wheel_state["left_pwm"] == 0.0
    assert abs(r.wheel_speeds[0]) < 1e-3


def test_raw_duties_reach_the_driver_with_motor_polarity(setup):
    cfg, fw, sim = setup
    fw.on_pwm_command(0.5, 0.5, 0)
    fw.step(0, 0, 0, 0.0)
    left, right = fw.step(PERIOD_US, 0, 0, 0.0)
    assert left == pytest.approx(0.5 * cfg.robot.left_motor_polarity)
    assert right == pytest.approx(0.5 * cfg.robot.right_motor_polarity)
    r = _loop(cfg, fw, sim, 0.5, lambda k, t: fw.on_pwm_command(0.5, 0.5, t))
    assert r.wheel_speeds[0] > 0.3 and r.wheel_speeds[1] > 0.3   # both wheels forward
    fw.on_motor_command(0.0, 0.0, r.utime)                      # back to the controllers
    _loop(cfg, fw, sim, 0.3)
    assert fw.wheel_state["left_pwm"] == 0.0


def test_reset_odometry(setup):
    _, fw, _ = setup
    fw.on_reset_odometry(1.0, 2.0, 3.0)
    assert fw.pose == pytest.approx((1.0, 2.0, 3.0))


def test_integrator_stays_within_its_limit_with_stalled_wheels():
    # Encoders that never move (wheels held): the duty saturates, the integrator stays clamped.
    cfg = default_config().replace(wheel_controller={"integrator_band": 1e6})
    fw = Firmware(cfg)
    for k in range(500):
        fw.on_motor_command(0.5, 0.0, k * PERIOD_US)
        left, right = fw.step(k * PERIOD_US, 0, 0, 0.0)
        for wc in (fw.left, fw.right):
            assert abs(wc.state.integrator) <= cfg.wheel_controller.integrator_limit + 1e-12
        assert abs(left) <= 1.0 and abs(right) <= 1.0
    assert fw.left.state.integrator == pytest.approx(cfg.wheel_controller.integrator_limit)
