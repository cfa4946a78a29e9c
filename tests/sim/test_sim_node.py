"""The sim node on the bus: the MBot's channels, commands, determinism of logs, the lab's maps."""

from __future__ import annotations

import math
from collections import defaultdict

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.messages import CHANNEL_TYPES, channels
from botlab.runtime.bus import MEMQ
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.realtime import RealtimeRunner
from botlab.runtime.recorder import LogRecorder
from botlab.sim.sim_node import SimNode
from botlab.sim.worlds import load_world

CONFIG = default_config()
PUBLISHED = (channels.MBOT_ENCODERS, channels.MBOT_IMU, channels.ODOMETRY, channels.MBOT_TIMESYNC,
             channels.LIDAR, channels.TRUE_POSE, channels.MBOT_WHEEL_SPEEDS)


class Driver(Node):
    """Sends ``MBOT_MOTOR_COMMAND`` at 20 Hz from a function of time (s -> (v, w))."""

    def __init__(self, command) -> None:
        super().__init__()
        self.command = command
        self.t0 = None
        self.every(0.05, self.tick)

    def tick(self, utime: int) -> None:
        self.t0 = utime if self.t0 is None else self.t0
        v, w = self.command((utime - self.t0) * 1e-6)
        m = msgs.mbot_motor_command_t()
        m.utime, m.trans_v, m.angular_v = utime, v, w
        self.publish(channels.MBOT_MOTOR_COMMAND, m)


class Listener(Node):
    """Keeps every message of the given channels, decoded, as sent (unchecked: a node's own
    checks would hold back a reset odometry's jump until the new track holds)."""

    def __init__(self, names=PUBLISHED) -> None:
        super().__init__()
        self.names = names
        self.got: dict[str, list] = defaultdict(list)

    def attach(self, bus, clock, call_at=None) -> None:
        super().attach(bus, clock, call_at)
        for ch in self.names:
            bus.subscribe(ch, CHANNEL_TYPES[ch], lambda m, ch=ch: self.got[ch].append(m))


def _wander(t: float) -> tuple[float, float]:
    return 0.2 + 0.1 * math.sin(t), 0.8 * math.sin(0.7 * t)


def test_the_node_publishes_what_the_mbot_publishes():
    listener = Listener()
    node = SimNode(CONFIG, "hexagon", seed=1)
    runner = LockstepRunner([node, Driver(_wander), listener])
    runner.run_for(2.0)
    runner.stop()
    got = listener.got
    for ch in PUBLISHED:
        assert got[ch], ch
    assert len(got[channels.MBOT_ENCODERS]) == 100                     # 50 Hz
    assert all(len(got[ch]) == 100 for ch in (channels.MBOT_IMU, channels.ODOMETRY, channels.TRUE_POSE,
                                              channels.MBOT_TIMESYNC, channels.MBOT_WHEEL_SPEEDS))
    assert 12 <= len(got[channels.LIDAR]) <= 14                          # ~6.7 Hz
    enc = got[channels.MBOT_ENCODERS]
    for a, b in zip(enc, enc[1:]):
        assert b.left_delta == b.leftticks - a.leftticks and b.right_delta == b.rightticks - a.rightticks
        assert b.utime - a.utime == 20_000
    # the mirrored right motor counts down while its wheel turns forward
    assert enc[-1].leftticks > 0 > enc[-1].rightticks
    scan = got[channels.LIDAR][-1]
    assert scan.num_ranges == len(scan.thetas) == len(scan.times) > 250
    assert all(0 <= t < 2 * math.pi for t in scan.thetas)
    imu = got[channels.MBOT_IMU][-1]
    assert imu.accel[2] == pytest.approx(9.81, abs=0.1)


def test_commands_drive_the_robot_and_odometry_follows_it():
    for v, w in ((0.2, 0.0), (0.0, 1.0), (0.25, 0.6)):
        listener = Listener((channels.ODOMETRY, channels.TRUE_POSE))
        node = SimNode(CONFIG, "hexagon", seed=2)
        runner = LockstepRunner([node, Driver(lambda t, v=v, w=w: (v, w)), listener])
        runner.run_for(3.0)
        odo, true = listener.got[channels.ODOMETRY][-1], listener.got[channels.TRUE_POSE][-1]
        if w == 0.0:
            assert true.x == pytest.approx(0.55, abs=0.08) and abs(true.y) < 0.05
        else:
            assert true.theta != pytest.approx(0.0, abs=0.5)                  # turned CCW
        assert math.hypot(odo.x - true.x, odo.y - true.y) < 0.03
        assert abs(math.remainder(odo.theta - true.theta, 2 * math.pi)) < 0.05
        assert node.reading.collisions == 0


