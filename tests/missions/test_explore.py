"""The main job end to end in CI: a small maze explored, the robot home, the outputs written."""

from __future__ import annotations

import json

import numpy as np

from botlab.cli import main
from botlab.maps.grid import OccupancyGrid
from botlab.missions.scoring import score_map
from botlab.runtime.lcmlog import log_info
from botlab.sim.worlds import load_world


def test_explore_a_small_maze_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["explore", "--world", "maze:3:4x4", "--seed", "1", "--out", str(out), "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0, summary
    assert summary["status"] == "completed" and summary["collisions"] == 0
    assert summary["home_error_true_m"] <= 0.05
    assert summary["coverage"] >= 0.95 and summary["map_accuracy"] >= 0.95
    assert summary["sim_seconds"] <= 600
    saved = OccupancyGrid.load_map(out / "map.map")
    assert (saved.cells < 0).sum() > 1000
    assert json.loads((out / "summary.json").read_text())["status"] == "completed"
    chans = {c["channel"] for c in log_info(out / "run.log")["channels"]}
    assert {"LIDAR", "TRUE_POSE", "SLAM_POSE", "CONTROLLER_PATH", "EXPLORATION_STATUS"} <= chans


def test_a_robot_put_down_beside_a_wall_explores_and_comes_back_there(tmp_path, capsys):
    """The start lies 0.10-0.12 m from a wall, inside exploration's 0.15 m clearance."""
    world = load_world("maze:2:2x2:near0.1-0.12")
    rc = main(["explore", "--world", "maze:2:2x2:near0.1-0.12", "--seed", "0", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0, summary
    assert summary["status"] == "completed" and summary["collisions"] == 0
    assert summary["home_error_true_m"] <= 0.05 and summary["coverage"] >= 0.95
    assert world.distance_to_wall(*world.start[:2]) < 0.15


def test_scores_of_perfect_and_empty_maps():
    world = load_world("maze:1:4x4")
    perfect = world.to_occupancy_grid()
    s = score_map(perfect, world, 0.1)
    assert s.coverage == 1.0 and s.accuracy == 1.0
    empty = OccupancyGrid.empty(80, 80, 0.05, -1.0, -1.0)
    assert score_map(empty, world, 0.1).coverage == 0.0
    wrong = perfect.copy()
    wrong.cells[:] = np.where(perfect.cells != 0, -perfect.cells, 0)
    assert score_map(wrong, world, 0.1).accuracy < 0.6


def test_bad_start_and_world(tmp_path, capsys):
    assert main(["explore", "--world", "nowhere", "--out", str(tmp_path)]) == 2
    assert "unknown world 'nowhere'" in capsys.readouterr().err
    assert main(["explore", "--world", "maze", "--start", "1,x", "--out", str(tmp_path)]) == 2
    assert "--start: expected X,Y or X,Y,THETA in metres and radians, got '1,x'" in capsys.readouterr().err
    assert main(["explore", "--world", "maze", "--start", "5,5", "--out", str(tmp_path)]) == 2
    assert "is not free for a robot" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
