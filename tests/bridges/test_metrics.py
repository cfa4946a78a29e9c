"""Trajectory (ATE, RPE) and map (agreement, precision / recall, wall thickness) metrics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.geometry import se2
from botlab.bridges.metrics import (MetricsError, Trajectory, absolute_trajectory_error, compare_maps,
                                    compare_trajectories, interpolate, relation_pairs, relative_error,
                                    relative_pose_error, umeyama_2d,
                                    wall_thickness)
from botlab.maps.grid import OccupancyGrid
from synthetic_room import loop_drive

angles = st.floats(-np.pi, np.pi)
offsets = st.floats(-50, 50)


@settings(max_examples=40, deadline=None)
@given(angles, offsets, offsets, st.integers(0, 2**31))
def test_umeyama_recovers_a_rigid_motion(theta, tx, ty, seed):
    src = np.random.default_rng(seed).uniform(-5, 5, (20, 2))
    r = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    rr, t = umeyama_2d(src, src @ r.T + [tx, ty])
    np.testing.assert_allclose(rr, r, atol=1e-9)
    np.testing.assert_allclose(t, [tx, ty], atol=1e-7)


@settings(max_examples=25, deadline=None)
@given(angles, offsets, offsets)
def test_ate_and_rpe_ignore_a_rigid_motion_of_the_estimate(theta, tx, ty):
    ref = loop_drive(laps=0.5, seed=0).true
    est = se2.compose(np.array([tx, ty, theta]), ref)
    ate = absolute_trajectory_error(ref, est)
    assert ate["rmse"] < 1e-8 and ate["heading_rmse_rad"] < 1e-8
    rpe = relative_pose_error(ref, est, 1.0)
    assert rpe["trans_rmse"] < 1e-8 and rpe["rot_rmse_rad"] < 1e-8


def test_ate_of_a_known_offset_and_rpe_of_a_known_scale_error():
    ref = np.column_stack([np.linspace(0, 10, 101), np.zeros(101), np.zeros(101)])
    # Alternating +-5 cm sideways: no rigid motion removes it, so the ATE is exactly 5 cm.
    est = ref.copy()
    est[:, 1] = np.where(np.arange(101) % 2 == 0, 0.05, -0.05)
    assert absolute_trajectory_error(ref, est)["rmse"] == pytest.approx(0.05, abs=1e-3)
    # Odometry 10 % long: over every metre the estimate goes 1.1 m.
    long = ref.copy()
    long[:, 0] *= 1.1
    rpe = relative_pose_error(ref, long, 1.0)
    assert rpe["trans_mean"] == pytest.approx(0.1, abs=1e-9) and rpe["pairs"] == 91
    assert rpe["trans_percent"] == pytest.approx(10.0)
    assert relative_pose_error(ref, long, 20.0) is None


def test_rpe_of_a_heading_drift():
    ref = loop_drive(laps=1.0, seed=0).true
    # The estimate turns 1 degree too much each metre: its relative rotations drift that much.
    travelled = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(ref[:, :2], axis=0).T))])
    steps = se2.between(ref[:-1], ref[1:])
    steps[:, 2] += np.radians(1.0) * np.diff(travelled)
    est = [ref[0]]
    for d in steps:
        est.append(se2.compose(est[-1], d))
    rpe = relative_pose_error(ref, np.array(est), 1.0)
    assert rpe["rot_deg_per_m"] == pytest.approx(1.0, rel=0.05)


def test_interpolation_and_time_matching():
    ref = Trajectory(np.array([0, 1_000_000, 2_000_000, 10_000_000]),
                     np.array([[0, 0, 3.0], [1, 0, -3.0], [2, 2, 0], [3, 3, 0]]))
    at, ok = interpolate(ref, np.array([500_000, 1_500_000, 5_000_000, 11_000_000]), max_gap_s=2)
    np.testing.assert_allclose(at[0, :2], [0.5, 0])
    assert abs(at[0, 2]) == pytest.approx(np.pi, abs=1e-9)  # 3.0 -> -3.0 through pi, not 0
    np.testing.assert_allclose(at[1], [1.5, 1, -1.5])
    assert ok.tolist() == [True, True, False, False]  # an 8 s gap, and past the end
    drive = loop_drive(laps=0.5, seed=4)
    t = (drive.t * 1e6).astype(np.int64)
    res = compare_trajectories(Trajectory(t, drive.true), Trajectory(t[::3] + 1000, drive.odom[::3]))
    assert res["matched"] == int(np.sum(t[::3] + 1000 <= t[-1])) and res["ate"]["rmse"] > 0.005
    assert [r["delta_m"] for r in res["rpe"]] == [0.5, 1.0, 2.0]
    with pytest.raises(MetricsError, match="share a clock"):
        compare_trajectories(Trajectory(t, drive.true), Trajectory(t + 10**12, drive.odom))


def _grid(cells, ox=0.0, oy=0.0, mpc=0.05):
    return OccupancyGrid(ox, oy, mpc, np.asarray(cells, np.int8))


def _room(w=40, h=30, thick=1, shift=0):
    """Free space inside walls, in a grid with a 2-cell unknown margin; ``shift`` moves it in x."""
    c = np.zeros((h + 4, w + 4), np.int8)
    room = np.full((h, w), -50, np.int8)
    room[:thick, :] = room[-thick:, :] = 100
    room[:, :thick] = room[:, -thick:] = 100
    c[2:2 + h, 2 + shift:2 + shift + w] = room
    return c


def test_wall_thickness():
    assert wall_thickness(_grid(_room()))["median_cells"] == 1.0
    # Only the four corners (a run of a whole wall both ways) are not one cell thick.
    assert wall_thickness(_grid(_room()))["one_cell_fraction"] == pytest.approx(1 - 4 / 136)
    assert wall_thickness(_grid(_room(thick=2)))["median_cells"] == 2.0
    diag = np.zeros((30, 30), np.int8)
    idx = np.arange(30)
    diag[idx, idx] = 100
    diag[(idx // 2), idx] = 100  # a 26-degree line, drawn 8-connected
    t = wall_thickness(_grid(diag))
    assert t["median_cells"] == 1.0
    assert wall_thickness(_grid(np.zeros((3, 3))))["occupied_cells"] == 0


def test_map_comparison():
    ref = _grid(_room())
    same = compare_maps(ref, ref)
    assert same["agreement"] == 1.0 and same["occupied_precision"] == 1.0 and same["occupied_recall"] == 1.0
    # The same room drawn one cell off: agrees within one cell, not within none.
    shifted = _grid(_room(shift=1))
    assert compare_maps(shifted, ref)["occupied_f1"] == 1.0
    assert compare_maps(shifted, ref, tolerance=0)["occupied_f1"] < 0.6
    # A crop of the reference with its own origin lines up with it by the origins.
    crop = _grid(_room()[5:, 10:], ox=10 * 0.05, oy=5 * 0.05)
    res = compare_maps(crop, ref)
    assert res["agreement"] == 1.0 and res["frame"]["offset_cells"] == [-10, -5]
    assert res["coverage_of_reference"] == pytest.approx((crop.cells != 0).sum() / (ref.cells != 0).sum())
    assert res["occupied_recall"] < 1.0
    # A wall where the reference has free space disagrees.
    wrong = _room()
    wrong[17, 5:35] = 100
    bad = compare_maps(_grid(wrong), ref)
    assert bad["agreement"] < 1.0 and bad["occupied_precision"] < 1.0 and bad["occupied_recall"] == 1.0
    with pytest.raises(MetricsError, match="resolutions differ"):
        compare_maps(_grid(_room(), mpc=0.025), ref)


def test_cli_compare_map(tmp_path, capsys):
    from botlab.cli import main

    _grid(_room()).save_map(tmp_path / "ref.map")
    _grid(_room(shift=1)).save_map(tmp_path / "est.map")
    assert main(["compare", "map", str(tmp_path / "est.map"), str(tmp_path / "ref.map"), "--json"]) == 0
    assert '"occupied_f1": 1.0' in capsys.readouterr().out
    assert main(["compare", "map", str(tmp_path / "est.map"), str(tmp_path / "ref.map")]) == 0
    assert "agreement 1.000" in capsys.readouterr().out
    assert main(["compare", "map", str(tmp_path / "est.map"), str(tmp_path / "nope.map")]) == 2
    assert "nope.map: no such file" in capsys.readouterr().err


def test_cli_compare_trajectory(tmp_path, capsys):
    import json

    import mbot_lcm_msgs as msgs
    from botlab.cli import main
    from botlab.messages import pose_msg
    from botlab.runtime.lcmlog import LogWriter

    drive = loop_drive(laps=0.5, seed=5)
    t = (drive.t * 1e6).astype(np.int64)
    with LogWriter(tmp_path / "run.log") as w:
        for ti, true, odo in zip(t, drive.true, drive.odom):
            w.write("TRUE_POSE", pose_msg(ti, *true).encode(), ti)
            w.write("ODOMETRY", pose_msg(ti, *odo, msgs.odometry_t).encode(), ti)
    log = str(tmp_path / "run.log")
    assert main(["compare", "trajectory", log, "--estimate", "ODOMETRY", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    direct = compare_trajectories(Trajectory(t, drive.true), Trajectory(t, drive.odom))
    assert res["ate"]["rmse"] == pytest.approx(direct["ate"]["rmse"], rel=1e-4) and res["matched"] == len(t)
    assert main(["compare", "trajectory", log, "--estimate", "ODOMETRY", "--deltas", "1"]) == 0
    assert "RPE over 1 m" in capsys.readouterr().out
    assert main(["compare", "trajectory", log]) == 2
    assert "no messages on SLAM_POSE; channels: ODOMETRY, TRUE_POSE" in capsys.readouterr().err
    assert main(["compare", "trajectory", log, "--estimate", "ODOMETRY", "--deltas", "x"]) == 2


def test_relative_error_on_a_hand_made_trajectory():
    """A square drive that comes back beside its start; the estimate is right except its last
    pose, 0.3 m to the side and 0.1 rad turned: one local relation and the one revisit see it."""
    h = np.pi / 2
    ref = np.array([[0, 0, 0], [2, 0, h], [2, 2, np.pi], [0, 2, -h], [0, 0.5, -h]], float)
    est = ref.copy()
    est[4] = [0.3, 0.5, -h + 0.1]
    (li, lj), (ri, rj) = relation_pairs(ref, local_m=2.0, revisit_radius_m=1.0, revisit_travel_m=5.0)
    assert list(zip(li, lj)) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert list(zip(ri, rj)) == [(0, 4)]
    r = relative_error(ref, est, local_m=2.0, revisit_radius_m=1.0, revisit_travel_m=5.0)
    local, revisit, both = r["local"], r["revisit"], r["all"]
    assert local["pairs"] == 4 and revisit["pairs"] == 1 and both["pairs"] == 5
    assert local["trans_mean"] == pytest.approx(0.075)
    assert local["trans_std"] == pytest.approx(np.sqrt(0.016875))
    assert local["rot_mean_rad"] == pytest.approx(0.025)
    assert revisit["trans_mean"] == pytest.approx(0.3) and revisit["trans_std"] == pytest.approx(0.0)
    assert revisit["rot_mean_rad"] == pytest.approx(0.1)
    assert both["trans_mean"] == pytest.approx(0.12)
    assert r["max_step_error_m"] == pytest.approx(0.3)
    exact = relative_error(ref, ref, local_m=2.0, revisit_radius_m=1.0, revisit_travel_m=5.0)
    assert exact["all"]["trans_mean"] == pytest.approx(0.0, abs=1e-12)
