"""Mapping: Bresenham rays against a reference, saturation, range limits."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.slam.mapping import LOG_ODDS_MAX, LOG_ODDS_MIN, Mapping, MapUndo, integrate_rays
from botlab.slam.moving_laser_scan import MovingLaserScan
from botlab.maps.grid import OccupancyGrid


def reference_line(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """Bresenham by its definition: one cell per step along the major axis, the minor
    coordinate the exact line's value rounded to the nearest cell (halves toward the start)."""
    dx, dy = x1 - x0, y1 - y0
    major = max(abs(dx), abs(dy))
    if major == 0:
        return [(x0, y0)]
    out = []
    for i in range(major + 1):
        if abs(dx) >= abs(dy):
            k = math.ceil((2 * i * abs(dy) - major) / (2 * major))
            out.append((x0 + i * np.sign(dx), y0 + k * np.sign(dy)))
        else:
            k = math.ceil((2 * i * abs(dx) - major) / (2 * major))
            out.append((x0 + k * np.sign(dx), y0 + i * np.sign(dy)))
    return out


def one_ray(grid, x0, y0, x1, y1, hit=0, miss=1, max_range=1e9, hit_gap=0):
    """Integrate the ray from the centre of cell (x0, y0) to the centre of cell (x1, y1)."""
    mpc = grid.meters_per_cell
    ox, oy = grid.origin_x + (x0 + 0.5) * mpc, grid.origin_y + (y0 + 0.5) * mpc
    ex, ey = grid.origin_x + (x1 + 0.5) * mpc, grid.origin_y + (y1 + 0.5) * mpc
    r = math.hypot(ex - ox, ey - oy)
    integrate_rays(grid, [ox], [oy], [math.atan2(ey - oy, ex - ox)], [r], hit, miss, 0.0, max_range,
                   hit_gap)


@settings(max_examples=300, deadline=None)
@given(st.integers(0, 59), st.integers(0, 59), st.integers(0, 59), st.integers(0, 59))
def test_ray_cells_match_reference_bresenham(x0, y0, x1, y1):
    grid = OccupancyGrid.empty(60, 60, 0.05, 0.0, 0.0)
    one_ray(grid, x0, y0, x1, y1, hit=5, miss=1)
    expected = reference_line(x0, y0, x1, y1)
    missed = {(int(x), int(y)) for y, x in zip(*np.nonzero(grid.cells == -1))}
    assert missed == set(expected[:-1])
    assert grid.cells[y1, x1] == 5
    assert np.count_nonzero(grid.cells) == len(expected)


@settings(max_examples=100, deadline=None)
@given(st.integers(-30, 90), st.integers(-30, 90), st.integers(-30, 90), st.integers(-30, 90))
def test_rays_leaving_the_grid_touch_only_cells_inside(x0, y0, x1, y1):
    grid = OccupancyGrid.empty(60, 60, 0.05, 0.0, 0.0)
    one_ray(grid, x0, y0, x1, y1, hit=5, miss=1)
    line = reference_line(x0, y0, x1, y1)
    inside = {(x, y) for x, y in line[:-1] if 0 <= x < 60 and 0 <= y < 60}
    missed = {(int(x), int(y)) for y, x in zip(*np.nonzero(grid.cells == -1))}
    assert missed == inside


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 39), st.integers(0, 39), st.integers(0, 39), st.integers(0, 39), st.integers(1, 3))
def test_hit_gap_leaves_the_cells_before_a_hit_unmarked(x0, y0, x1, y1, gap):
    grid = OccupancyGrid.empty(40, 40, 0.05, 0.0, 0.0)
    one_ray(grid, x0, y0, x1, y1, hit=5, miss=1, hit_gap=gap)
    line = reference_line(x0, y0, x1, y1)
    missed = {(int(x), int(y)) for y, x in zip(*np.nonzero(grid.cells == -1))}
    assert missed == set(line[:max(0, len(line) - 1 - gap)])
    assert grid.cells[y1, x1] == 5


def test_log_odds_saturate_at_127_and_minus_127():
    grid = OccupancyGrid.empty(20, 20, 0.05, 0.0, 0.0)
    for _ in range(100):
        one_ray(grid, 2, 10, 15, 10, hit=3, miss=2)
    assert grid.cells[10, 15] == LOG_ODDS_MAX
    assert np.all(grid.cells[10, 2:15] == LOG_ODDS_MIN)
    # and back again: a saturated free cell hit many times climbs to +127 without wrapping
    for _ in range(100):
        one_ray(grid, 2, 10, 10, 10, hit=5, miss=0)
    assert grid.cells[10, 10] == LOG_ODDS_MAX
    assert grid.cells.min() >= LOG_ODDS_MIN


def scan_from(x, y, theta, ranges) -> MovingLaserScan:
    n = len(ranges)
    return MovingLaserScan(np.full(n, x), np.full(n, y), np.asarray(theta, float),
                           np.asarray(ranges, float), np.zeros(n, np.int64))


