"""``botlab slam`` and ``botlab plot`` on a synthetic log and on the real Maebot log."""

from __future__ import annotations

import json

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab.cli import main
from botlab.messages import channels, pose_msg
from botlab.runtime.lcmlog import LogWriter
from botlab.maps.files import load_grid
from botlab.geometry import between
from botlab.slam.synthetic import arena_grid

from slam_helpers import drive, lap


@pytest.fixture(scope="module")
def synthetic_log(tmp_path_factory):
    """Laps of the arena with drifting odometry, as a log with LIDAR, ODOMETRY and TRUE_POSE."""
    path = tmp_path_factory.mktemp("slamlog") / "laps.log"
    laps = lap(80)
    truth = between(np.asarray(laps[0]), np.asarray(laps))  # start at (0, 0, 0), the SLAM start pose
    grid = arena_grid(400, 400, 0.025, walls=(-1.5, -0.6, 1.5, 2.3),
                      boxes=((-0.3, 0.5, 0.2, 1.0), (1.0, -0.4, 1.3, 0.3)))
    with LogWriter(path) as w:
        for utime, odom, true_pose, msg in drive(grid, np.vstack([truth, truth]), drift=0.03):
            w.write(channels.ODOMETRY, pose_msg(utime - 1, *odom, t=msgs.odometry_t).encode(), utime)
            w.write(channels.TRUE_POSE, pose_msg(utime - 1, *true_pose).encode(), utime)
            w.write(channels.ODOMETRY, pose_msg(utime, *odom, t=msgs.odometry_t).encode(), utime)
            w.write(channels.TRUE_POSE, pose_msg(utime, *true_pose).encode(), utime)
            w.write("SCANNER", msg.encode(), utime)
    return path


def run_json(capsys, argv) -> dict:
    assert main(argv + ["--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_slam_on_a_log_writes_map_and_outputs_and_reports_errors(synthetic_log, tmp_path, capsys):
    out_map, out_log = tmp_path / "m.map", tmp_path / "o.log"
    r = run_json(capsys, ["slam", str(synthetic_log), "--mode", "full", "--remap", "SCANNER=LIDAR",
                          "--particles", "500", "--out-map", str(out_map), "--out-log", str(out_log)])
    assert r["scans"] == 160 and r["particles"] == 500
    assert r["slam_rms_position_m"] < 0.03 and r["slam_rms_heading_deg"] < 2.0
    assert r["odometry_rms_position_m"] > r["slam_rms_position_m"]
    assert load_grid(out_map).occupied().sum() > 200
    info = run_json(capsys, ["log", "info", str(out_log)])
    counts = {c["channel"]: c["count"] for c in info["channels"]}
    assert counts[channels.SLAM_POSE] == 160 and counts[channels.SLAM_MAP] >= 2
    assert channels.SLAM_PARTICLES not in counts
    for plot in ("pose-error", "map-paths"):
        png = tmp_path / f"{plot}.png"
        p = run_json(capsys, ["plot", plot, str(out_log), "--out", str(png)])
        assert png.stat().st_size > 10_000 and p["png"] == str(png)


def test_bad_input_is_one_line_and_exit_2(synthetic_log, tmp_path, capsys):
    assert main(["slam", str(synthetic_log), "--mode", "full"]) == 2
    assert "no LIDAR channel" in capsys.readouterr().err
    assert main(["slam", str(synthetic_log), "--mode", "full", "--map", "x.map",
                 "--remap", "SCANNER=LIDAR"]) == 2
    assert "--map is for --mode localization-only" in capsys.readouterr().err
    assert main(["slam", str(tmp_path / "missing.log"), "--mode", "full"]) == 2
    assert main(["plot", "pose-error", str(synthetic_log), "--remap", "TRUE_POSE=X",
                 "--out", str(tmp_path / "x.png")]) == 2


def test_real_maebot_log_maps_and_localizes_from_its_own_encoders(data_dir, tmp_path, capsys):
    log = str(data_dir / "logs" / "maebot_convex.log")
    remap = ["--remap", "RPLIDAR_LASER=LIDAR", "--remap", "SLAM_POSE=TRUE_POSE"]
    mapped = run_json(capsys, ["slam", log, "--mode", "mapping-only", *remap,
                               "--out-map", str(tmp_path / "m.map"), "--out-log", str(tmp_path / "m.log")])
    assert mapped["scans"] == 459 and mapped["occupied_cells"] > 300
    full = run_json(capsys, ["slam", log, "--mode", "full", *remap,
                             "--out-map", str(tmp_path / "f.map"), "--out-log", str(tmp_path / "f.log")])
    assert full["slam_rms_position_m"] < 0.05  # the bound is 0.1 m
    assert full["odometry_rms_position_m"] > 0.1  # the encoders alone drift


def test_full_slam_on_the_simulated_obstacle_arena(tmp_path, capsys):
    """botlab's own recording: one tour of the obstacle arena (about a minute of driving)."""
    from botlab.config import default_config
    from botlab.missions.drive import record_tour
    from botlab.sim.worlds import load_world

    log = tmp_path / "arena.log"
    record_tour(default_config(), load_world("obstacle_arena"), 1, log)
    r = run_json(capsys, ["slam", str(log), "--mode", "full", "--out-map", str(tmp_path / "a.map"),
                          "--out-log", str(tmp_path / "a.log")])
    assert r["particles"] == 1000 and r["scans"] > 300
    assert r["slam_rms_position_m"] < 0.02 and r["slam_rms_heading_deg"] < 2.0
