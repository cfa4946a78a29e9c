"""The main job end to end in CI: a small maze explored, the robot home, the outputs written."""

from __future__ import annotations

import json
import multiprocessing
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from botlab.cli import main
from botlab.maps.grid import OccupancyGrid
from botlab.missions.scoring import score_map
from botlab.runtime import kernel_cache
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


# A first run (an empty kernel cache): the mission's warm-ups compile ahead, in parallel, and the
# mission then compiles nothing; a second process finds every kernel cached and runs none.
_FIRST_RUN = """
import json, sys
from botlab.config import load_config
from botlab.missions.explore import build_mission, kernel_warm_ups, run_mission
from botlab.runtime import kernel_cache
from botlab.sim.worlds import load_world

config, world = load_config(None, []), load_world("maze")
tasks = kernel_warm_ups(config, world, 0)
if sys.argv[1] == "check":
    json.dump(sorted(n for n, t in tasks.items() if not kernel_cache._warm(n, t)), sys.stdout)
    sys.exit()
ahead, after = [], []
with kernel_cache.CompileWatch(lambda m, q: ahead.append(f"{m}.{q}")):
    processes = kernel_cache.precompile(tasks)
with kernel_cache.CompileWatch(lambda m, q: after.append(f"{m}.{q}")):
    world.disc_is_free(world.start[0], world.start[1], config.robot.radius)
    status = run_mission(build_mission(config, world, 0), 600.0)["status"] if sys.argv[1] == "mission" else None
json.dump({"processes": processes, "ahead": ahead, "after": after, "status": status}, sys.stdout)
"""


@pytest.mark.slow
def test_a_first_run_compiles_the_missions_kernels_ahead_in_parallel_and_the_mission_finds_them_all(tmp_path):
    cache = tmp_path / "kernels"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))

    def run(mode: str):
        proc = subprocess.run([sys.executable, "-c", _FIRST_RUN, mode], env=env, capture_output=True,
                              text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr
        return json.loads(proc.stdout)

    first = run("mission")
    forks = kernel_cache._cores() > 1 and "fork" in multiprocessing.get_all_start_methods()
    assert first["processes"] == (3 if forks else 0)
    modules = {k.rsplit(".", 1)[0] for k in first["ahead"]}
    assert {"botlab.sim.sim", "botlab.slam.particle_filter", "botlab.planning.astar"} <= modules
    assert first["after"] == [] and first["status"] == "completed"
    assert run("load") == {"processes": 0, "ahead": [], "after": [], "status": None}
    # the cache's files gone (another way to start cold): the warm-up that filled them runs again
    record = next(cache.rglob("explore.slam-*.warm"))
    index = next(p for p in json.loads(record.read_text()) if "particle_filter" in p)
    Path(index).unlink()
    assert run("check") == ["slam"]


def test_explore_with_graph_slam(tmp_path, capsys):
    """``slam.mode = "graph"`` explores with graph SLAM (it was ignored: exploration always ran the
    particle filter)."""
    rc = main(["--set", "slam.mode=graph", "explore", "--world", "maze:3:4x4", "--seed", "1", "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert rc == 0, summary
    assert summary["status"] == "completed" and summary["collisions"] == 0
    assert summary["slam_mode"] == "graph"
    assert summary["home_error_true_m"] <= 0.05 and summary["coverage"] >= 0.95
