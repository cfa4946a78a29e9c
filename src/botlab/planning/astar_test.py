"""The lab's A* test harness (``astar_test``): six grids, their start/goal cases, its rules.

Tests, in the lab's order: empty, filled, narrow constriction, wide constriction, convex, maze.
Each is a map and a list of cases ``start -> goal, should a path exist``. The lab's rules:

- a planning attempt *succeeds* when its path has more than one pose; every attempt is timed,
  into the successful or the failed list of its test;
- a case is *correct* when a path is expected and one is found whose last pose lies in the
  goal's cell and whose every pose is safe (no cell with log-odds > 0 within the robot radius
  of the pose's cell: the lab's ``is_safe_cell``), or when no path is expected and none is found;
- a test *passes* when all its cases are correct.

Poses go through ``pose_xyt_t`` (float32) as in the lab, so a pose on a cell boundary lands in
the cell the lab's harness puts it in. The planner's clearance is the robot radius, as the
lab's ``MotionPlanner`` sets ``minDistanceToObstacle = robotRadius``; the obstacle cost comes
from ``[planner]``.

Data: a folder with the lab's ``NAME.map`` and ``NAME_poses.txt`` files, or
:func:`builtin_suite`, grids of the same kinds that botlab draws itself.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from botlab.config import Config
from botlab.errors import BotlabError
from botlab.planning.astar import Planner, SearchParams, world_to_cell32
from botlab.maps.grid import OccupancyGrid

LAB_TESTS = ("empty", "filled", "narrow", "wide", "convex", "maze")
LAB_FUNCTIONS = {
    "empty": "test_empty_grid", "filled": "test_filled_grid",
    "narrow": "test_narrow_constriction_grid", "wide": "test_wide_constriction_grid",
    "convex": "test_convex_grid", "maze": "test_maze_grid",
}


@dataclass(frozen=True)
class Case:
    """One line of a poses file: start and goal (m, map frame) and whether a path exists."""

    start: tuple[float, float]
    goal: tuple[float, float]
    should_exist: bool


@dataclass
class GridTest:
    name: str
    grid: OccupancyGrid = field(repr=False)
    cases: list[Case]
    source: str  # where the grid and cases came from


def read_poses(path: str | Path) -> list[Case]:
    """The lab's ``*_poses.txt``: ``N`` then ``N`` lines ``sx sy gx gy should_exist``."""
    path = Path(path)
    try:
        lines = path.read_text().split("\n")
    except FileNotFoundError:
        raise BotlabError(f"{path}: no such poses file") from None
    except UnicodeDecodeError:
        raise BotlabError(f"{path}:1: not a text poses file") from None
    try:
        n = int(lines[0].split()[0])
    except (ValueError, IndexError):
        raise BotlabError(f"{path}:1: expected the number of cases, got {lines[0][:40]!r}") from None
    cases = []
    for i in range(1, n + 1):
        text = lines[i] if i < len(lines) else ""
        parts = text.split()
        if len(parts) < 5:
            raise BotlabError(f"{path}:{i + 1}: expected 'start_x start_y goal_x goal_y should_exist', "
                              f"got {text[:60]!r}")
        try:
            sx, sy, gx, gy = (float(v) for v in parts[:4])
            exist = int(parts[4])
        except ValueError:
            raise BotlabError(f"{path}:{i + 1}: not numbers: {text[:60]!r}") from None
        if exist not in (0, 1) or not all(math.isfinite(v) for v in (sx, sy, gx, gy)):
            raise BotlabError(f"{path}:{i + 1}: should_exist must be 0 or 1 and poses finite: {text[:60]!r}")
        cases.append(Case((sx, sy), (gx, gy), bool(exist)))
    return cases


def load_folder(folder: str | Path, names: tuple[str, ...] = LAB_TESTS) -> list[GridTest]:
    """The lab's tests from ``folder`` (``NAME.map`` + ``NAME_poses.txt`` each)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise BotlabError(f"{folder}: no such data folder")
    return [GridTest(n, OccupancyGrid.load_map(folder / f"{n}.map"), read_poses(folder / f"{n}_poses.txt"),
                     str(folder / f"{n}.map")) for n in names]


# ----- the built-in suite --------------------------------------------------------------------

FREE, WALL = -127, 127


def _lab_frame(fill: int) -> OccupancyGrid:
    """15 m x 15 m at 5 cm, centred on the origin, as the lab's constriction grids."""
    grid = OccupancyGrid.empty(300, 300, 0.05, -7.5, -7.5)
    grid.cells[:] = fill
    return grid


def _constriction(gap_cells: int) -> OccupancyGrid:
    """A 0.25 m thick wall across y = 0 with one gap of ``gap_cells`` cells at x = 0."""
    grid = _lab_frame(FREE)
    grid.cells[148:153, :] = WALL
    lo = 150 - gap_cells // 2
    grid.cells[148:153, lo:lo + gap_cells] = FREE
    return grid


