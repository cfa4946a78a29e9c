"""Replay in the GUI: a jump shows the state at that time; playing feeds what follows."""

from __future__ import annotations

import mbot_lcm_msgs as msgs
import pytest

from botlab.config import default_config
from botlab.gui.hub import ClientView, Hub
from botlab.gui.protocol import decode_frame
from botlab.gui.replay import LogIndex, ReplayPlayer
from botlab.messages import channels, pose_msg
from botlab.runtime.lcmlog import LogError, LogWriter


def status(utime, state, st):
    m = msgs.exploration_status_t()
    m.utime, m.state, m.status = utime, state, st
    return m.encode()


@pytest.fixture
def log(tmp_path):
    """10 s: TRUE_POSE at 10 Hz along x at 0.1 m/s, exploration statuses at 2 s and 6 s."""
    path = tmp_path / "run.log"
    t0 = 5_000_000
    with LogWriter(path) as w:
        for i in range(101):
            t = t0 + i * 100_000
            w.write(channels.TRUE_POSE, pose_msg(t, i * 0.01, 0, 0).encode(), t)
        w.write(channels.EXPLORATION_STATUS, status(t0 + 2_000_000, 1, 0), t0 + 2_000_000)
        w.write(channels.EXPLORATION_STATUS, status(t0 + 6_000_000, 2, 0), t0 + 6_000_000)
        w.write("OTHER", b"ignored", t0 + 3_000_000)
    return path


def test_seek_shows_the_state_at_that_time(log):
    hub = Hub(default_config())
    player = ReplayPlayer(LogIndex(log), hub)
    assert player.index.duration_s == pytest.approx(10.0)
    player.seek(4.0)
    hub.update()
    view = ClientView()
    header, blobs = decode_frame(hub.frame(view))
    assert header["poses"][channels.TRUE_POSE][1] == pytest.approx(0.4, abs=1e-6)
    assert header["exploration"]["states"] == {"1": 0}
    assert header["replay"]["t"] == pytest.approx(4.0) and not header["replay"]["playing"]
    trace = blobs["trace.TRUE_POSE"].reshape(-1, 2)
    assert trace[-1, 0] <= 0.4 + 1e-6 and len(trace) >= 8
    player.seek(7.5)  # a jump forward, then back: each shows its own time
    hub.update()
    header, _ = decode_frame(hub.frame(view))
    assert header["reset"] and header["poses"][channels.TRUE_POSE][1] == pytest.approx(0.75, abs=1e-6)
    # Exploring, left for returning home, is done: complete (green), no longer in progress.
    assert header["exploration"]["states"] == {"1": 1, "2": 0}
    player.seek(1.0)
    hub.update()
    header, _ = decode_frame(hub.frame(view))
    assert header["poses"][channels.TRUE_POSE][1] == pytest.approx(0.1, abs=1e-6)
    assert header["exploration"]["states"] == {}


def test_play_at_a_speed_and_stop_at_the_end(log):
    hub = Hub(default_config())
    player = ReplayPlayer(LogIndex(log), hub)
    player.set_speed(4.0)
    player.play()
    player.advance(0.5)  # 2 s of log
    hub.update()
    assert hub.pose(channels.TRUE_POSE)[0] == pytest.approx(0.2, abs=1e-6)
    assert hub.exploration == {1: 0}
    player.advance(10.0)
    hub.update()
    assert not player.playing and player.state()["t"] == pytest.approx(10.0)
    assert hub.pose(channels.TRUE_POSE)[0] == pytest.approx(1.0, abs=1e-6)
    player.play()  # at the end, play starts over
    assert player.state()["t"] == 0.0 and player.playing


def test_empty_log_is_an_error(tmp_path):
    empty = tmp_path / "empty.log"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match="no events"):
        LogIndex(empty)


def test_the_lab_log_with_remapped_laser(data_dir):
    idx = LogIndex(data_dir / "logs" / "maebot_convex.log", {"RPLIDAR_LASER": channels.LIDAR})
    assert set(idx.channels()) == {channels.LIDAR, channels.SLAM_POSE}
    hub = Hub(default_config())
    player = ReplayPlayer(idx, hub)
    player.seek(30.0)
    hub.update()
    header, blobs = decode_frame(hub.frame(ClientView()))
    assert header["layers"]["lidar"]["pose"] == channels.SLAM_POSE
    assert header["layers"]["lidar"]["count"] > 250
    start = idx.poses[channels.SLAM_POSE][0]
    assert abs(header["poses"][channels.SLAM_POSE][1] - start[1]) > 0.1  # the robot moved
