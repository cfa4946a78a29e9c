"""LCM logs: botlab's logs read back by lcm.EventLog; damaged logs report the byte offset."""

from __future__ import annotations

import lcm
import pytest

import mbot_lcm_msgs as msgs
from botlab import messages
from botlab.cli import main
from botlab.runtime.lcmlog import LogError, LogWriter, log_info, read_events


def _write(path, n=20):
    with LogWriter(path) as w:
        for i in range(n):
            w.write("TRUE_POSE", messages.pose_msg(i * 1000, i, 2 * i, 0.1).encode(), 1_000_000 + i * 100_000)
            w.write("MBOT_TIMESYNC", msgs.timestamp_t().encode(), 1_000_000 + i * 100_000 + 1)
    return path


def test_log_written_by_botlab_is_read_by_lcm_eventlog(tmp_path):
    path = _write(tmp_path / "a.log")
    events = list(lcm.EventLog(str(path), "r"))
    ours = list(read_events(path))
    assert len(events) == len(ours) == 40
    for e, o in zip(events, ours):
        assert (e.channel, e.timestamp, e.data) == (o.channel, o.timestamp, o.data)
    pose = msgs.pose_xyt_t.decode(events[2].data)
    assert (pose.utime, pose.x, pose.y) == (1000, 1.0, 2.0)


def test_log_info_channels_types_rates(tmp_path):
    info = log_info(_write(tmp_path / "a.log"))
    chans = {c["channel"]: c for c in info["channels"]}
    assert chans["TRUE_POSE"]["type"] == "pose_xyt_t" and chans["TRUE_POSE"]["count"] == 20
    assert chans["MBOT_TIMESYNC"]["type"] == "timestamp_t"
    assert chans["TRUE_POSE"]["rate_hz"] == pytest.approx(10.0)
    assert info["duration_s"] == pytest.approx(1.900001)
    assert info["error"] is None


def test_writer_leaves_nothing_on_failure(tmp_path):
    path = tmp_path / "b.log"
    with pytest.raises(RuntimeError):
        with LogWriter(path) as w:
            w.write("X", b"12345678", 1)
            raise RuntimeError("crash")
    assert not path.exists() and list(tmp_path.iterdir()) == []


def test_truncated_log_names_the_offset_and_keeps_what_is_before(tmp_path, capsys):
    path = _write(tmp_path / "a.log")
    whole = path.read_bytes()
    cut = tmp_path / "cut.log"
    cut.write_bytes(whole[:len(whole) - 10])
    events = []
    with pytest.raises(LogError) as err:
        for ev in read_events(cut, strict=True):
            events.append(ev)
    assert len(events) == 39
    last_start = sum(28 + len(e.channel) + len(e.data) for e in events)
    assert f"log stops at byte {last_start}: truncated event" in str(err.value)
    assert main(["log", "info", str(cut)]) == 1
    out = capsys.readouterr().out
    assert f"log stops at byte {last_start}" in out and "39 events" in out


def test_corrupt_sync_word(tmp_path):
    path = _write(tmp_path / "a.log", n=3)
    data = bytearray(path.read_bytes())
    first = list(read_events(path))[0]
    off = 28 + len(first.channel) + len(first.data)
    data[off] ^= 0xFF
    path.write_bytes(bytes(data))
    info = log_info(path)
    assert info["events"] == 1
    assert info["error"] == f"{path}: log stops at byte {off}: bad sync word (corrupt log); the events before it are usable"


def test_missing_log(tmp_path, capsys):
    assert main(["log", "info", str(tmp_path / "nope.log")]) == 2
    assert capsys.readouterr().err.strip() == f"botlab: error: {tmp_path / 'nope.log'}: no such log file"


def test_real_robot_log_info(data_dir):
    info = log_info(data_dir / "logs" / "maebot_convex.log")
    chans = {c["channel"]: c for c in info["channels"]}
    assert chans["RPLIDAR_LASER"]["type"] == "lidar_t" and chans["RPLIDAR_LASER"]["count"] == 459
    assert chans["SLAM_POSE"]["type"] == "pose_xyt_t"
    assert chans["MAEBOT_ENCODERS"]["type"] == "maebot_encoder_t"
    assert info["error"] is None and 60 < info["duration_s"] < 80