def _convex_room() -> OccupancyGrid:
    """A regular octagon room of 1.4 m circumradius, 0.15 m walls, unknown outside."""
    grid = OccupancyGrid.empty(200, 200, 0.05, -5.0, -5.0)
    y, x = np.mgrid[0:200, 0:200]
    px, py = (x + 0.5) * 0.05 - 5.0, (y + 0.5) * 0.05 - 5.0
    angles = np.arange(8) * np.pi / 4 + np.pi / 8
    # the octagon's support function: max over the side normals of the projection
    reach = np.max([px * np.cos(a) + py * np.sin(a) for a in angles], axis=0)
    apothem = 1.4 * np.cos(np.pi / 8)
    grid.cells[reach < apothem + 0.15] = WALL
    grid.cells[reach < apothem] = FREE
    return grid


def _maze(seed: int = 550, cols: int = 4, rows: int = 4, cell: float = 0.6) -> OccupancyGrid:
    """A lab-like maze of ``cols x rows`` cells of ``cell`` metres, 0.1 m walls, unknown outside,
    its lower-left corner at (-cols*cell/2, -rows*cell/2)."""
    from botlab.maps.maze import carve

    east, north = carve(cols, rows, np.random.default_rng(seed), loops=0.1)
    grid = OccupancyGrid.empty(200, 200, 0.05, -5.0, -5.0)
    k = int(round(cell / 0.05))  # cells per maze cell
    x0, y0 = 100 - cols * k // 2, 100 - rows * k // 2
    grid.cells[y0 - 1:y0 + rows * k + 1, x0 - 1:x0 + cols * k + 1] = FREE
    cells = grid.cells

    def wall(xa: int, xb: int, ya: int, yb: int) -> None:
        cells[ya:yb, xa:xb] = WALL

    wall(x0 - 1, x0 + cols * k + 1, y0 - 1, y0 + 1)                          # south
    wall(x0 - 1, x0 + 1, y0 - 1, y0 + rows * k + 1)                          # west
    for r in range(rows):
        for c in range(cols):
            if east[r, c]:
                xe = x0 + (c + 1) * k
                wall(xe - 1, xe + 1, y0 + r * k - 1, y0 + (r + 1) * k + 1)
            if north[r, c]:
                yn = y0 + (r + 1) * k
                wall(x0 + c * k - 1, x0 + (c + 1) * k + 1, yn - 1, yn + 1)
    return grid


def builtin_suite() -> list[GridTest]:
    """The six tests on grids botlab draws itself, with the lab's kinds of cases."""
    constriction_cases = [
        Case((-5.0, 5.0), (5.0, 5.0), True), Case((-5.0, -2.0), (5.0, -3.0), True),
        Case((-5.0, -1.0), (-5.0, 0.05), False), Case((-7.45, 0.0), (-5.0, 0.5), False)]
    half = 0.6 * 4 / 2
    centre = [(-half + 0.3 + 0.6 * c, -half + 0.3 + 0.6 * r) for c, r in ((0, 0), (3, 3), (0, 3), (3, 0), (1, 2))]
    return [
        GridTest("empty", _lab_frame(FREE), [
            Case((-5.0, 0.0), (5.0, 0.0), True), Case((0.0, -5.0), (0.0, 5.0), True),
            Case((-20.0, 0.0), (0.0, 0.0), False), Case((0.0, 0.0), (0.0, 20.0), False),
            Case((-5.0, -5.0), (5.0, 5.0), True)], "built-in"),
        GridTest("filled", _lab_frame(WALL), [
            Case((-5.0, 0.0), (5.0, 0.0), False), Case((0.0, -5.0), (0.0, 5.0), False),
            Case((-15.0, 0.0), (0.0, 0.0), False), Case((-5.0, -5.0), (5.0, 5.0), False)], "built-in"),
        GridTest("narrow", _constriction(3), constriction_cases + [
            Case((0.0, -5.0), (0.0, 5.0), False)], "built-in: 0.15 m gap"),
        GridTest("wide", _constriction(10), constriction_cases + [
            Case((0.0, -5.0), (0.0, 5.0), True)], "built-in: 0.5 m gap"),
        GridTest("convex", _convex_room(), [
            Case((0.0, 0.0), (0.0, 1.0), True), Case((0.0, 0.0), (0.0, 3.0), False),
            Case((0.5, 0.0), (0.0, 0.0), True), Case((0.0, 3.0), (0.0, 0.0), False),
            Case((-0.8, -0.8), (0.8, 0.8), True)], "built-in: octagon room"),
        GridTest("maze", _maze(), [Case(a, b, True) for a, b in zip(centre[:-1], centre[1:])]
                 + [Case(centre[0], (-half, 0.3), False)], "built-in: 4 x 4 maze, seed 550"),
    ]


