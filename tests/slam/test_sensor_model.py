"""Sensor models: the likelihood field's values, its windowed rebuild, the endpoint scoring."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.ndimage import distance_transform_edt

from botlab.slam.moving_laser_scan import moving_laser_scan
from botlab.messages import LidarScan
from botlab.maps.grid import OccupancyGrid
from botlab.slam.sensor_model import SensorModel
from botlab.slam.synthetic import synthetic_scan


def body_scan(grid, pose, n=180):
    scan = synthetic_scan(grid, pose, num_rays=n)
    return moving_laser_scan(scan, [scan.end_time], [pose], frame_pose=pose)


def test_the_true_pose_scores_best(arena):
    sm = SensorModel()
    sm.set_map(arena)
    pose = (0.3, 0.1, 0.7)
    rays = sm.rays(body_scan(arena, pose))
    offsets = [(0, 0, 0), (0.03, 0, 0), (0, -0.03, 0), (0, 0, 0.03), (0.1, 0.1, -0.1)]
    ll = sm.log_likelihood([pose[0] + o[0] for o in offsets], [pose[1] + o[1] for o in offsets],
                           [pose[2] + o[2] for o in offsets], rays)
    assert np.argmax(ll) == 0 and np.all(ll[1:] < ll[0] - 1.0)


def test_field_values_are_the_mixture_of_the_distance_to_the_nearest_obstacle():
    grid = OccupancyGrid.empty(100, 80, 0.05, 0.0, 0.0)
    grid.cells[40, 20] = 50
    grid.cells[10:14, 70] = 10
    sm = SensorModel(sigma_hit=0.05, z_hit=0.8, z_rand=0.2, max_likelihood_distance=0.5, max_range=5.0)
    f = sm.set_map(grid)
    table = f.table[:-1].reshape(80, 100)
    d = np.minimum(distance_transform_edt(grid.cells <= 0) * 0.05, 0.5)
    p = 0.8 * np.exp(-0.5 * (d / 0.05) ** 2) / (math.sqrt(2 * math.pi) * 0.05) + 0.2 / 5.0
    # the windowed transform gives the whole map's values
    assert np.allclose(table, np.log(p), atol=1e-5)
    assert math.isclose(f.table[-1], math.log(0.2 / 5.0 + 0.8 * math.exp(-50) / (math.sqrt(2 * math.pi) * 0.05)),
                        rel_tol=1e-5)


def test_field_is_rebuilt_only_when_the_occupied_cells_change(arena):
    sm = SensorModel()
    grid = arena.copy()
    first = sm.set_map(grid)
    grid.cells[grid.cells < 0] -= 1  # free space changes, obstacles do not
    assert sm.set_map(grid) is first
    grid.cells[100, 100] = 5
    assert sm.set_map(grid) is not first


def test_finer_table_interpolates_between_cell_centres():
    grid = OccupancyGrid.empty(40, 40, 0.05, 0.0, 0.0)
    grid.cells[20, 10:30] = 100  # a wall along x at y = 1.025 m
    coarse, fine = SensorModel(upsample=1), SensorModel(upsample=2)
    coarse.set_map(grid)
    ff = fine.set_map(grid)
    assert ff.width == 80 and ff.height == 80
    # rays ending in the cell next to the wall, 3 cm and 6.5 cm from its centre line: the coarse
    # field cannot tell them apart, the finer one can
    ys = np.array([1.055, 1.09])
    vals = []
    for sm in (coarse, fine):
        f = sm.field
        ix = np.floor((1.0 - f.origin_x) * f.cells_per_meter).astype(int)
        iy = np.floor((ys - f.origin_y) * f.cells_per_meter).astype(int)
        vals.append(f.table[iy * f.width + ix])
    assert vals[0][0] == vals[0][1]
    assert vals[1][0] > vals[1][1]


def test_endpoint_model_scores_hits_and_near_misses():
    grid = OccupancyGrid.empty(60, 60, 0.05, 0.0, 0.0)
    grid.cells[:, 40] = 60  # a wall along y at x in [2.0, 2.05)
    sm = SensorModel(kind="endpoint")
    sm.set_map(grid)
    scan = moving_laser_scan(
        LidarScan(0, np.array([1.0, 0.96, 0.5]), np.zeros(3), np.zeros(3, np.int64)), [0], [(0, 0, 0)])
    rays = sm.rays(scan)
    # from x = 1.0: the 1.0 m ray ends in the wall (60), the 0.96 m one a cell short (half of 60),
    # the 0.5 m one in free space (0)
    one = [sm.log_likelihood([1.01], [1.5], [0.0], type(rays)(*(a[i:i + 1] for a in
                                                             (rays.ex, rays.ey, rays.dx, rays.dy))))[0]
           for i in range(3)]
    assert np.allclose(np.array(one) * 127, [60, 30, 0], atol=1e-3)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31), st.sampled_from(["likelihood-field", "endpoint"]), st.sampled_from([1, 2]),
       st.lists(st.tuples(st.integers(-30, 90), st.integers(-30, 90), st.integers(1, 25), st.integers(1, 25),
                          st.integers(-127, 127)), min_size=1, max_size=6))
def test_the_incremental_table_equals_a_full_recomputation(seed, kind, upsample, edits):
    """Cells set inside boxes, some boxes past the grid's edges (the grid grows first): the table
    updated only over each box equals the table built from scratch, after every edit."""
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid.empty(60, 60, 0.05)
    grid.cells[:] = rng.choice(np.array([-50, 0, 0, 0, 80], np.int8), grid.cells.shape)
    model = SensorModel(kind, max_likelihood_distance=0.3, upsample=upsample)
    model.set_map(grid)
    for x, y, w, h, value in edits:
        shift = grid.grow_to_cover(grid.origin_x + x * 0.05, grid.origin_y + y * 0.05,
                                   grid.origin_x + (x + w) * 0.05, grid.origin_y + (y + h) * 0.05, block=16)
        dx, dy = shift or (0, 0)
        box = (x + dx, y + dy, x + dx + w, y + dy + h)
        grid.cells[box[1]:box[3], box[0]:box[2]] = np.where(rng.random((h, w)) < 0.3, value, 0)
        incremental = model.update_map(grid, box, (dx, dy)).table.copy()
        full = SensorModel(kind, max_likelihood_distance=0.3, upsample=upsample).set_map(grid)
        np.testing.assert_allclose(incremental, full.table, rtol=0, atol=1e-5)
        assert model.field.width == full.width and model.field.origin_x == full.origin_x
        assert model.occupied_cells == int((grid.cells > 0).sum())
