"""Worlds: map files, the maze generator, built-ins, and the ground-truth helpers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.errors import BotlabError
from botlab.sim.worlds import generate_maze
from botlab.sim.world import World
from botlab.sim.worlds import BUILTIN, load_world
from botlab.maps.grid import OccupancyGrid

ROBOT_RADIUS = 0.1


def _box_world(n: int = 20, res: float = 0.05) -> World:
    walls = np.zeros((n, n), bool)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    walls[8:12, 8:12] = True
    return World(walls, -n * res / 2, -n * res / 2, res, (-0.3, -0.3, 0.0), "box")


def test_map_takes_only_known_free_cells_as_free():
    cells = np.zeros((4, 5), np.int8)
    cells[1:3, 1:4] = -50          # known free
    cells[2, 2] = 0                # unknown inside: wall
    cells[1, 3] = 20               # occupied: wall
    w = World.from_grid(OccupancyGrid(-1.0, 2.0, 0.5, cells))
    assert w.walls.tolist() == (cells >= 0).tolist()
    assert w.is_free(-1.0 + 1.25, 2.0 + 0.75)           # cell (1, 1)
    assert not w.is_free(-1.0 + 1.25, 2.0 + 1.25)       # cell (2, 2), unknown
    assert not w.is_free(-5.0, 2.5)                     # outside the grid


def test_world_from_png_and_map_files(tmp_path):
    from botlab.maps.files import save_grid

    grid = _box_world().to_occupancy_grid(visible_only=False)
    for name in ("w.map", "w.png", "w.pgm"):
        save_grid(grid, tmp_path / name)
        w = load_world(tmp_path / name)
        assert w.walls.tolist() == _box_world().walls.tolist(), name


def test_bad_world_specs_are_one_clear_error(tmp_path):
    for spec in ("nowhere", "maze:x", "maze:1:0x3", "maze:1:3x100", str(tmp_path / "missing.map")):
        with pytest.raises(BotlabError):
            load_world(spec)
    bad = tmp_path / "bad.map"
    bad.write_text("0 0 2 2\n")
    with pytest.raises(BotlabError, match="bad.map:1"):
        load_world(bad)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 8), st.integers(1, 8), st.floats(0.0, 0.5))
def test_maze_is_one_connected_free_space(seed, cols, rows, loops):
    w = generate_maze(cols, rows, seed=seed, loops=loops)
    assert w.is_free(0.0, 0.0) and w.disc_is_free(0.0, 0.0, ROBOT_RADIUS)
    assert w.start[2] == (0.0 if cols > 1 else np.pi / 2)
    free = ~w.walls
    assert w.reachable().sum() == free.sum()
    # every cell centre is reachable by the robot's disc, not only by a point
    reach = w.reachable(ROBOT_RADIUS)
    for c in range(cols):
        for r in range(rows):
            gx, gy = w.world_to_cell(c * 0.6, r * 0.6)
            assert reach[gy, gx], (c, r)
    # the tour visits every cell, one open side at a time, and comes back
    tour = w.tour
    assert tour[0] == tour[-1] == (0.0, 0.0)
    visited = {(round(x / 0.6), round(y / 0.6)) for x, y in tour}
    assert visited == {(c, r) for c in range(cols) for r in range(rows)}
    _assert_clear(w, tour, ROBOT_RADIUS + 0.15)


def _assert_clear(w: World, tour, clearance: float) -> None:
    for a, b in zip(tour, tour[1:]):
        assert np.hypot(b[0] - a[0], b[1] - a[1]) > 0
        for t in np.linspace(0, 1, 50):
            x, y = a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])
            assert w.disc_is_free(x, y, clearance), (a, b, t)


def test_maze_is_seeded():
    a, b, c = (generate_maze(6, 6, seed=s) for s in (4, 4, 5))
    assert np.array_equal(a.walls, b.walls) and not np.array_equal(a.walls, c.walls)
    assert load_world("maze:4:6x6").walls.tolist() == a.walls.tolist()


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_a_near_wall_maze_starts_the_robot_that_close_to_a_wall(seed):
    w = load_world(f"maze:{seed}:3x3:near0.1-0.15")
    plain = load_world(f"maze:{seed}:3x3")
    assert np.array_equal(w.walls, plain.walls) and w.start[2] == plain.start[2]
    x, y = w.start[:2]
    assert x == 0.0 or y == 0.0
    face = 0.3 - w.resolution / 2            # the start cell's south and west walls' inner faces
    gap = min(x, y) + face
    assert 0.1 <= gap <= 0.15
    assert w.disc_is_free(x, y, ROBOT_RADIUS) and not w.disc_is_free(x, y, gap + 0.01)
    assert w.reachable(ROBOT_RADIUS).sum() == plain.reachable(ROBOT_RADIUS).sum()
    assert load_world(f"maze:{seed}:3x3:near0.1-0.15").start == w.start   # seeded
    with pytest.raises(BotlabError, match="near-wall start"):
        load_world(f"maze:{seed}:3x3:near0.2-0.4")


def test_maze_walls_are_thin_and_cells_about_0_6_m():
    w = generate_maze(3, 2, seed=1)
    assert w.width * w.resolution == pytest.approx(3 * 0.6 + w.resolution)
    assert w.height * w.resolution == pytest.approx(2 * 0.6 + w.resolution)
    assert w.walls[:, 1:-1][1:-1].mean() < 0.15


@pytest.mark.parametrize("name", sorted(BUILTIN))
def test_builtin_worlds_have_a_free_start(name):
    w = load_world(name)
    x, y, theta = w.start
    assert (x, y, theta) == (0.0, 0.0, 0.0)          # SLAM's frame is the world's
    assert w.disc_is_free(x, y, ROBOT_RADIUS)
    assert w.reachable(ROBOT_RADIUS).sum() * w.resolution ** 2 > 2.0  # m^2 to drive in
    assert w.tour[0] == w.tour[-1] == (0.0, 0.0)
    _assert_clear(w, w.tour, ROBOT_RADIUS + 0.05)


@settings(max_examples=200, deadline=None)
@given(st.floats(-0.499, 0.499), st.floats(-0.499, 0.499), st.floats(0.01, 0.3))
def test_disc_test_is_exact(x, y, r):
    w = _box_world()
    # brute force: distance from (x, y) to every wall square, outside the grid included
    ys, xs = np.nonzero(np.pad(w.walls, 1, constant_values=True))
    x0 = w.origin_x + (xs - 1) * w.resolution
    y0 = w.origin_y + (ys - 1) * w.resolution
    dx = np.maximum(np.maximum(x0 - x, x - (x0 + w.resolution)), 0)
    dy = np.maximum(np.maximum(y0 - y, y - (y0 + w.resolution)), 0)
    d = np.hypot(dx, dy).min()
    if abs(d - r) > 1e-9:
        assert w.disc_is_free(x, y, r) == (d >= r)


def test_distance_to_wall_within_a_cell():
    w = _box_world()
    pts = np.random.default_rng(0).uniform(-0.45, 0.45, size=(300, 2))
    got = w.distance_to_wall(pts[:, 0], pts[:, 1])
    for (x, y), d in zip(pts, got):
        if not w.is_free(x, y):
            assert d == 0.0
            continue
        # exact distance by bisection on the exact disc test
        lo, hi = 0.0, 1.0
        for _ in range(40):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if w.disc_is_free(x, y, mid) else (lo, mid)
        assert abs(d - lo) <= w.resolution


def test_ground_truth_grid():
    w = _box_world()
    g = w.to_occupancy_grid()
    assert (g.cells < 0).sum() == (~w.walls).sum()            # the ring around the box is reachable
    assert not g.occupied()[9:11, 9:11].any()                  # the box's core is never seen
    assert g.occupied()[8, 8] and g.occupied()[0, 5]
    full = w.to_occupancy_grid(visible_only=False)
    assert np.array_equal(full.occupied(), w.walls)
    assert World.from_grid(full).walls.tolist() == w.walls.tolist()


def test_place_moves_a_blocked_start_to_the_nearest_free_spot():
    w = _box_world()
    x, y = w.place(0.0, 0.0, ROBOT_RADIUS)   # inside the box
    assert w.disc_is_free(x, y, ROBOT_RADIUS)
    assert np.hypot(x, y) < 0.3


def test_every_lab_map_gives_a_closed_world_around_the_origin(data_dir):
    maps = sorted(data_dir.glob("maps*/*.map"))
    assert maps
    for path in maps:
        w = load_world(path)
        assert w.disc_is_free(0.0, 0.0, ROBOT_RADIUS), path.name
        reach = w.reachable(ROBOT_RADIUS)
        assert reach.sum() > 0
        # closed: what the robot can reach does not touch the grid's edge
        assert not (reach[0].any() or reach[-1].any() or reach[:, 0].any() or reach[:, -1].any())
