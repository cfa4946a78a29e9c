"""A*: path ends and reasons, simplification, and properties on random grids against a plain
Dijkstra and a flood fill."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy import ndimage

from botlab.config import default_config
from botlab.messages import path_message
from botlab.planning.astar import (
    Planner, SearchParams, astar_cells, cost_to_go, nearest_goal, segment_clear, simplify,
    world_to_cell32)
from botlab.planning.obstacle_distance_grid import obstacle_distances
from botlab.maps.grid import OccupancyGrid

MPC = 0.05


def _dijkstra(dist: np.ndarray, start: tuple[int, int], params: SearchParams) -> np.ndarray:
    """Reference: textbook Dijkstra over the same graph (8-connected, no corner cutting, the
    same step cost), written independently of the kernel."""
    h, w = dist.shape
    ok = dist > params.threshold
    best = np.full((h, w), np.inf)
    if not ok[start[1], start[0]]:
        return best
    best[start[1], start[0]] = 0.0
    heap = [(0.0, start)]
    span = params.max_distance_with_cost - params.threshold
    while heap:
        c, (x, y) = heapq.heappop(heap)
        if c > best[y, x]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nx, ny = x + dx, y + dy
                if (dx, dy) == (0, 0) or not (0 <= nx < w and 0 <= ny < h) or not ok[ny, nx]:
                    continue
                if dx and dy and not (ok[y, nx] and ok[ny, x]):
                    continue
                step = MPC * (math.sqrt(2.0) if dx and dy else 1.0)
                d = float(dist[ny, nx])
                if d < params.max_distance_with_cost:
                    step *= 1.0 + ((params.max_distance_with_cost - d) / span) ** params.cost_exponent
                if c + step < best[ny, nx]:
                    best[ny, nx] = c + step
                    heapq.heappush(heap, (c + step, (nx, ny)))
    return best


@st.composite
def _worlds(draw):
    """A random grid of walls, free and unknown cells, planner parameters, and two free cells."""
    w = draw(st.integers(6, 24))
    h = draw(st.integers(6, 24))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    wall_p = draw(st.sampled_from([0.0, 0.05, 0.15, 0.3]))
    cells = np.where(rng.random((h, w)) < wall_p, 100, -100).astype(np.int8)
    cells[rng.random((h, w)) < 0.03] = 0
    params = SearchParams(draw(st.sampled_from([0.0, 0.03, 0.05, 0.075, 0.1])),
                          draw(st.sampled_from([0.0, 0.2, 0.5])),
                          draw(st.sampled_from([1.0, 2.0, 1.5])))
    unknown_is_obstacle = draw(st.booleans())
    dist = obstacle_distances(cells, MPC, unknown_is_obstacle)
    start = (draw(st.integers(0, w - 1)), draw(st.integers(0, h - 1)))
    goal = (draw(st.integers(0, w - 1)), draw(st.integers(0, h - 1)))
    return dist, params, start, goal


def _edge_cost(dist, a, b, params):
    d = float(dist[b[1], b[0]])
    step = MPC * (math.sqrt(2.0) if a[0] != b[0] and a[1] != b[1] else 1.0)
    if d < params.max_distance_with_cost:
        step *= 1.0 + ((params.max_distance_with_cost - d)
                       / (params.max_distance_with_cost - params.threshold)) ** params.cost_exponent
    return step


@settings(max_examples=150, deadline=None)
@given(_worlds())
def test_path_is_passable_cheapest_and_exists_exactly_when_a_flood_fill_connects(world):
    dist, params, start, goal = world
    found = astar_cells(dist, MPC, start, goal, params)
    reference = _dijkstra(dist, start, params)
    ok = dist > params.threshold
    regions = ndimage.label(ok)[0]  # 4-connected: diagonal steps need both sides free
    connected = bool(ok[start[1], start[0]] and ok[goal[1], goal[0]]
                     and regions[start[1], start[0]] == regions[goal[1], goal[0]])
    assert found.found == connected == np.isfinite(reference[goal[1], goal[0]])
    if not found.found:
        return
    cells = found.cells
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    assert ok[cells[:, 1], cells[:, 0]].all()  # never enters a blocked cell
    steps = np.diff(cells, axis=0)
    assert (np.abs(steps).max(axis=1) == 1).all()
    for a, s in zip(cells[:-1], steps):
        if s[0] and s[1]:  # no cutting a blocked corner
            assert ok[a[1], a[0] + s[0]] and ok[a[1] + s[1], a[0]]
    walked = sum(_edge_cost(dist, a, b, params) for a, b in zip(cells[:-1], cells[1:]))
    assert found.cost == pytest.approx(walked, rel=1e-9, abs=1e-12)
    assert found.cost == pytest.approx(reference[goal[1], goal[0]], rel=1e-9, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(_worlds())
def test_cost_to_go_is_dijkstra_everywhere_and_nearest_goal_is_its_minimum(world):
    dist, params, start, goal = world
    reference = _dijkstra(dist, start, params)
    field = cost_to_go(dist, MPC, start, params)
    assert np.array_equal(np.isfinite(field.cost), np.isfinite(reference))
    fin = np.isfinite(reference)
    assert np.allclose(field.cost[fin], reference[fin], rtol=1e-9, atol=1e-12)
    if fin[goal[1], goal[0]]:
        back = field.path_to(goal)
        assert tuple(back.cells[0]) == start and tuple(back.cells[-1]) == goal
    rng = np.random.default_rng(int(dist.size + start[0]))
    goals = rng.random(dist.shape) < 0.1
    near = nearest_goal(dist, MPC, start, goals, params)
    reachable_goals = reference[goals & fin]
    assert near.found == (reachable_goals.size > 0)
    if near.found:
        assert near.cost == pytest.approx(reachable_goals.min(), rel=1e-9, abs=1e-12)
        assert goals[near.cells[-1][1], near.cells[-1][0]]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 4), st.sampled_from([0.1, 0.2, 0.35]))
@example(seed=1500, landmarks=1, wall_p=0.35)  # no cell clear of the walls: no region, no landmark
def test_landmark_heuristic_keeps_plans_cheapest(seed, landmarks, wall_p):
    rng = np.random.default_rng(seed)
    h, w = rng.integers(8, 30, size=2)
    grid = OccupancyGrid.empty(int(w), int(h), MPC, 0.0, 0.0)
    grid.cells[:] = np.where(rng.random((h, w)) < wall_p, 100, -100)
    planner = Planner(SearchParams(0.05, 0.3, 2.0), 0.05, True, landmarks)
    planner.set_map(grid)
    planner.prepare()
    regions = int(planner.regions.max())
    assert planner.landmarks.shape == ((landmarks, h * w) if landmarks and regions else (0, 0))
    dist = planner.distances.distances
    for _ in range(5):
        s, g = rng.integers(0, [w, h], size=(2, 2))
        plan = planner.plan(grid.cell_to_world(*s), grid.cell_to_world(*g))
        reference = _dijkstra(dist, tuple(int(v) for v in s), planner.params)[g[1], g[0]]
        assert plan.found == np.isfinite(reference)
        if plan.found:
            assert plan.cost == pytest.approx(reference, rel=1e-9, abs=1e-12)


def _corridor_grid() -> OccupancyGrid:
    """4 m x 2 m free room with walls round it and a wall with a 0.6 m door at x = 2 m."""
    grid = OccupancyGrid.empty(80, 40, MPC, 0.0, 0.0)
    grid.cells[:] = -100
    grid.cells[0, :] = grid.cells[-1, :] = grid.cells[:, 0] = grid.cells[:, -1] = 100
    grid.cells[:, 40] = 100
    grid.cells[14:26, 40] = -100
    return grid


def _planner(radius: float = 0.1) -> Planner:
    planner = Planner.from_config(default_config(), radius)
    planner.set_map(_corridor_grid())
    return planner


def test_plan_starts_at_the_start_ends_at_the_goal_and_points_each_pose_at_the_next():
    plan = _planner().plan((0.5, 0.3, 1.0), (3.5, 1.7, -2.0), utime=42)
    assert plan.found and plan.reason == ""
    path = path_message(plan.poses, plan.utime)  # what the planner node sends
    poses = [(p.x, p.y, p.theta) for p in path.path]
    assert poses[0][:2] == (0.5, 0.3) and poses[-1] == (3.5, 1.7, -2.0)
    for a, b in zip(poses[:-1], poses[1:]):
        assert a[2] == pytest.approx(math.atan2(b[1] - a[1], b[0] - a[0]))
    assert path.utime == 42 and path.path_length == len(poses)
    # the walk goes through the door, and the simplification leaves few waypoints
    assert 3 <= len(poses) <= 6
    crossings = [a[1] + (b[1] - a[1]) * (2.0 - a[0]) / (b[0] - a[0])
                 for a, b in zip(poses[:-1], poses[1:]) if a[0] < 2.0 <= b[0]]
    assert len(crossings) == 1 and 0.8 < crossings[0] < 1.2


def test_simplified_segments_stay_clear_of_walls():
    planner = _planner()
    plan = planner.plan((0.5, 0.3), (3.5, 1.7))
    cells = [world_to_cell32(x, y, 0.0, 0.0, MPC) for x, y in plan.poses[:, :2].tolist()]
    for a, b in zip(cells[:-1], cells[1:]):
        assert segment_clear(planner.distances.distances, a, b, planner.params)
    assert not planner.path_blocked(plan.poses)


def test_simplify_keeps_the_ends_and_a_subsequence_of_clear_segments():
    planner = _planner()
    dist = planner.distances.distances
    found = astar_cells(dist, MPC, (10, 6), (70, 34), planner.params)
    kept = simplify(found.cells, dist, planner.params)
    assert 2 < len(kept) < len(found.cells) / 5
    assert tuple(kept[0]) == (10, 6) and tuple(kept[-1]) == (70, 34)
    index = [int(np.flatnonzero((found.cells == k).all(axis=1))[0]) for k in kept]
    assert index == sorted(index)
    assert all(segment_clear(dist, a, b, planner.params) for a, b in zip(kept[:-1], kept[1:]))


def test_a_straight_run_is_one_segment():
    plan = _planner().plan((0.3, 1.0), (1.7, 1.0))
    assert len(plan.poses) == 2


@pytest.mark.parametrize("start, goal, words", [
    ((-1.0, 1.0), (1.0, 1.0), "start (-1.000, 1.000) is outside the map"),
    ((1.0, 1.0), (5.0, 1.0), "goal (5.000, 1.000) is outside the map"),
    ((1.0, 1.0), (2.01, 0.3), "goal (2.010, 0.300) is in a wall"),
    ((0.06, 1.0), (1.0, 1.0), "start (0.060, 1.000) is 0.050 m from the nearest obstacle, within the clearance 0.1 m"),
])
def test_bad_ends_give_one_path_pose_and_a_reason(start, goal, words):
    plan = _planner().plan(start, goal)
    assert not plan.found and len(plan.poses) == 1
    assert plan.poses[0, 0] == pytest.approx(start[0])
    assert words in plan.reason


def test_unknown_space_and_a_closed_door():
    grid = _corridor_grid()
    grid.cells[5:10, 5:10] = 0
    planner = Planner.from_config(default_config(), 0.1)
    planner.set_map(grid)
    assert "is in unknown space" in planner.plan((0.35, 0.35), (1.0, 1.0)).reason
    grid = _corridor_grid()
    grid.cells[14:26, 40] = 100
    planner.set_map(grid)
    plan = planner.plan((0.5, 1.0), (3.5, 1.0))
    assert not plan.found and "no passage with 0.1 m clearance joins them" in plan.reason


def test_a_wider_robot_does_not_fit_the_door():
    assert _planner(0.1).plan((0.5, 1.0), (3.5, 1.0)).found
    assert not _planner(0.35).plan((0.5, 1.0), (3.5, 1.0)).found


def test_path_blocked_when_the_map_closes_the_way_and_the_distance_grid_is_cached():
    planner = _planner()
    plan = planner.plan((0.5, 1.0), (3.5, 1.0))
    grid = _corridor_grid()
    assert planner.set_map(grid) is False  # same content: nothing rebuilt
    grid.cells[14:26, 40] = 100
    assert planner.set_map(grid) is True
    assert planner.path_blocked(plan.poses)


def test_planning_through_the_field_and_to_the_nearest_of_many():
    planner = _planner()
    field = planner.cost_to_go((0.5, 1.0))
    direct = planner.plan((0.5, 1.0), (3.5, 1.0))
    via = planner.path_from_field(field, (0.5, 1.0), (3.5, 1.0))
    assert via.cost == pytest.approx(direct.cost)
    goals = np.zeros((40, 80), bool)
    goals[20, 70] = goals[20, 20] = True
    near = planner.plan_to_nearest((0.5, 1.0), goals)
    assert near.found and near.poses[-1, 0] == pytest.approx(1.025)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), block=st.booleans(), size=st.integers(1, 14))
def test_map_update_plans_as_a_rebuilt_map(seed, block, size):
    """A map changed in one square and brought up to date by ``Planner.update`` (the changed
    window only) gives the same regions and the same plan costs as a planner built afresh on
    the changed map, whether walls appeared (landmarks kept) or opened (landmarks dropped)."""
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid.empty(60, 50, MPC, 0.0, 0.0)
    grid.cells[:] = np.where(rng.random((50, 60)) < 0.15, 100, -100).astype(np.int8)
    params = SearchParams(0.1, 0.3, 2.0)
    planner = Planner(params, 0.1, landmarks=2)
    planner.set_map(grid)
    planner.prepare()
    changed = grid.copy()
    x, y = rng.integers(0, 60 - size), rng.integers(0, 50 - size)
    changed.cells[y:y + size, x:x + size] = 100 if block else -100
    assert planner.set_map(changed) == bool((changed.cells != grid.cells).any())
    fresh = Planner(params, 0.1, landmarks=2)
    fresh.set_map(changed)
    reach = params.max_distance_with_cost + 2 * MPC
    assert np.allclose(np.minimum(planner.distances.distances, reach), np.minimum(fresh.distances.distances, reach))
    pairs = set(zip(planner.regions.ravel().tolist(), fresh.regions.ravel().tolist()))
    assert len(pairs) == len(np.unique(planner.regions)) == len(np.unique(fresh.regions))  # one partition
    free = np.argwhere(fresh.regions > 0)
    for _ in range(5):
        (ay, ax), (by, bx) = free[rng.integers(len(free), size=2)]
        a, b = grid.cell_to_world(ax, ay), grid.cell_to_world(bx, by)
        got, want = planner.plan(a, b), fresh.plan(a, b)
        assert got.found == want.found
        if want.found:
            assert math.isclose(got.cost, want.cost, rel_tol=1e-9)