def test_raw_duty_and_reset_odometry():
    node = SimNode(CONFIG, "hexagon", seed=3)
    listener = Listener((channels.ODOMETRY, channels.TRUE_POSE))
    runner = LockstepRunner([node, listener])

    class Pwm(Node):
        def __init__(self):
            super().__init__()
            self.every(0.1, self.tick)

        def tick(self, utime):
            m = msgs.mbot_motor_pwm_t()
            m.utime, m.left_motor_pwm, m.right_motor_pwm = utime, 0.4, 0.4   # positive forward
            self.publish(channels.MBOT_MOTOR_PWM, m)

    runner.add(Pwm())
    runner.run_for(1.5)
    true = listener.got[channels.TRUE_POSE][-1]
    assert true.x > 0.3 and abs(true.y) < 0.1
    reset = msgs.reset_odometry_t()
    reset.x, reset.y, reset.theta = 1.0, -2.0, 0.5
    runner.bus.publish(channels.RESET_ODOMETRY, reset)
    runner.run_for(0.05)
    odo = listener.got[channels.ODOMETRY][-1]
    assert math.hypot(odo.x - 1.0, odo.y + 2.0) < 0.05 and odo.theta == pytest.approx(0.5, abs=0.02)


def _record(path, seed, world="obstacle_arena"):
    runner = LockstepRunner([SimNode(CONFIG, world, seed=seed), Driver(_wander),
                             LogRecorder(path, channels.LAB_LOG_CHANNELS)])
    runner.run_for(3.0)
    runner.stop()


def test_same_seed_same_log(tmp_path):
    _record(tmp_path / "a.log", 7)
    _record(tmp_path / "b.log", 7)
    _record(tmp_path / "c.log", 8)
    a, b, c = ((tmp_path / n).read_bytes() for n in ("a.log", "b.log", "c.log"))
    assert len(a) > 100_000
    assert a == b and a != c


def test_real_time_runner_keeps_the_rates():
    listener = Listener((channels.MBOT_ENCODERS, channels.LIDAR))
    RealtimeRunner([SimNode(CONFIG, "square", seed=0), listener], url=MEMQ).run(0.7, install_signals=False)
    enc = listener.got[channels.MBOT_ENCODERS]
    assert 25 <= len(enc) <= 36
    assert len(listener.got[channels.LIDAR]) >= 3
    # the simulated clock follows the wall clock: stamps keep the firmware period on average
    gaps = np.diff([m.utime for m in enc])
    assert abs(np.mean(gaps) - 20_000) < 3_000


def test_every_lab_map_loads_and_can_be_driven_in(data_dir):
    maps = sorted(data_dir.glob("maps/*.map")) + sorted(data_dir.glob("maps_w25/*.map"))
    assert len(maps) >= 10
    for path in maps:
        world = load_world(path)
        node = SimNode(CONFIG, world, seed=0)
        listener = Listener((channels.TRUE_POSE, channels.LIDAR))
        runner = LockstepRunner([node, Driver(lambda t: (0.2, 0.6 * math.sin(t))), listener])
        runner.run_for(3.0)
        x, y, _ = node.reading.pose
        assert math.hypot(x, y) > 0.1 or node.reading.touching, path.name
        assert world.disc_is_free(x, y, CONFIG.robot.radius), path.name
        seen = [np.count_nonzero(np.asarray(s.ranges) > 0) for s in listener.got[channels.LIDAR]]
        assert sum(n > 100 for n in seen) >= 15, path.name   # the lidar sees the map's walls


def test_the_robot_stands_for_its_gyro_calibration_and_starts_on_time():
    node = SimNode(CONFIG, "hexagon", seed=1)
    listener = Listener((channels.ODOMETRY,))
    runner = LockstepRunner([node, listener])
    start = runner.utime
    runner.run_for(0.1)
    bias = node.firmware.odometry.gyro_bias
    assert node.firmware.calibration_steps > 0 and bias.ready
    assert bias.bias == pytest.approx(CONFIG.sim.gyro_bias, abs=0.001)
    first = listener.got[channels.ODOMETRY][0]
    assert first.utime >= start and (first.x, first.y, first.theta) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("seed", [0, 1])
def test_gyrodometry_keeps_a_slipping_robot_on_its_line(seed):
    slipping = {"slip_probability": 0.5, "slip_fraction": 0.5, "slip_duration": 0.2}
    errors = {}
    for gyro in (True, False):
        config = CONFIG.replace(sim=slipping, odometry={"use_gyrodometry": gyro})
        listener = Listener((channels.ODOMETRY, channels.TRUE_POSE))
        LockstepRunner([SimNode(config, "open", seed=seed), Driver(lambda t: (0.2, 0.0)), listener]).run_for(8.0)
        odo, true = listener.got[channels.ODOMETRY][-1], listener.got[channels.TRUE_POSE][-1]
        errors[gyro] = math.hypot(odo.x - true.x, odo.y - true.y)
    assert errors[True] < 0.03 < 0.1 < errors[False]
