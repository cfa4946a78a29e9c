"""A CARMEN dataset from a simulated drive, imported, then mapped from its corrected poses and
run through full SLAM from its odometry, all through the ``botlab`` command."""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from botlab.bridges.carmen import read_carmen
from botlab.bridges.metrics import wall_thickness
from botlab.cli import main
from botlab.maps.grid import OccupancyGrid

# A worn MBot: one wheel 3 % large, the true wheel base 1 cm wider than the firmware's, no gyro:
# odometry that drifts like the classic datasets' (tens of degrees a lap).
WORN = ["--set", "sim.wheel_diameter_scale_left=1.03", "--set", "sim.wheel_base_true=0.165",
        "--set", "odometry.use_gyrodometry=false"]


# The classic datasets are mapped on 5 cm cells (botlab's own default is the 2025 lab's 2.5 cm).
CELLS_5CM = ["--set", "slam.meters_per_cell=0.05", "--set", "slam.map_width=200", "--set", "slam.map_height=200"]


def _run(capsys, *argv) -> dict:
    assert main([*argv, "--json"]) == 0, argv
    return json.loads(capsys.readouterr().out)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    """One lap of the office by the worn robot as a CARMEN file, its imported LCM log, and the
    map made from its corrected poses (mapping-only); the run's summary."""
    d = tmp_path_factory.mktemp("carmen_slam")
    for argv in ([*WORN, "export", "carmen-sim", str(d / "office.clf.gz"), "--laps", "1"],
                 ["import", "carmen", str(d / "office.clf.gz"), "--out", str(d / "office.log")]):
        assert main([*argv, "--json"]) == 0
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main([*CELLS_5CM, "slam", str(d / "office.log"), "--mode", "mapping-only", "--out-map", str(d / "mo.map"),
                     "--out-log", str(d / "mo.log"), "--json"]) == 0
    return d, json.loads(out.getvalue())


def test_simulated_dataset_is_a_standard_carmen_file(dataset):
    log = read_carmen(dataset[0] / "office.clf.gz")
    assert {s.kind for s in log.scans} == {"FLASER"} and {len(s.ranges) for s in log.scans} == {181}
    assert len(log.odometry) > 3 * len(log.scans) > 600
    assert log.params["robot_frontlaser_offset"] == "0.0"


def test_mapping_only_from_corrected_poses_gives_one_cell_walls(dataset):
    d, res = dataset
    assert res["mode"] == "mapping-only" and res["scans"] > 300 and res["dropped_scans"] == 0
    walls = wall_thickness(OccupancyGrid.load_map(d / "mo.map"))
    # Every wall face of the office lies inside a 5 cm cell: only where walls meet (corners)
    # is an occupied cell not on a one-cell-thick run.
    assert walls["median_cells"] == 1.0 and walls["one_cell_fraction"] > 0.9, walls


def test_full_slam_against_the_corrected_poses(dataset, capsys):
    d, _ = dataset
    _run(capsys, *CELLS_5CM, "--set", "slam.start_x=-2.4", "--set", "slam.start_y=-1.5", "slam", str(d / "office.log"),
         "--mode", "full", "--particles", "300", "--out-map", str(d / "full.map"), "--out-log", str(d / "full.log"))
    slam = _run(capsys, "compare", "trajectory", str(d / "full.log"))
    odom = _run(capsys, "compare", "trajectory", str(d / "full.log"), "--estimate", "ODOMETRY")
    assert slam["matched"] > 300 and [e["delta_m"] for e in slam["rpe"]] == [0.5, 1.0, 2.0]
    assert slam["ate"]["rmse"] < 0.05 and slam["ate"]["rmse"] < odom["ate"]["rmse"] / 5
    assert slam["rpe"][1]["trans_rmse"] < 0.05 and slam["rpe"][1]["trans_rmse"] < odom["rpe"][1]["trans_rmse"] / 3
    # The SLAM map against the map from the corrected poses.
    maps = _run(capsys, "compare", "map", str(d / "full.map"), str(d / "mo.map"))
    assert maps["agreement"] > 0.95 and maps["occupied_f1"] > 0.8
