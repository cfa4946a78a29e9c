"""CARMEN logs: a hand-written snippet with known content, files botlab writes itself, gzip,
malformed lines, and the ``botlab import carmen`` command."""

from __future__ import annotations

import gzip
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mbot_lcm_msgs as msgs
from botlab.geometry import se2
from botlab.bridges.carmen import CarmenError, CarmenWriter, flaser_angles, import_carmen, read_carmen
from botlab.cli import main
from botlab.messages import channels, lidar_ccw_angles, lidar_cw_angles
from botlab.runtime.lcmlog import read_events
from synthetic_room import loop_drive, ray_cast

# Two FLASER scans of 5 beams (so -90, -45, 0, 45, 90 deg), whose laser pose is not odometry
# composed with one fixed offset (a corrected log), two ODOM lines and a skipped GPS line.
SNIPPET = """\
# CARMEN Logfile
# message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp
PARAM robot_frontlaser_offset 0.0 nohost 0
ODOM 1.000000 2.000000 0.500000 0.100000 0.000000 0.000000 1000.000000 host 0.000000
FLASER 5 1.00 2.00 3.00 81.90 0.00 1.100000 2.100000 0.600000 1.000000 2.000000 0.500000 1000.100000 host 0.100000
ODOM 1.050000 2.000000 0.500000 0.100000 0.000000 0.000000 1000.200000 host 0.200000
NMEAGGA 1 0.0 4230.0 N 8340.0 W 1 5 1.0 0.0 0.0 0.0 0.0 0 1000.250000 host 0.250000
FLASER 5 0.50 0.60 0.70 0.80 0.90 1.200000 2.050000 0.400000 1.050000 2.000000 0.500000 1000.300000 host 0.300000
"""


def _events(path):
    out = {}
    for ev in read_events(path, strict=True):
        t = {channels.LIDAR: msgs.lidar_t, channels.ODOMETRY: msgs.odometry_t,
             channels.TRUE_POSE: msgs.pose_xyt_t}[ev.channel]
        out.setdefault(ev.channel, []).append((ev.timestamp, t.decode(ev.data)))
    return out


def test_handwritten_snippet_parses_to_known_values(tmp_path):
    src = tmp_path / "snippet.clf"
    src.write_text(SNIPPET)
    log = read_carmen(src)
    assert [s.kind for s in log.scans] == ["FLASER", "FLASER"]
    first = log.scans[0]
    assert first.utime == 1_000_100_000 and first.line == 5
    np.testing.assert_allclose(first.angles, np.radians([-90, -45, 0, 45, 90]))
    # 81.9 m is past the 80 m maximum and 0 is no reading: both become "no return".
    np.testing.assert_allclose(first.ranges, [1, 2, 3, 0, 0])
    assert first.laser_pose == (1.1, 2.1, 0.6) and first.robot_pose == (1.0, 2.0, 0.5)
    np.testing.assert_allclose(log.odometry, [[1_000_000_000, 1, 2, 0.5], [1_000_200_000, 1.05, 2, 0.5]])
    assert log.params["robot_frontlaser_offset"] == "0.0"
    assert log.skipped == {"NMEAGGA": 1}


def test_lines_whose_time_goes_back_are_skipped_and_counted(tmp_path):
    # as fr079 ends: an ODOM line at 0 s and one at -0.96 s after the last real one
    src = tmp_path / "glitch.clf"
    src.write_text(SNIPPET + "ODOM 1.1 2.0 0.5 0 0 0 0.000000 host 0.000000\n"
                   "ODOM 1.1 2.0 0.5 0 0 0 -0.958593 host -0.958593\n"
                   "FLASER 5 1 1 1 1 1 1.2 2.05 0.4 1.05 2.0 0.5 1000.200000 host 0.2\n")
    log = read_carmen(src)
    assert len(log.odometry) == 2 and log.skipped == {"NMEAGGA": 1, "ODOM (time going back)": 2}
    # a line a little out of order (0.1 s back) is kept, in time order
    assert [s.utime for s in log.scans] == [1_000_100_000, 1_000_300_000, 1_000_200_000]