def test_short_rays_are_dropped_and_long_rays_mark_free_only_to_max_range():
    grid = OccupancyGrid.empty(200, 200, 0.05, -5.0, -5.0)
    mapping = Mapping(hit_odds=3, miss_odds=1, min_range=0.15, max_range=2.0)
    mapping.update(grid, scan_from(0.0, 0.0, [0.0, np.pi / 2, np.pi], [0.1, 3.5, 1.0]))
    # the 0.1 m ray along +x left nothing
    assert np.all(grid.cells[100, 101:] == 0)
    # the 3.5 m ray along +y: free up to 2 m, no hit, nothing beyond
    col = grid.cells[:, 100]
    assert col[100] == -2  # the origin cell, crossed by both long rays
    assert np.all(col[101:139] == -1)
    assert np.all(col[141:] == 0) and col.max() <= 0
    # the 1 m ray along -x: a hit at x = -1 m
    cx, cy = grid.world_to_cell(-1.0 + 1e-6, 0.0)
    assert grid.cells[cy, cx - 1] == 3 or grid.cells[cy, cx] == 3
    assert grid.occupied().sum() == 1


def test_nan_and_zero_ranges_change_nothing():
    grid = OccupancyGrid.empty(50, 50, 0.05)
    Mapping().update(grid, scan_from(0.0, 0.0, [0.0, 1.0, 2.0], [np.nan, 0.0, -1.0]))
    assert not grid.cells.any()


def test_isolated_returns():
    from botlab.slam.mapping import isolated_returns

    r = np.full(12, 2.0)
    assert not isolated_returns(r, 0.15).any()
    r[4], r[0] = 0.6, 3.5           # two spikes (the first wraps round to the last ray)
    r[8:10] = 1.0                    # two rays on a near object agree with each other
    assert np.flatnonzero(isolated_returns(r, 0.15)).tolist() == [0, 4]
    assert not isolated_returns(r, 0.0).any()     # 0: the lab's rule, nothing dropped
    r[6] = 0.0                       # no return is never an outlier
    assert not isolated_returns(r, 0.15)[6]


def test_mapping_drops_isolated_returns():
    from botlab.slam.mapping import Mapping
    from botlab.slam.moving_laser_scan import MovingLaserScan

    n = 360
    th = np.linspace(-np.pi, np.pi, n, endpoint=False)
    r = np.full(n, 2.0)
    r[::37] = 0.7                    # isolated short returns inside the free space
    scan = MovingLaserScan(np.zeros(n), np.zeros(n), th, r, np.zeros(n, np.int64))
    for tol, expect_speckles in ((0.15, False), (0.0, True)):
        grid = OccupancyGrid.empty(100, 100, 0.05, -2.5, -2.5)
        Mapping(outlier_tolerance=tol).update(grid, scan)
        ys, xs = np.nonzero(grid.cells > 0)
        d = np.hypot(*grid.cell_to_world(xs, ys)) if xs.size else np.zeros(0)
        assert (d < 1.5).any() == expect_speckles


def test_a_ray_stops_at_a_sure_wall():
    """A ray longer than the distance to a wall the map is sure of marks nothing beyond it and
    no hit; with wall_odds 0 (the lab's rule) it carves through."""
    for wall_odds, carved in ((100, False), (0, True)):
        grid = OccupancyGrid.empty(60, 20, 0.05, 0.0, 0.0)
        grid.cells[:, 30] = 127                    # a wall at x = 1.5 m
        integrate_rays(grid, [0.52], [0.52], [0.0], [2.0], 3, 1, 0.15, 5.0, 0, wall_odds)
        beyond = grid.cells[10, 31:51]
        assert (beyond < 0).any() == carved and (beyond > 0).any() == carved
        assert (grid.cells[10, 11:30] < 0).all()    # the free space before the wall is marked
        assert grid.cells[10, 30] == (126 if carved else 127)


boxes = st.tuples(st.integers(-5, 25), st.integers(-5, 25), st.integers(1, 12), st.integers(1, 12))


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(boxes, st.integers(-127, 127), st.booleans()), min_size=1, max_size=8),
       st.integers(0, 7))
def test_taking_back_the_kept_scans_restores_the_map_before_them(writes, first_kept):
    # Scans 0.1 s apart write boxes of cells, the grid growing at times; with a horizon that
    # keeps the scans from ``first_kept`` on, taking them back gives the grid as it was before
    # that scan, in the world's place (cells added by growth since stay unknown).
    grid = OccupancyGrid.empty(20, 20, 0.05, 0.0, 0.0)
    grid.cells[:] = np.random.default_rng(0).integers(-127, 128, grid.cells.shape, dtype=np.int8)
    first_kept = min(first_kept, len(writes) - 1)
    undo = MapUndo(horizon=0.1 * (len(writes) - 1 - first_kept) + 0.05)
    before = grid.copy()
    for k, ((x, y, w, h), value, grow) in enumerate(writes):
        if grow:
            shift = grid.grow_to_cover(grid.origin_x - 0.3, grid.origin_y, grid.origin_x, grid.origin_y, block=5)
            if shift is not None:
                undo.moved(shift)
        if k == first_kept:
            before = grid.copy()
        undo.before(grid, k * 100_000, (x, y, x + w, y + h))
        grid.cells[max(y, 0):max(y + h, 0), max(x, 0):max(x + w, 0)] = value
    undo.take_back(grid)
    assert len(undo) == 0
    dx = round((before.origin_x - grid.origin_x) / 0.05)
    dy = round((before.origin_y - grid.origin_y) / 0.05)
    h, w = before.cells.shape
    np.testing.assert_array_equal(grid.cells[dy:dy + h, dx:dx + w], before.cells)
    assert not grid.cells[:, :dx].any()