# ----- the lab's checks ----------------------------------------------------------------------

def is_safe_cell(grid: OccupancyGrid, cx: int, cy: int, robot_radius: float) -> bool:
    """The lab's ``is_safe_cell``: no cell with log-odds > 0 among the cells whose offset from
    (cx, cy) is within the robot radius (cells off the map read as log-odds 0)."""
    mpc = float(np.float32(grid.meters_per_cell))  # the lab's float metersPerCell
    k = int(math.ceil(robot_radius / mpc))
    dy, dx = np.mgrid[-k:k + 1, -k:k + 1]
    near = np.sqrt(dx * dx + dy * dy) * mpc <= robot_radius
    x, y = cx + dx[near], cy + dy[near]
    inside = (x >= 0) & (x < grid.width) & (y >= 0) & (y < grid.height)
    return not bool((grid.cells[y[inside], x[inside]] > 0).any())


def _cell(grid: OccupancyGrid, x: float, y: float) -> tuple[int, int]:
    return world_to_cell32(x, y, grid.origin_x, grid.origin_y, grid.meters_per_cell)


def is_valid_path(poses: np.ndarray, robot_radius: float, grid: OccupancyGrid) -> bool:
    """The lab's ``is_valid_path`` on a path's (n, 3) poses: more than one pose, each in a safe cell."""
    if len(poses) < 2:
        return False
    return all(is_safe_cell(grid, *_cell(grid, x, y), robot_radius) for x, y in poses[:, :2].tolist())


@dataclass
class CaseResult:
    case: Case
    found: bool
    correct: bool
    message: str
    poses: int
    expanded: int
    reason: str


@dataclass
class GridTestResult:
    name: str
    source: str
    cases: list[CaseResult]
    success_us: list[float]
    fail_us: list[float]

    @property
    def passed(self) -> bool:
        return all(c.correct for c in self.cases)


def _judge(case: Case, poses: np.ndarray, grid: OccupancyGrid, radius: float) -> tuple[bool, bool, str]:
    found = len(poses) > 1
    if found:
        found = _cell(grid, *case.goal) == _cell(grid, float(poses[-1, 0]), float(poses[-1, 1]))
    ends = f"({case.start[0]:g},{case.start[1]:g}) -> ({case.goal[0]:g},{case.goal[1]:g})"
    if not found:
        if case.should_exist:
            return False, False, f"Incorrectly found no path between start and goal: {ends}"
        return False, True, f"Correctly found no path between start and goal: {ends}"
    valid = is_valid_path(poses, radius, grid)
    if case.should_exist and valid:
        return True, True, f"Correctly found path between start and goal: {ends}"
    if valid:
        return True, False, f"Incorrectly found valid path between start and goal: {ends}"
    return True, False, f"Incorrectly found unsafe path between start and goal: {ends} Too close to obstacle!"


def _float32_pose(x: float, y: float) -> tuple[float, float]:
    return float(np.float32(x)), float(np.float32(y))


def planner_for(config: Config, robot_radius: float) -> Planner:
    """The harness's planner: clearance = robot radius, obstacle cost from ``[planner]``."""
    p = config.planner
    return Planner(SearchParams(robot_radius, p.max_distance_with_cost, p.cost_exponent),
                   robot_radius, p.unknown_is_obstacle, p.landmarks)


def run_grid_test(test: GridTest, planner: Planner, repeats: int = 1,
                  clock: Callable[[], int] = time.perf_counter_ns) -> GridTestResult:
    """Run one test as the lab's ``test_saved_poses``: ``set_map`` and ``prepare`` (the lab's
    ``setMap``) untimed, then each case planned ``repeats`` times, each attempt timed
    (microseconds)."""
    planner.set_map(test.grid)
    planner.prepare()
    success: list[float] = []
    fail: list[float] = []
    results = []
    for case in test.cases:
        start, goal = _float32_pose(*case.start), _float32_pose(*case.goal)
        plan = None
        for _ in range(max(1, repeats)):
            t0 = clock()
            plan = planner.plan(start, goal)
            dt = (clock() - t0) / 1000.0
            (success if plan.found else fail).append(dt)
        assert plan is not None  # planned at least once
        found, correct, message = _judge(case, plan.poses, test.grid, planner.robot_radius)
        results.append(CaseResult(case, found, correct, message, len(plan.poses),
                                  plan.expanded, plan.reason))
    return GridTestResult(test.name, test.source, results, success, fail)


def timing_stats(samples_us: list[float]) -> dict[str, float] | None:
    """min, mean, median, max and (population) std of timings in microseconds, as the lab's
    boost accumulators print them; None without samples."""
    if not samples_us:
        return None
    s = np.asarray(samples_us, dtype=float)
    return {"n": int(s.size), "min": float(s.min()), "mean": float(s.mean()),
            "median": float(np.median(s)), "max": float(s.max()), "std": float(s.std())}