def test_handwritten_snippet_imports_to_lcm(tmp_path):
    src = tmp_path / "snippet.clf"
    src.write_text(SNIPPET)
    summary = import_carmen(src, tmp_path / "out.log")
    assert summary["laser_poses_corrected"] and summary["true_pose_source"] == "laser poses"
    assert summary["odometry_source"] == "ODOM lines"
    ev = _events(tmp_path / "out.log")
    times = [t for msgs_ in ev.values() for t, _ in msgs_]
    assert sorted(times) == [1_000_000_000, 1_000_100_000, 1_000_100_000, 1_000_200_000,
                             1_000_300_000, 1_000_300_000]
    (t0, scan), (_, scan2) = ev[channels.LIDAR]
    assert t0 == scan.utime == 1_000_100_000 and scan.num_ranges == 5
    np.testing.assert_allclose(scan.ranges, [1, 2, 3, 0, 0])
    # LIDAR carries the robot's clockwise angles; converting back gives CARMEN's CCW angles.
    np.testing.assert_allclose(scan.thetas, lidar_cw_angles(np.radians([-90, -45, 0, 45, 90])), atol=1e-6)
    np.testing.assert_allclose(lidar_ccw_angles(scan.thetas), np.radians([-90, -45, 0, 45, 90]), atol=1e-6)
    assert list(scan.times) == [1_000_100_000] * 5
    np.testing.assert_allclose(scan2.ranges, [0.5, 0.6, 0.7, 0.8, 0.9], rtol=1e-6)
    odo = [(m.x, m.y, m.theta) for _, m in ev[channels.ODOMETRY]]
    np.testing.assert_allclose(odo, [(1, 2, 0.5), (1.05, 2, 0.5)], rtol=1e-6)
    true = [(m.utime, m.x, m.y, m.theta) for _, m in ev[channels.TRUE_POSE]]
    np.testing.assert_allclose(true, [(1_000_100_000, 1.1, 2.1, 0.6), (1_000_300_000, 1.2, 2.05, 0.4)], rtol=1e-6)


def test_gzip_is_read_like_plain_text(tmp_path):
    gz = tmp_path / "snippet.clf.gz"
    gz.write_bytes(gzip.compress(SNIPPET.encode()))
    plain = tmp_path / "snippet.clf"
    plain.write_text(SNIPPET)
    a, b = read_carmen(gz), read_carmen(plain)
    assert len(a.scans) == 2
    for s, t in zip(a.scans, b.scans):
        np.testing.assert_array_equal(s.ranges, t.ranges)
        assert s.laser_pose == t.laser_pose


def test_robotlaser_with_remissions_and_duplicate_rawlaser(tmp_path):
    src = tmp_path / "robotlaser.clf"
    src.write_text(
        "RAWLASER1 0 -1.570796 3.141593 0.785398 50.0 0.01 0 5 1 2 3 4 5 0 10.0 host 0\n"
        "ROBOTLASER1 0 -1.570796 3.141593 0.785398 50.0 0.01 0 5 1 2 3 4 5 5 9 8 7 6 5 "
        "0.2 0 0 0 0 0 0.1 0.0 0.3 0.3 0.0 10.0 host 0\n")
    log = read_carmen(src)
    assert len(log.scans) == 1 and log.skipped == {"RAWLASER1": 1}
    s = log.scans[0]
    np.testing.assert_allclose(s.angles, np.radians([-90, -45, 0, 45, 90]), atol=1e-6)
    np.testing.assert_array_equal(s.remissions, [9, 8, 7, 6, 5])
    summary = import_carmen(src, tmp_path / "out.log")
    # A laser 0.2 m ahead of the robot, one scan: raw odometry, the mount measured from it.
    assert not summary["laser_poses_corrected"] and summary["true_pose"] == 0
    np.testing.assert_allclose(summary["laser_mount"], [0.2, 0, 0], atol=1e-9)
    lidar = _events(tmp_path / "out.log")[channels.LIDAR][0][1]
    np.testing.assert_allclose(lidar.intensities, [9, 8, 7, 6, 5])


def test_poseless_rawlaser_file_imports_scans_only(tmp_path):
    src = tmp_path / "raw.clf"
    src.write_text("RAWLASER1 0 -3.14159 6.2832 1.570796 10.0 0.01 0 4 1 2 3 4 0 5.0 host 0\n"
                   "ODOM 0 0 0 0 0 0 5.1 host 0.1\n")
    summary = import_carmen(src, tmp_path / "out.log")
    assert summary["scans"] == 1 and summary["odometry"] == 1 and summary["true_pose"] == 0


