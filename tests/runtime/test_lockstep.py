"""The lockstep runner: ordered delivery in simulated time, deterministic for a seed."""

from __future__ import annotations

import numpy as np

import mbot_lcm_msgs as msgs
from botlab import messages
from botlab.messages import channels
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.recorder import LogRecorder, LogReplay


class NoisyPublisher(Node):
    """Publishes a seeded random walk at 50 Hz and a timesync at 10 Hz."""

    def __init__(self, seed: int) -> None:
        super().__init__()
        self.rng = np.random.default_rng(seed)
        self.x = 0.0
        self.every(0.02, self.tick)
        self.every(0.1, self.sync)

    def tick(self, utime: int) -> None:
        self.x += float(self.rng.normal())
        self.publish(channels.TRUE_POSE, messages.pose_msg(utime, self.x, 0, 0))

    def sync(self, utime: int) -> None:
        m = msgs.timestamp_t()
        m.utime = utime
        self.publish(channels.MBOT_TIMESYNC, m)


class Echo(Node):
    """Answers each pose with an odometry message at the same simulated time."""

    def __init__(self) -> None:
        super().__init__()
        self.times = []
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, self.on_pose)

    def on_pose(self, msg) -> None:
        self.times.append(self.now())
        self.publish(channels.ODOMETRY, messages.pose_msg(msg.utime, msg.x, msg.y, msg.theta, msgs.odometry_t))


def _run(path, seed):
    runner = LockstepRunner([NoisyPublisher(seed), Echo(), LogRecorder(path)])
    runner.run_for(3.0)
    runner.stop()
    return runner


def test_same_seed_same_log(tmp_path):
    _run(tmp_path / "a.log", 7)
    _run(tmp_path / "b.log", 7)
    _run(tmp_path / "c.log", 8)
    a, b, c = ((tmp_path / n).read_bytes() for n in ("a.log", "b.log", "c.log"))
    assert a == b and a != c


def test_messages_are_handled_at_their_publication_time(tmp_path):
    runner = _run(tmp_path / "a.log", 1)
    echo = runner.nodes[1]
    assert echo.times[:3] == [20_000, 40_000, 60_000]
    assert len(echo.times) == 150


def test_replay_feeds_nodes_on_the_log_clock(tmp_path):
    _run(tmp_path / "a.log", 3)
    replay = LogReplay(tmp_path / "a.log", channels=[channels.TRUE_POSE])
    echo = Echo()
    runner = LockstepRunner([replay, echo], start_utime=replay.first_timestamp())
    runner.run_until(10**9)
    assert replay.done and replay.count == 150
    assert echo.times[:2] == [20_000, 40_000]


def test_recorder_keeps_exactly_the_channels_named(tmp_path):
    from botlab.runtime.lcmlog import read_events

    class Chatter(Node):
        def __init__(self) -> None:
            super().__init__()
            self.every(0.1, self.tick)

        def tick(self, utime: int) -> None:
            for ch in ("A", "B", "AX", "XB", "C"):
                self.publish(ch, messages.pose_msg(utime, 0, 0, 0))

    runner = LockstepRunner([Chatter(), LogRecorder(tmp_path / "r.log", ["A", "B"])])
    runner.run_for(0.5)
    runner.stop()
    assert {e.channel for e in read_events(tmp_path / "r.log")} == {"A", "B"}
