"""Exit statuses that say what happened: a mission that makes no map fails (exit 1, and
evaluate counts it so), [faults] keys reach ``explore``, ``botlab slam`` on a damaged log exits
1, and a library's warning is one line."""

from __future__ import annotations

import json

from botlab.cli import main
from botlab.missions.explore import mission_succeeded
from botlab.runtime.lcmlog import LogWriter
from botlab.messages import channels


def _explore(tmp_path, *sets: str, limit: float = 20.0) -> tuple[int, dict]:
    argv = [a for s in sets for a in ("--set", s)]
    code = main([*argv, "explore", "--world", "maze:1:4x4", "--no-log", "--time-limit", str(limit),
                 "--out", str(tmp_path / "run")])
    return code, json.loads((tmp_path / "run" / "summary.json").read_text())


def test_a_mission_that_makes_no_map_fails(tmp_path):
    code, s = _explore(tmp_path, "lidar.min_range=11.9")  # every return below the lidar's range
    assert code == 1 and s["coverage"] == 0 and s["status"] == "failed"
    assert s["reason_by_slam"] == "no map was made (coverage 0)"
    # and evaluate's success test agrees, whatever the status says
    assert not mission_succeeded({**s, "status": "completed", "collisions": 0, "home_error_m": 0.0})


def test_fault_keys_reach_explore(tmp_path):
    code, s = _explore(tmp_path, "faults.scan_dropout_probability=1", limit=8.0)
    assert code == 1 and s["coverage"] == 0  # no scan reaches SLAM: nothing mapped
    code, s = _explore(tmp_path, limit=8.0)
    assert s["coverage"] > 0


def test_slam_on_a_damaged_log_exits_1(tmp_path, capsys):
    """The README's rule: the job ran (on the events before the damage) but the log is damaged."""
    from botlab.messages import lidar_msg_of, pose_msg
    from botlab.slam.synthetic import arena_grid, synthetic_scan

    grid = arena_grid()
    log = tmp_path / "run.log"
    with LogWriter(log) as w:
        for k in range(20):
            t = 1_000_000 + k * 150_000
            w.write(channels.ODOMETRY, pose_msg(t, 0.0, 0.0, 0.0).encode(), t)
            w.write(channels.LIDAR, lidar_msg_of(synthetic_scan(grid, (0.0, 0.0, 0.0), utime=t)).encode(), t)
    log.write_bytes(log.read_bytes()[:-100])  # cut inside the last scan
    code = main(["slam", str(log), "--out-map", str(tmp_path / "m.map"), "--out-log", str(tmp_path / "o.log")])
    out = capsys.readouterr().out
    assert code == 1 and "warning: " in out and "log stops at byte" in out
    assert (tmp_path / "m.map").is_file()


def test_a_library_warning_is_one_line():
    """``warnings`` prints the file, line and source too; the command prints one line."""
    import logging

    from botlab.cli import _first_line

    text = "/x/y.py:12: RuntimeWarning: divide by zero encountered in log\n  np.log(a)\n"
    record = logging.LogRecord("py.warnings", logging.WARNING, "", 0, "%s", (text,), None)
    assert _first_line(record) and record.getMessage() == "RuntimeWarning: divide by zero encountered in log"