@pytest.mark.parametrize("line, problem", [
    ("FLASER 5 1 2 3 4\n", "expected 5 range readings"),
    ("FLASER 3 1 2 x 0 0 0 0 0 0 1.0 h 0\n", "range readings[2] (field 5) is not a number: 'x'"),
    ("FLASER 3 1 2 3 0 0 0 0 0 0\n", "line ends before ipc_timestamp"),
    ("FLASER 2 1 2 3 0 0 0 0 0 0 1.0 h 0\n", "fields after the timestamp"),
    ("FLASER -3 1 2 3\n", "num_readings (field 2) = -3 is outside"),
    ("ODOM 1 2 nan 0 0 0 1.0 h 0\n", "odometry theta (field 4) is not finite"),
    ("ROBOTLASER1 0 -1.5 3.1 0.1 50 0.01 0 2 1 1 0 0 0 0\n", "line ends before robot pose x (field 16)"),
    ("PARAM lonely\n", "expected 'PARAM name value'"),
    ("1.0 2.0 3.0\n", "not a CARMEN message name"),
])
def test_malformed_line_names_file_line_and_field(tmp_path, line, problem):
    src = tmp_path / "bad.clf"
    src.write_text("# CARMEN Logfile\nODOM 0 0 0 0 0 0 1.0 h 0\n" + line)
    with pytest.raises(CarmenError) as err:
        read_carmen(src)
    assert str(err.value).startswith(f"{src}:3: ")
    assert problem in str(err.value)


def test_not_a_carmen_file(tmp_path):
    with pytest.raises(CarmenError, match="no such file"):
        read_carmen(tmp_path / "missing.clf")
    binary = tmp_path / "binary.clf"
    binary.write_bytes(b"\xed\xa1\xda\x01\x00\xff\xfe")
    with pytest.raises(CarmenError, match=r"binary.clf:1: not ASCII text"):
        read_carmen(binary)
    truncated = tmp_path / "cut.clf.gz"
    truncated.write_bytes(gzip.compress(SNIPPET.encode())[:-30])
    with pytest.raises(CarmenError, match="cut.clf.gz:.*cannot read"):
        read_carmen(truncated)
    empty = tmp_path / "empty.clf"
    empty.write_text("# nothing\nODOM 0 0 0 0 0 0 1.0 h 0\n")
    with pytest.raises(CarmenError, match="no laser lines"):
        read_carmen(empty)


def test_flaser_angles_follow_carmen():
    np.testing.assert_allclose(flaser_angles(181)[[0, 90, 180]], [-math.pi / 2, 0, math.pi / 2])
    assert flaser_angles(180)[-1] == pytest.approx(math.radians(89))
    assert flaser_angles(361)[-1] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(flaser_angles(5), np.radians([-90, -45, 0, 45, 90]))


def _assert_poses_close(a, b, atol):
    """Poses equal to ``atol`` (m, rad), angles compared on the circle."""
    d = se2.between(np.asarray(b, float), np.asarray(a, float))
    assert np.abs(d).max() <= atol, np.abs(d).max(axis=0)


def _write_drive(path, drive, corrected: bool, mount=(0.0, 0.0, 0.0), odom_lines=True):
    """A CARMEN file of ``drive``: 181-beam FLASER scans of the synthetic room."""
    angles = flaser_angles(181)
    with CarmenWriter(path) as w:
        for i, t in enumerate(drive.t):
            if odom_lines:
                w.odom(t, drive.odom[i])
            if i % 2 == 0:
                laser_true = se2.compose(drive.true[i], mount)
                laser_odom = se2.compose(drive.odom[i], mount)
                ranges = ray_cast(laser_true, angles)
                w.flaser(t + 0.001, ranges, laser_true if corrected else laser_odom, drive.odom[i])


