"""Fault injection: the faulty bus (loss, delay, transforms), node removal and restart in the
lockstep runner, the lidar faults, gyro bias steps and the kidnapped robot, each seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab.config import ConfigError, default_config
from botlab.errors import BotlabError
from botlab.messages import channels, pose_msg
from botlab.runtime.bus import Bus
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.message_faults import MessageFaults
from botlab.runtime.node import Node
from botlab.missions.faults import (
    PRESETS,
    FaultInjector,
    LidarFaults,
    Restartable,
    apply_preset,
    install_faults,
)
from botlab.sim.sim import Sim
from botlab.sim.worlds import load_world


class Talker(Node):
    """Publishes a pose with a sequence number as x every 10 ms."""

    name = "talker"

    def __init__(self, channel: str = channels.SLAM_POSE) -> None:
        super().__init__()
        self.channel = channel
        self.sent = 0
        self.every(0.01, self.tick)

    def tick(self, utime: int) -> None:
        self.sent += 1
        self.publish(self.channel, pose_msg(utime, float(self.sent), 0.0, 0.0))


class Listener(Node):
    name = "listener"

    def __init__(self, channel: str = channels.SLAM_POSE) -> None:
        super().__init__()
        self.got: list[tuple[int, int, float]] = []  # (receipt time, stamp, x)
        self.ticks = 0
        self.subscribe(channel, msgs.pose_xyt_t, self.on)
        self.every(0.1, self.tick)

    def on(self, m) -> None:
        self.got.append((self.now(), m.utime, m.x))

    def tick(self, utime: int) -> None:
        self.ticks += 1


def _run(seed: int, seconds: float = 2.0, **rules) -> tuple[Talker, Listener, MessageFaults]:
    talker, listener = Talker(), Listener()
    runner = LockstepRunner([talker, listener])
    faults = MessageFaults.install(runner, seed)
    for ch, (kind, *args) in rules.items():
        getattr(faults, kind)([ch], *args)
    runner.run_for(seconds)
    return talker, listener, faults


def test_message_faults_lose_the_configured_share_and_are_seeded():
    talker, listener, faults = _run(3, 10.0, SLAM_POSE=("lose", 0.3))
    lost = talker.sent - len(listener.got)
    assert lost == faults.lost[channels.SLAM_POSE]
    assert 0.25 < lost / talker.sent < 0.35
    again = _run(3, 10.0, SLAM_POSE=("lose", 0.3))[1]
    assert [g[2] for g in again.got] == [g[2] for g in listener.got]


def test_message_faults_delay_by_the_configured_time():
    talker, listener, _ = _run(0, SLAM_POSE=("delay", 0.05))
    lags = {recv - stamp for recv, stamp, _ in listener.got}
    assert lags == {50_000}
    assert len(listener.got) == talker.sent - 5  # the last 50 ms are still on their way


def test_jitter_reorders_but_loses_nothing():
    talker, listener, _ = _run(1, SLAM_POSE=("delay", 0.0, 0.05))
    xs = [g[2] for g in listener.got]
    assert any(b < a for a, b in zip(xs, xs[1:]))  # out of order
    late = {g[0] - g[1] for g in listener.got}
    assert max(late) <= 50_000 and len(xs) >= talker.sent - 5


def test_delay_needs_a_runner():
    bus = Bus()
    faults = MessageFaults(bus)
    bus.interceptor = faults
    faults.delay([channels.SLAM_POSE], 0.1)
    with pytest.raises(RuntimeError, match="call_at"):
        bus.publish(channels.SLAM_POSE, pose_msg(0, 0, 0, 0))


def test_other_channels_pass_untouched():
    talker, listener, _ = _run(0, ODOMETRY=("lose", 1.0))
    assert len(listener.got) == talker.sent


def test_removed_node_gets_no_messages_ticks_or_calls_and_a_fresh_one_takes_over():
    talker, listener = Talker(), Listener()
    runner = LockstepRunner([talker, listener])
    fired = []
    listener.call_at(1_500_000, lambda t: fired.append(t))
    runner.run_for(1.0)
    n, ticks = len(listener.got), listener.ticks
    runner.remove(listener)
    runner.run_for(1.0)
    assert (len(listener.got), listener.ticks, fired) == (n, ticks, [])
    fresh = runner.add(Listener())
    runner.run_for(1.0)
    assert len(fresh.got) == 100 and fresh.ticks == 10
    assert len(listener.got) == n  # the old instance stays dead


def test_lidar_faults_drop_blind_and_corrupt_scans():
    cfg = default_config().replace(faults={"sector_dropout_probability": 1.0, "sector_width": 1.0,
                                           "outlier_probability": 0.05})
    m = msgs.lidar_t()
    n = 360
    m.utime, m.num_ranges = 1, n
    m.thetas = list(np.linspace(0, 2 * np.pi, n, endpoint=False))
    m.ranges = [2.0] * n
    m.times = list(range(n))
    m.intensities = [47.0] * n
    faults = LidarFaults(cfg, np.random.default_rng(0))
    out = msgs.lidar_t.decode(faults(m.encode()))
    r = np.array(out.ranges)
    blind = np.count_nonzero(r == 0.0)
    assert abs(blind - n / (2 * np.pi)) <= 1  # a 1 rad sector of a 360-ray turn
    a = np.mod(np.array(out.thetas)[r == 0.0] - np.array(out.thetas)[r == 0.0][0], 2 * np.pi)
    assert np.ptp(np.where(a > np.pi, a - 2 * np.pi, a)) < 1.0  # one contiguous sector
    assert np.array_equal(np.array(out.intensities) == 0.0, r == 0.0)
    outliers = (r != 0.0) & (np.abs(r - 2.0) > 1e-6)
    assert faults.outliers >= np.count_nonzero(outliers) > 5
    assert np.all((r[outliers] >= cfg.lidar.min_range) & (r[outliers] <= cfg.lidar.max_range))
    lost = LidarFaults(cfg.replace(faults={"scan_dropout_probability": 1.0}), np.random.default_rng(0))
    assert lost(m.encode()) is None and lost.scans_lost == 1


def test_presets_are_valid_configs_and_combine():
    cfg = default_config()
    for name in PRESETS:
        apply_preset(cfg, name)
    both = apply_preset(cfg, "slip+kidnap")
    assert both.sim.slip_probability > 0 and both.faults.kidnap_time > 0
    with pytest.raises(BotlabError, match="unknown fault 'slide'"):
        apply_preset(cfg, "slide")


def test_unknown_channel_in_the_fault_config_names_the_key():
    cfg = default_config().replace(faults={"lose_channels": "LIDAR,LIDARR", "lose_probability": 0.1})
    sim = Sim(cfg, load_world("square"), 0)
    with pytest.raises(ConfigError, match="faults.lose_channels: unknown channel 'LIDARR'"):
        install_faults(LockstepRunner(), cfg, 0, sim)
    runner = LockstepRunner()
    none = install_faults(runner, default_config(), 0, sim)
    assert runner.bus.interceptor is None and none.report() == {} and not runner.nodes


def test_fault_config_ranges_are_checked():
    with pytest.raises(ConfigError, match="faults.lose_probability: must be <= 1.0"):
        default_config().replace(faults={"lose_probability": 1.5})
    with pytest.raises(ConfigError, match="faults.restart_node: must be one of"):
        default_config().replace(faults={"restart_node": "planner"})


def test_gyro_bias_steps_follow_the_configured_rate_and_show_in_the_gyro():
    cfg = default_config().replace(faults={"gyro_bias_step_rate": 0.5, "gyro_bias_step": 0.02},
                                   sim={"gyro_noise": 0.0, "gyro_drift": 0.0, "gyro_bias": 0.0})
    sim = Sim(cfg, load_world("square"), 0)
    readings = []

    class Still(Node):
        def __init__(self):
            super().__init__()
            self.every(1 / cfg.sim.firmware_rate_hz, lambda t: readings.append(sim.step(0.0, 0.0).gyro[2]))

    inj = FaultInjector(cfg, sim, seed=4)
    LockstepRunner([Still(), inj]).run_for(20.0)
    steps = inj.report()["gyro_bias_steps"]
    assert 3 <= steps <= 20  # Poisson, mean 10
    total = sum(d for _, d in inj.gyro_steps)
    assert readings[-1] == pytest.approx(total, abs=1e-9)  # the standing robot's gyro reads the bias
    assert np.count_nonzero(np.abs(np.diff(readings)) > 1e-12) == steps  # one jump per step


def test_kidnap_carries_the_robot_far_along_its_own_path():
    cfg = default_config().replace(faults={"kidnap_time": 8.0, "kidnap_distance": 0.4})
    world = load_world("square")
    sim = Sim(cfg, world, 0)
    # drive a circle so that there is a path to be carried back to
    class Driver(Node):
        def __init__(self):
            super().__init__()
            self.every(1 / cfg.sim.firmware_rate_hz, lambda t: sim.step(0.35, -0.25))

    inj = FaultInjector(cfg, sim, seed=1)
    runner = LockstepRunner([Driver(), inj])
    runner.run_for(7.99)
    before = sim.pose
    runner.run_for(0.02)
    k = inj.kidnap
    assert k is not None and k.origin == before
    assert math.hypot(k.destination[0] - before[0], k.destination[1] - before[1]) >= 0.4 - 1e-9
    assert world.disc_is_free(k.destination[0], k.destination[1], cfg.robot.radius)
    assert min(math.hypot(k.destination[0] - p[0], k.destination[1] - p[1]) for p in inj._path) < 1e-9


def test_kidnap_recovery_is_timed_from_slam_pose_and_status():
    cfg = default_config().replace(faults={"kidnap_time": 1.0, "kidnap_distance": 0.0})
    sim = Sim(cfg, load_world("square"), 0)
    inj = FaultInjector(cfg, sim, seed=0)

    class FakeSlam(Node):
        """Wrong by 1 m for 3 s after the kidnap, then right; lost while wrong."""

        def __init__(self):
            super().__init__()
            self.every(0.1, self.tick)

        def tick(self, utime):
            k = inj.kidnap
            wrong = k is not None and utime - k.utime < 3_000_000
            x, y, th = sim.pose
            self.publish(channels.SLAM_POSE, pose_msg(utime, x + (1.0 if wrong else 0.0), y, th))
            st = msgs.slam_status_t()
            st.utime, st.lost = utime, wrong
            self.publish(channels.SLAM_STATUS, st)

    runner = LockstepRunner([inj, FakeSlam()])
    runner.run_for(10.0)
    rec = inj.report()["kidnap"]
    assert rec["lost_flagged_after_s"] == pytest.approx(0.0, abs=0.11)
    assert rec["recovered_after_s"] == pytest.approx(3.0, abs=0.11) and not rec["held_to_end"]

    # a mission that ends 1 s after SLAM is right again (sooner than the 2 s hold): recovered
    # then, held to the end; one that ends while SLAM is still wrong: not recovered
    for end_s, recovered in ((5.0, 3.0), (3.5, None)):
        sim = Sim(cfg, load_world("square"), 0)
        inj = FaultInjector(cfg, sim, seed=0)
        runner = LockstepRunner([inj, FakeSlam()])
        runner.run_for(end_s)
        runner.stop()
        rec = inj.report()["kidnap"]
        if recovered is None:
            assert rec["recovered_after_s"] is None and not rec["held_to_end"]
        else:
            assert rec["recovered_after_s"] == pytest.approx(recovered, abs=0.11) and rec["held_to_end"]


def test_restart_replaces_the_node_after_the_downtime():
    cfg = default_config().replace(faults={"restart_node": "slam", "restart_time": 1.0,
                                           "restart_downtime": 0.5})
    sim = Sim(cfg, load_world("square"), 0)
    talker, listener = Talker(), Listener()
    runner = LockstepRunner([talker, listener])
    seen = []
    entry = Restartable(listener, Listener, seen.append)
    installed = install_faults(runner, cfg, 0, sim, {"slam": entry})
    runner.run_for(3.0)
    old, new = listener, entry.node
    assert seen == [new] and new is not old
    # the kill and the revival come before the talker's tick at the same time (scheduled earlier)
    assert [g[1] for g in old.got] == list(range(10_000, 1_000_000, 10_000))
    assert [g[1] for g in new.got] == list(range(1_500_000, 3_000_001, 10_000))
    assert installed.report()["restarts"] == [{"node": "slam", "died_s": 1.0, "restarted_s": 1.5}]
    with pytest.raises(ConfigError, match="faults.restart_node: this run has no node 'slam'"):
        FaultInjector(cfg, sim, 0, runner, {})
