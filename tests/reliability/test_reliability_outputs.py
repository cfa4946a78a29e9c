"""No output over an input, and bad output paths get one line (exit 2), before any work and
with no temporary file left."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest

from botlab.cli import main
from botlab.messages import channels, pose_msg
from botlab.runtime.lcmlog import LogWriter
from botlab.maps.grid import OccupancyGrid

import numpy as np


def _files(tmp: Path) -> None:
    OccupancyGrid(0.0, 0.0, 0.05, np.zeros((4, 4), dtype=np.int8)).save_map(tmp / "m.map")
    (tmp / "map.map").write_bytes((tmp / "m.map").read_bytes())
    with LogWriter(tmp / "x.log") as w:
        w.write(channels.ODOMETRY, pose_msg(0, 0.0, 0.0, 0.0).encode(), 0)
    (tmp / "c.clf").write_text("FLASER 3 1 1 1 0 0 0 0 0 0 0 0 0\n")
    (tmp / "afile").write_text("a file\n")


# argv (DIR is the folder), the one line expected on stderr after "botlab: error: "
CASES = {
    "slam_out_log_is_the_input": (["slam", "DIR/x.log", "--out-log", "DIR/x.log"],
                                  "--out-log DIR/x.log: is an input of this job (DIR/x.log); refusing to write over it"),
    "slam_out_map_is_the_input": (["slam", "DIR/x.log", "--out-map", "DIR/x.log"],
                                  "--out-map DIR/x.log: is an input of this job (DIR/x.log); refusing to write over it"),
    "slam_out_log_is_a_folder": (["slam", "DIR/x.log", "--out-log", "DIR"], "--out-log DIR: is a folder, not a file"),
    "slam_out_map_under_a_file": (["slam", "DIR/x.log", "--out-map", "DIR/afile/m.map"],
                                  "--out-map DIR/afile/m.map: cannot be made: DIR/afile is a file, not a folder"),
    "export_mcap_over_its_log": (["export", "mcap", "DIR/x.log", "--out", "DIR/x.log"],
                                 "--out DIR/x.log: is an input of this job (DIR/x.log); refusing to write over it"),
    "map_convert_onto_itself": (["map", "convert", "DIR/m.map", "DIR/m.map"],
                                "OUT DIR/m.map: is an input of this job (DIR/m.map); refusing to write over it"),
    "map_convert_into_proc": (["map", "convert", "DIR/m.map", "/proc/m.map"],
                              "OUT /proc/m.map: is under /proc, /sys or /dev, not a place for output files"),
    "map_convert_into_sys": (["map", "convert", "DIR/m.map", "/sys/m.pgm"],
                             "OUT /sys/m.pgm: is under /proc, /sys or /dev, not a place for output files"),
    "map_convert_to_a_folder": (["map", "convert", "DIR/m.map", "DIR"], "OUT DIR: is a folder, not a file"),
    "map_show_png_over_the_map": (["map", "show", "DIR/m.map", "--png", "DIR/m.map"],
                                  "--png DIR/m.map: is an input of this job (DIR/m.map); refusing to write over it"),
    "map_show_png_under_a_file": (["map", "show", "DIR/m.map", "--png", "DIR/afile/m.png"],
                                  "--png DIR/afile/m.png: cannot be made: DIR/afile is a file, not a folder"),
    "explore_out_is_a_file": (["explore", "--out", "DIR/afile"], "--out DIR/afile: is a file, not a folder"),
    "explore_out_under_proc": (["explore", "--out", "/proc/run"],
                               "--out /proc/run: is under /proc, /sys or /dev, not a place for output files"),
    "explore_over_its_world_map": (["explore", "--world", "DIR/map.map", "--out", "DIR"],
                                   "--out DIR/map.map: is an input of this job (DIR/map.map); refusing to write over it"),
    "import_carmen_over_its_input": (["import", "carmen", "DIR/c.clf", "--out", "DIR/c.clf"],
                                     "--out DIR/c.clf: is an input of this job (DIR/c.clf); refusing to write over it"),
    "import_carmen_under_a_file": (["import", "carmen", "DIR/c.clf", "--out", "DIR/afile/c.log"],
                                   "--out DIR/afile/c.log: cannot be made: DIR/afile is a file, not a folder"),
    "export_carmen_sim_to_a_folder": (["export", "carmen-sim", "DIR"], "OUT.clf DIR: is a folder, not a file"),
    "log_record_under_sys": (["log", "record", "/sys/x.log"],
                             "OUT.log /sys/x.log: is under /proc, /sys or /dev, not a place for output files"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_a_bad_output_path_gets_one_line_and_touches_nothing(name, tmp_path, capsys):
    _files(tmp_path)
    argv, expected = CASES[name]
    before = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in tmp_path.iterdir() if p.is_file()}
    code = main([a.replace("DIR", str(tmp_path)) for a in argv])
    err = capsys.readouterr().err.replace(str(tmp_path), "DIR")
    assert code == 2
    assert err == f"botlab: error: {expected}\n"
    after = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in tmp_path.iterdir() if p.is_file()}
    assert after == before  # every input as it was, nothing written beside it


def test_the_next_write_removes_temp_files_of_killed_processes(tmp_path):
    """SIGKILL leaves ``.NAME.PID.*tmp`` behind; the next write to NAME removes those whose
    process is gone (and leaves a live process's alone)."""
    import os
    import subprocess
    import sys

    from botlab.fileio import atomic_open

    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    stale_log = tmp_path / f".run.log.{dead}.tmp"
    stale_map = tmp_path / f".map.map.{dead}.abc123.tmp"
    live = tmp_path / f".run.log.{os.getppid()}.tmp"
    for p in (stale_log, stale_map, live):
        p.write_bytes(b"x" * 1000)
    LogWriter(tmp_path / "run.log").close()
    with atomic_open(tmp_path / "map.map", "w") as fh:
        fh.write("x")
    assert not stale_log.exists() and not stale_map.exists() and live.exists()