def test_written_corrected_log_round_trips(tmp_path):
    drive = loop_drive(laps=0.3, seed=1)
    path = tmp_path / "drive.clf.gz"
    _write_drive(path, drive, corrected=True)
    summary = import_carmen(path, tmp_path / "drive.log")
    n_scans = (len(drive.t) + 1) // 2
    assert summary["scans"] == n_scans and summary["odometry"] == len(drive.t)
    assert summary["laser_poses_corrected"] and summary["true_pose"] == n_scans
    ev = _events(tmp_path / "drive.log")
    true = np.array([(m.x, m.y, m.theta) for _, m in ev[channels.TRUE_POSE]])
    _assert_poses_close(true, drive.true[::2], 2e-6)
    odo = np.array([(m.x, m.y, m.theta) for _, m in ev[channels.ODOMETRY]])
    _assert_poses_close(odo, drive.odom, 2e-6)
    stamps = [e.timestamp for e in read_events(tmp_path / "drive.log")]
    assert stamps == sorted(stamps)
    scan = ev[channels.LIDAR][0][1]
    np.testing.assert_allclose(scan.ranges, ray_cast(drive.true[0], flaser_angles(181)), atol=1e-5)


def test_raw_log_with_mount_offset_has_no_true_pose(tmp_path):
    drive = loop_drive(laps=0.2, seed=2)
    path = tmp_path / "raw.clf"
    _write_drive(path, drive, corrected=False, mount=(0.15, 0.0, 0.0), odom_lines=False)
    summary = import_carmen(path, tmp_path / "raw.log")
    assert not summary["laser_poses_corrected"] and summary["true_pose"] == 0
    assert summary["odometry_source"] == "laser lines"
    np.testing.assert_allclose(summary["laser_mount"], [0.15, 0, 0], atol=1e-5)
    # Forcing the laser poses gives the robot's poses back (the mount offset removed).
    forced = import_carmen(path, tmp_path / "forced.log", true_pose="laser")
    assert forced["true_pose"] == summary["scans"]
    true = np.array([(m.x, m.y, m.theta) for _, m in _events(tmp_path / "forced.log")[channels.TRUE_POSE]])
    _assert_poses_close(true, drive.odom[::2], 1e-5)
    with pytest.raises(CarmenError, match="no TRUEPOS lines"):
        import_carmen(path, tmp_path / "x.log", true_pose="truepos")


def test_truepos_lines_win(tmp_path):
    path = tmp_path / "sim.clf"
    with CarmenWriter(path) as w:
        w.truepos(1.0, (5, 6, 0.1), (0, 0, 0))
        w.flaser(1.0, [1, 2, 3], (1, 1, 0), (0, 0, 0))
        w.flaser(1.1, [1, 2, 3], (2, 1, 0), (0, 0, 0))
    summary = import_carmen(path, tmp_path / "sim.log")
    assert summary["true_pose_source"] == "TRUEPOS lines" and summary["true_pose"] == 1


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(0.0, 79.0, allow_nan=False), min_size=1, max_size=40),
       st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-math.pi, math.pi))
def test_writer_reader_round_trip(tmp_path_factory, ranges, x, y, th):
    path = tmp_path_factory.mktemp("rt") / "rt.clf"
    with CarmenWriter(path) as w:
        w.robotlaser(12.5, ranges, -1.0, 0.01, 80.0, (x, y, th), (x, y, th))
    scan = read_carmen(path).scans[0]
    np.testing.assert_allclose(scan.ranges, np.where(np.array(ranges) > 5e-7, ranges, 0), atol=1e-6)
    np.testing.assert_allclose(scan.angles, -1.0 + 0.01 * np.arange(len(ranges)), atol=1e-6)
    assert scan.laser_pose == pytest.approx((x, y, th), abs=1e-6)


def test_writer_leaves_nothing_on_error(tmp_path):
    path = tmp_path / "partial.clf"
    with pytest.raises(RuntimeError):
        with CarmenWriter(path) as w:
            w.odom(1.0, (0, 0, 0))
            raise RuntimeError("stop")
    assert list(tmp_path.iterdir()) == []


def test_cli_import_carmen(tmp_path, capsys):
    src = tmp_path / "snippet.log"
    src.write_text(SNIPPET)
    assert main(["import", "carmen", str(src), "--json"]) == 0
    out = capsys.readouterr().out
    assert '"scans": 2' in out and (tmp_path / "snippet.lcm.log").is_file()
    assert main(["import", "carmen", str(src), "--out", str(tmp_path / "b.log")]) == 0
    assert "wrote" in capsys.readouterr().out
    bad = tmp_path / "bad.clf"
    bad.write_text("FLASER 5 1 2\n")
    assert main(["import", "carmen", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"botlab: error: {bad}:1: FLASER: expected 5 range readings")
    assert not (tmp_path / "bad.lcm.log").exists()
