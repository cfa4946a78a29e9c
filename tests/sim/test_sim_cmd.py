"""``botlab sim``: drives, the lab's log channels, exit status, bad input."""

from __future__ import annotations

import json
import math

import pytest

from botlab.cli import main
from botlab.messages import channels
from botlab.runtime.lcmlog import read_events


def _sim(capsys, *argv):
    status = main(["sim", *argv, "--json"])
    out = capsys.readouterr().out
    return status, (json.loads(out) if out.strip() else None)


def test_drive_square_records_the_lab_channels(tmp_path, capsys):
    log = tmp_path / "square.log"
    status, r = _sim(capsys, "--world", "square", "--drive", "square", "--log", str(log))
    assert status == 0 and r["drive_done"] and r["collisions"] == 0
    assert math.hypot(*r["true_pose"][:2]) < 0.1                  # back at the start corner
    names = {ev.channel for ev in read_events(log)}
    assert names == set(channels.LAB_LOG_CHANNELS)
    assert r["messages"][channels.CONTROLLER_PATH] == 1
    assert r["messages"][channels.LIDAR] == r["lidar_scans"] > 100


def test_drive_a_waypoint_file(tmp_path, capsys):
    path = tmp_path / "points.txt"
    path.write_text("# a triangle in the hexagon\n0.8 0.0\n0.0 0.7\n0 0\n")
    status, r = _sim(capsys, "--world", "hexagon", "--drive", f"path:{path}", "--seed", "4")
    assert status == 0 and r["drive_done"] and r["path_poses"] == 4
    assert math.hypot(*r["true_pose"][:2]) < 0.1


def test_a_drive_cut_short_exits_1(capsys):
    status, r = _sim(capsys, "--world", "obstacle_arena", "--drive", "tour", "--duration", "5")
    assert status == 1 and not r["drive_done"]
    assert r["sim_seconds"] == pytest.approx(5.0, abs=0.05)


def test_standing_still_for_a_duration(capsys):
    status, r = _sim(capsys, "--world", "maze:3:3x3", "--duration", "2", "--seed", "1")
    assert status == 0 and r["sim_seconds"] == pytest.approx(2.0, abs=0.03)
    assert math.hypot(*r["true_pose"][:2]) < 1e-9 and r["messages"][channels.MBOT_ENCODERS] == 100


@pytest.mark.parametrize("argv, words", [
    (["--world", "nowhere"], "unknown world"),
    (["--world", "square", "--duration", "-1"], "--duration"),
    (["--world", "square", "--drive", "path:/no/such/file.txt"], "file.txt"),
    (["--world", "square", "--laps", "0"], "--laps"),
    (["--set", "sim.motor_load=2", "sim", "--world", "square"], "sim.motor_load"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, argv, words):
    assert main(argv if "sim" in argv else ["sim", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("botlab: error:") and words in err[0]


def test_bad_drive_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["sim", "--drive", "zigzag"])
    assert exit_.value.code == 2
