"""The SLAM core in each mode, on a robot driving laps of a synthetic arena."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.config import default_config
from botlab.errors import BotlabError
from botlab.geometry import wrap_angle
from botlab.messages import LidarScan
from botlab.slam.slam import MAX_PENDING_SCANS, Slam
from botlab.slam.synthetic import arena_grid, synthetic_scan

from slam_helpers import drive, lap


@pytest.fixture(scope="module")
def fine_arena():
    """The arena drawn at the SLAM map's default 2.5 cm."""
    return arena_grid(400, 400, 0.025)


def run(slam: Slam, grid, truth, seed=1, poses=False, drift=0.02):
    errors, results = [], []
    for utime, odom, true_pose, msg in drive(grid, truth, seed=seed, drift=drift):
        if poses:
            slam.add_pose(utime, true_pose)
        else:
            slam.add_odometry(utime, odom)
        for r in slam.add_scan(LidarScan.from_msg(msg)):
            results.append(r)
            errors.append((math.hypot(r.pose[0] - true_pose[0], r.pose[1] - true_pose[1]),
                           abs(wrap_angle(r.pose[2] - true_pose[2]))))
    return np.array(errors), results


def near(cells_a: np.ndarray, grid_a, grid_b, tol: float) -> float:
    """Fraction of the occupied cells of grid_a within ``tol`` m of an occupied cell of grid_b."""
    from scipy.ndimage import distance_transform_edt
    d = distance_transform_edt(grid_b.cells <= 0) * grid_b.meters_per_cell
    ys, xs = np.nonzero(cells_a)
    wx, wy = grid_a.cell_to_world(xs, ys)
    bx, by = grid_b.world_to_cell(wx, wy)
    return float(np.mean(d[by, bx] <= tol))


def start_at(pose):
    return default_config().replace(slam={"start_x": float(pose[0]), "start_y": float(pose[1]),
                                          "start_theta": float(pose[2])})


def test_full_slam_tracks_laps_with_drifting_odometry_and_maps_the_walls(fine_arena):
    truth = lap(120)
    slam = Slam(start_at(truth[0]), "full")
    errors, results = run(slam, fine_arena, np.vstack([truth, truth]), drift=0.05)
    assert len(results) == 240
    assert math.sqrt(np.mean(errors[:, 0] ** 2)) < 0.02
    assert math.degrees(math.sqrt(np.mean(errors[:, 1] ** 2))) < 1.0
    assert near(slam.grid.occupied(), slam.grid, fine_arena, 0.05) > 0.95
    assert not any(r.lost for r in results)


def test_odometry_alone_drifts_where_slam_does_not(fine_arena):
    truth = lap(120)
    slam = Slam(start_at(truth[0]), "action-only", seed=2)
    errors, results = run(slam, fine_arena, np.vstack([truth, truth]), drift=0.05)
    # the action model's cloud follows the drifting odometry: several times SLAM's error
    assert math.sqrt(np.mean(errors[:, 0] ** 2)) > 0.05
    assert not any(r.updated is False for r in results[1:])


def test_mapping_only_draws_the_walls_from_the_given_poses(arena):
    slam = Slam(default_config(), "mapping-only")
    truth = lap(60)
    errors, results = run(slam, arena, truth, poses=True)
    assert errors.max() < 1e-9 and slam.filter is None
    assert near(slam.grid.occupied(), slam.grid, arena, 0.03) > 0.97
    # and most of the arena's visible walls were drawn
    assert near(arena.occupied() & (np.abs(arena.cell_to_world(*np.meshgrid(
        np.arange(arena.width), np.arange(arena.height)))[0]) < 2.5), arena, slam.grid, 0.05) > 0.6


def test_localization_only_needs_a_map():
    with pytest.raises(BotlabError, match="needs a map"):
        Slam(default_config(), "localization-only")
    with pytest.raises(BotlabError, match="unknown SLAM mode"):
        Slam(default_config(), "everything")


def test_a_scan_waits_for_odometry_that_covers_it(arena):
    slam = Slam(default_config(), "full")
    gen = drive(arena, lap(MAX_PENDING_SCANS + 5))
    utime, odom, _, msg = next(gen)
    assert slam.add_scan(LidarScan.from_msg(msg)) == []
    assert len(slam.add_odometry(utime - 1, odom)) == 0
    assert len(slam.add_odometry(utime, odom)) == 1
    for _, _, _, msg in gen:  # odometry stalls: the oldest scans are dropped
        slam.add_scan(LidarScan.from_msg(msg))
    assert slam.dropped_scans == 4 and len(slam.pending) == MAX_PENDING_SCANS


def test_global_localization_never_trusts_a_wrong_estimate(arena):
    cfg = default_config().replace(slam={"global_particles": 20000})
    slam = Slam(cfg, "localization-only", grid=arena, global_localization=True, seed=4)
    truth = lap(50)
    errors, results = run(slam, arena, truth)
    converged = np.array([r.converged for r in results])
    assert not converged[0]
    assert np.all(errors[converged, 0] < 0.3)
    assert converged[-10:].all() and errors[-10:, 0].max() < 0.05
    # once found, the cloud is cut down to the tracking count
    assert slam.filter.n == cfg.slam.num_particles


def test_a_growing_map_is_the_map_a_big_enough_one_makes(arena):
    """Scans past each edge of a 1 m grid (the robot looking east, north, west, south): the
    grid grows each time, and after every scan it is the map a fixed 10 m grid makes of the
    same scans, cell for cell (so every earlier cell was kept, in its place)."""
    poses = [(0.3, 0.0, 0.0), (0.0, 0.3, math.pi / 2), (-0.3, 0.0, math.pi), (0.0, -0.3, -math.pi / 2)]
    small = default_config().replace(slam={"map_width": 20, "map_height": 20, "map_origin_x": -0.5,
                                           "map_origin_y": -0.5})
    fixed = default_config().replace(slam={"map_grow": False})
    grown, big = Slam(small, "mapping-only"), Slam(fixed, "mapping-only")
    sizes = []
    for k, pose in enumerate(poses):
        scan = synthetic_scan(arena, pose, utime=1_000_000 * (k + 1), period_us=0)
        for slam in (grown, big):
            slam.add_pose(1_000_000 * (k + 1) - 1, pose)
            slam.add_pose(1_000_000 * (k + 1) + 1, pose)
            slam.add_scan(scan)
        g, b = grown.grid, big.grid
        sizes.append((g.origin_x, g.origin_y, g.width, g.height))
        ox, oy = round((g.origin_x - b.origin_x) / 0.05), round((g.origin_y - b.origin_y) / 0.05)
        x0, y0, x1, y1 = max(ox, 0), max(oy, 0), min(ox + g.width, b.width), min(oy + g.height, b.height)
        assert np.array_equal(g.cells[y0 - oy:y1 - oy, x0 - ox:x1 - ox], b.cells[y0:y1, x0:x1])
        assert np.count_nonzero(g.cells) == np.count_nonzero(b.cells)  # and nothing beyond
    # each scan reached past another edge: east, north, west, south
    assert sizes[0][2] > 20 and sizes[1][3] > 20 and sizes[2][0] < -0.5 and sizes[3][1] < -0.5
