"""The lab's A* harness: all six tests on the lab's two data folders and on the built-in
suite; its rules; the poses file; ``botlab astar-test`` and ``botlab plan``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from botlab.cli import main
from botlab.config import default_config
from botlab.errors import BotlabError
from botlab.planning.astar_test import (
    LAB_TESTS, Case, _judge, builtin_suite, is_safe_cell, planner_for, read_poses, run_grid_test,
    timing_stats)
from botlab.maps.grid import OccupancyGrid


def _run_cli(capsys, *argv) -> tuple[int, dict]:
    rc = main(list(argv) + ["--json"])
    return rc, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("folder, radius", [("astar", 0.1), ("astar_f18", 0.075)])
def test_all_six_lab_tests_pass_on_the_lab_files(data_dir, capsys, folder, radius):
    rc, out = _run_cli(capsys, "astar-test", "--data", str(data_dir / folder), "--robot-radius", str(radius))
    assert [t["name"] for t in out["tests"]] == list(LAB_TESTS)
    failed = [c["message"] for t in out["tests"] for c in t["cases"] if not c["correct"]]
    assert failed == [] and out["complete"] and rc == 0
    assert sum(len(t["cases"]) for t in out["tests"]) == (27 if folder == "astar" else 30)


def test_all_six_pass_on_the_built_in_suite_and_each_has_both_kinds_of_case(capsys):
    rc, out = _run_cli(capsys, "astar-test", "--repeats", "2")
    assert rc == 0 and out["passed"] == 6
    for t in out["tests"]:
        kinds = {c["should_exist"] for c in t["cases"]}
        assert kinds == ({False} if t["name"] == "filled" else {True, False}), t["name"]
        timed = sum((t["timing_us"][k] or {"n": 0})["n"] for k in ("success", "fail"))
        assert timed == 2 * len(t["cases"])


def test_one_test_by_name_and_the_verdict_line(capsys):
    assert main(["astar-test", "--test", "test_maze_grid"]) == 0
    text = capsys.readouterr().out
    assert "STARTING: test_maze_grid" in text and "PASSED! test_maze_grid" in text
    assert text.rstrip().endswith("COMPLETE! All 1 tests were passed.")
    assert "test_maze_grid :: (us)" in text


def test_a_robot_too_wide_for_the_wide_gap_fails_the_test_with_exit_1(capsys):
    rc, out = _run_cli(capsys, "astar-test", "--test", "wide", "--robot-radius", "0.3")
    assert rc == 1 and not out["complete"]
    wrong = [c for c in out["tests"][0]["cases"] if not c["correct"]]
    assert wrong and all(c["message"].startswith("Incorrectly found no path") for c in wrong)


@pytest.mark.parametrize("argv, words", [
    (["--test", "nope"], "--test: unknown test 'nope'"),
    (["--repeats", "0"], "--repeats: must be at least 1"),
    (["--robot-radius", "-1"], "--robot-radius: must be a non-negative"),
    (["--data", "/nonexistent/astar"], "/nonexistent/astar: no such data folder"),
])
def test_bad_options_exit_2_with_one_line(capsys, argv, words):
    assert main(["astar-test", *argv]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_poses_file_errors_name_the_line(tmp_path):
    good = tmp_path / "g_poses.txt"
    good.write_text("2\n0 0 1 1 1\n-1.5 2 3 4 0\n")
    assert read_poses(good) == [Case((0.0, 0.0), (1.0, 1.0), True), Case((-1.5, 2.0), (3.0, 4.0), False)]
    for text, where in (("x\n", ":1:"), ("2\n0 0 1 1 1\n", ":3:"), ("1\n0 0 a 1 1\n", ":2:"),
                        ("1\n0 0 1 1 2\n", ":2:")):
        bad = tmp_path / "b_poses.txt"
        bad.write_text(text)
        with pytest.raises(BotlabError, match=where):
            read_poses(bad)


def test_is_safe_cell_is_the_lab_disc():
    grid = OccupancyGrid.empty(20, 20, 0.05, 0.0, 0.0)
    grid.cells[:] = -10
    grid.cells[10, 10] = 10
    assert not is_safe_cell(grid, 11, 11, 0.1)      # 1.41 cells
    # 2 cells: in the lab's float arithmetic 2 * 0.05f is just over 0.1, so the rim is outside
    assert is_safe_cell(grid, 10, 8, 0.1)
    assert not is_safe_cell(grid, 10, 8, 0.1001)
    assert is_safe_cell(grid, 12, 11, 0.1)          # 2.24 cells
    assert is_safe_cell(grid, 0, 0, 0.1)            # off-map neighbours read as 0


def test_the_judge_wants_the_goal_cell_and_a_safe_path():
    grid = OccupancyGrid.empty(20, 20, 0.05, 0.0, 0.0)
    grid.cells[:] = -10
    grid.cells[:, 10] = 10
    case = Case((0.2, 0.2), (0.3, 0.8), True)
    ok = np.array([[0.2, 0.2, 0.0], [0.3, 0.8, 0.0]])
    assert _judge(case, ok, grid, 0.1)[1]
    short = np.array([[0.2, 0.2, 0.0], [0.3, 0.7, 0.0]])
    assert _judge(case, short, grid, 0.1)[:2] == (False, False)
    unsafe = np.array([[0.2, 0.2, 0.0], [0.45, 0.5, 0.0], [0.3, 0.8, 0.0]])
    assert "unsafe" in _judge(case, unsafe, grid, 0.1)[2]
    assert _judge(Case((0.2, 0.2), (0.3, 0.8), False), ok, grid, 0.1)[1] is False


def test_attempts_are_timed_into_success_and_failure():
    ticks = iter(range(0, 10**9, 1000))
    test = next(t for t in builtin_suite() if t.name == "convex")
    result = run_grid_test(test, planner_for(default_config(), 0.1), repeats=3, clock=lambda: next(ticks))
    assert result.passed
    assert len(result.success_us) == 3 * sum(c.should_exist for c in test.cases)
    assert len(result.fail_us) == 3 * sum(not c.should_exist for c in test.cases)
    assert set(result.success_us) == {1.0}
    stats = timing_stats([1.0, 2.0, 6.0])
    assert stats == {"n": 3, "min": 1.0, "mean": 3.0, "median": 2.0, "max": 6.0, "std": pytest.approx(2.1602469)}
    assert timing_stats([]) is None


def test_botlab_plan_writes_a_picture_and_exits_by_result(data_dir, tmp_path, capsys):
    maze = str(data_dir / "astar" / "maze.map")
    png = tmp_path / "plan.png"
    rc, out = _run_cli(capsys, "plan", "--map", maze, "--start", "0,0", "--goal=-1.4,1.9", "--png", str(png))
    assert rc == 0 and out["found"] and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert out["poses"][0][:2] == [0.0, 0.0] and out["length_m"] > 2.4
    rc, out = _run_cli(capsys, "plan", "--map", maze, "--start", "0,0", "--goal", "0,3")
    assert rc == 1 and not out["found"] and "unknown space" in out["reason"]
    assert main(["plan", "--map", maze, "--start", "0", "--goal", "1,1"]) == 2
    assert "--start: expected X,Y" in capsys.readouterr().err
