"""``botlab bench astar``: what a plan costs, per lab A* test and on two 2000 x 2000 maps,
beside pyastar2d and networkx.

Every time is process CPU time (``median``; its wall time in ``wall``), and every ratio is on
CPU time. A call's cost is given whole: the precomputation per map (``precompute``: the
obstacle distance grid and the region labels of ``Planner.set_map``, and the ALT landmarks of
``Planner.prepare``, each timed) and the plan with the landmarks (after ``prepare``, as the
lab's harness times ``planPath`` after ``setMap``) and without them (a planner with
``landmarks = 0``: what a plan costs on a map that just changed). A start and goal in different
regions are answered from the labels without a search, so a test's no-path cases are counted
apart from its path cases (``path_cases_*``).

Lab tests: ``../shared/data/botlab/astar`` (0.1 m robot) and ``astar_f18`` (0.075 m), or the
built-in suite when the data is absent; every case planned ``repeats`` times. The peers get the
same problem, built once per map outside their timed calls: the same start and goal cells, the
same blocked cells (within the clearance) and the same per-cell cost (``pyastar2d.astar_path``
with those weights and diagonals, which allocates its own search arrays per call;
``networkx.astar_path`` on the 8-connected graph of the passable cells with our step costs and
the octile heuristic). A case whose start or goal is off the map is not given to the peers.

Large maps (2000 x 2000 cells of 5 cm, 100 m square): a seeded maze of 0.6 m corridors
(:func:`botlab.maps.maze.carve`) and an open building (10 m rooms joined by 1.2 m doors, with
pillars). Per map: the precomputation, then four seeded start/goal pairs far apart planned with
and without landmarks and by pyastar2d; then a map update and replan, as exploration does it:
one 1 m square of the map changes beside the last path (a wall appears across it, or a wall
nearby opens) and ``Planner.set_map`` brings the distances and labels up to date in the
changed window only (:meth:`Planner.update`) before the same plan is made again, timed
together; beside it the same replan after a full rebuild.

Garbage collection is paused while timing. ``Planner.plan`` returns the poses as an array;
its ``robot_path_t`` (Python objects) is built on first use, after the timed call, as the lab's
harness reads its C++ struct.
"""

from __future__ import annotations

import copy
import gc
import math
from functools import partial
from pathlib import Path

import numpy as np

from botlab.bench.common import SHARED_DATA, Timings, figure, peer, timings
from botlab.config import Config
from botlab.maps.grid import OccupancyGrid
from botlab.maps.maze import carve, wall_cells
from botlab.planning.astar import SQRT2, Planner, warm_up, world_to_cell32
from botlab.planning.astar_test import GridTest, builtin_suite, load_folder, planner_for

DATA = SHARED_DATA
MAX_PLAN_MS = 5.0
BIG_CELLS = 2000
BIG_MPC = 0.05
UPDATE_REPLAN_MS = 100.0


def _step_multiplier(planner: Planner) -> np.ndarray:
    """Per-cell cost multiplier of a step into the cell (inf where blocked), as in the kernel."""
    p = planner.params
    assert planner.distances is not None, "Planner.set_map first"
    d = planner.distances.distances.astype(np.float64)
    r = np.clip((p.max_distance_with_cost - d) / max(p.max_distance_with_cost - p.threshold, 1e-12), 0.0, None)
    mult = 1.0 + np.where(d < p.max_distance_with_cost, r ** p.cost_exponent, 0.0)
    mult[d <= p.threshold] = np.inf
    return mult


def _nx_graph(nx, mult: np.ndarray, mpc: float):
    h, w = mult.shape
    ok = np.isfinite(mult)
    graph = nx.Graph()
    ys, xs = np.nonzero(ok)
    graph.add_nodes_from(zip(xs.tolist(), ys.tolist()))
    # directed step costs differ (the cost is the entered cell's); an undirected graph needs one
    # weight per edge, so each edge carries the larger: still the same blocked cells and the
    # same connectivity, and networkx's answer is timed, not compared
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        x1, y1 = xs + dx, ys + dy
        keep = (x1 < w) & (y1 >= 0) & (y1 < h)
        x0, y0, x1, y1 = xs[keep], ys[keep], x1[keep], y1[keep]
        keep = ok[y1, x1]
        if dx and dy:  # no corner cutting
            keep &= ok[y0, x1] & ok[y1, x0]
        x0, y0, x1, y1 = x0[keep], y0[keep], x1[keep], y1[keep]
        weight = mpc * (SQRT2 if dx and dy else 1.0) * np.maximum(mult[y0, x0], mult[y1, x1])
        graph.add_weighted_edges_from(zip(zip(x0.tolist(), y0.tolist()), zip(x1.tolist(), y1.tolist()),
                                          weight.tolist()))
    return graph


def _octile(mpc: float):
    def octile(a, b):
        dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
        return (max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)) * mpc
    return octile


def _nx_astar(nx, graph, start: tuple[int, int], goal: tuple[int, int], heuristic) -> None:
    """networkx's A* from cell to cell; no path is an answer, not an error."""
    try:
        nx.astar_path(graph, start, goal, heuristic=heuristic, weight="weight")
    except (nx.NetworkXNoPath, nx.NodeNotFound):
        pass


def _float32(p: tuple[float, float]) -> tuple[float, float]:
    """A point as ``pose_xyt_t`` carries it (float32)."""
    return float(np.float32(p[0])), float(np.float32(p[1]))


def _precompute(planner: Planner, grid: OccupancyGrid) -> dict[str, Timings]:
    """The CPU and wall time of ``set_map`` (distances + labels) and ``prepare`` (landmarks)
    on a planner that has no map yet."""
    built = timings(lambda: planner.set_map(grid), 1, warmup=0)
    prepared = timings(planner.prepare, 1, warmup=0)
    return {"set_map": built, "landmarks": prepared}


def _bench_test(test: GridTest, planner: Planner, plain: Planner, repeats: int, nx_repeats: int) -> dict:
    nx, pyastar2d = peer("networkx"), peer("pyastar2d")
    grid = test.grid
    pre = _precompute(planner, grid)
    plain.set_map(grid)
    mult = _step_multiplier(planner)
    weights = mult.astype(np.float32)
    graph = _nx_graph(nx, mult, grid.meters_per_cell) if nx else None
    mpc = grid.meters_per_cell
    octile = _octile(mpc)
    out: dict[str, list[Timings]] = {k: [] for k in ("ours", "ours_no_landmarks", "pyastar2d", "networkx",
                                                     "path_ours", "path_pyastar2d")}
    for case in test.cases:
        start, goal = _float32(case.start), _float32(case.goal)
        ours = timings(partial(planner.plan, start, goal), repeats)
        out["ours"].append(ours)
        out["ours_no_landmarks"].append(timings(partial(plain.plan, start, goal), repeats))
        found = planner.plan(start, goal).found
        if found:
            out["path_ours"].append(ours)
        s = world_to_cell32(*start, grid.origin_x, grid.origin_y, mpc)
        g = world_to_cell32(*goal, grid.origin_x, grid.origin_y, mpc)
        if not (grid.in_grid(*s) and grid.in_grid(*g)):
            continue
        if pyastar2d:
            pya = timings(partial(pyastar2d.astar_path, weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True),
                          repeats)
            out["pyastar2d"].append(pya)
            if found:
                out["path_pyastar2d"].append(pya)
        if nx:
            out["networkx"].append(timings(partial(_nx_astar, nx, graph, s, g, octile), nx_repeats, warmup=0))
    merged = {k: sum(v[1:], v[0]) if v else None for k, v in out.items()}
    return {**merged, "precompute": pre, "cells": grid.width * grid.height}


def _ratio(peer: dict | None, ours: dict) -> float | None:
    return peer["median"] / ours["median"] if peer and ours["median"] > 0 else None


def _lab_figures(config: Config, quick: bool) -> list[dict]:
    repeats, nx_repeats = (5, 1) if quick else (50, 2)
    suites: list[tuple[str, float, Path | None]] = [(name, radius, DATA / name) for name, radius in (("astar", 0.1), ("astar_f18", 0.075))
              if (DATA / name).is_dir()]
    figures = []
    for label, radius, folder in suites or [("built-in", config.planner.robot_radius, None)]:
        tests = load_folder(folder) if folder else builtin_suite()
        for test in tests:
            planner = planner_for(config, radius)
            plain = Planner(planner.params, radius, planner.unknown_is_obstacle, landmarks=0)
            r = _bench_test(test, planner, plain, repeats, nx_repeats)
            params = {"data": label, "test": test.name, "robot_radius": radius,
                      "cases": len(test.cases), "repeats": repeats, "cells": r["cells"]}
            peers = {name: figure(f"{name} {label}/{test.name}", r[name], "ms", scale=1e3, params=params)
                     for name in ("pyastar2d", "networkx") if r[name] is not None}
            peers["botlab without landmarks"] = figure(f"botlab without landmarks {label}/{test.name}",
                                                       r["ours_no_landmarks"], "ms", scale=1e3, params=params)
            fig = figure(f"astar {label}/{test.name}: plan time", r["ours"], "ms", scale=1e3, params=params,
                         peers=peers, max_ms=float(r["ours"].cpu.max() * 1e3),
                         max_wall_ms=float(r["ours"].wall.max() * 1e3),
                         precompute={k: figure(k, t, "ms", scale=1e3) for k, t in r["precompute"].items()})
            if r["path_ours"] is not None and r["path_pyastar2d"] is not None:
                fig["path_cases_median_ms"] = float(np.median(r["path_ours"].cpu) * 1e3)
                fig["path_cases_pyastar2d_median_ms"] = float(np.median(r["path_pyastar2d"].cpu) * 1e3)
                fig["path_cases_speedup_vs_pyastar2d"] = (fig["path_cases_pyastar2d_median_ms"]
                                                          / fig["path_cases_median_ms"])
            fig["speedup_vs_pyastar2d"] = _ratio(peers.get("pyastar2d"), fig)
            fig["targets"] = {"median_at_most_pyastar2d": bool(fig["speedup_vs_pyastar2d"] is None
                                                               or fig["speedup_vs_pyastar2d"] >= 1.0),
                              f"no_plan_over_{MAX_PLAN_MS:g}_ms_cpu": fig["max_ms"] <= MAX_PLAN_MS}
            figures.append(fig)
    return figures


# ----- 2000 x 2000 maps -----------------------------------------------------------------------

def big_maze(seed: int = 20, cells: int = BIG_CELLS, corridor: float = 0.6) -> OccupancyGrid:
    """A maze of ``corridor`` m cells filling ``cells`` x ``cells`` grid cells of 5 cm."""
    k = int(round(corridor / BIG_MPC))
    n = (cells - 1) // k
    east, north = carve(n, n, np.random.default_rng(seed), loops=0.1)
    return _grid(wall_cells(east, north, k), cells)


def big_building(seed: int = 20, cells: int = BIG_CELLS, room: float = 10.0, door: float = 1.2) -> OccupancyGrid:
    """An open building: ``room`` m rooms, each wall with a ``door`` m door at a random place,
    and a 0.4 m pillar at random in each room."""
    rng = np.random.default_rng(seed)
    walls = np.zeros((cells, cells), bool)
    walls[0, :] = walls[-1, :] = walls[:, 0] = walls[:, -1] = True
    k, d = int(round(room / BIG_MPC)), int(round(door / BIG_MPC))
    for a in range(k, cells - 1, k):
        walls[a, :] = walls[:, a] = True
        for b in range(0, cells - k + 1, k):
            o = b + int(rng.integers(2, k - d - 2))
            walls[a, o:o + d] = False
            o = b + int(rng.integers(2, k - d - 2))
            walls[o:o + d, a] = False
    for y in range(0, cells - k + 1, k):
        for x in range(0, cells - k + 1, k):
            px, py = x + int(rng.integers(20, k - 28)), y + int(rng.integers(20, k - 28))
            walls[py:py + 8, px:px + 8] = True
    return _grid(walls, cells)


def _grid(walls: np.ndarray, cells: int) -> OccupancyGrid:
    grid = OccupancyGrid.empty(cells, cells, BIG_MPC, 0.0, 0.0)
    grid.cells[:] = -100
    h, w = min(walls.shape[0], cells), min(walls.shape[1], cells)
    grid.cells[:h, :w][walls[:h, :w]] = 100
    return grid


def _pairs(planner: Planner, count: int, seed: int = 3) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """``count`` seeded start/goal points on passable cells of the largest region, at least
    half the map apart."""
    rng = np.random.default_rng(seed)
    labels = planner.regions
    big = np.argmax(np.bincount(labels.ravel())[1:]) + 1
    ys, xs = np.nonzero(labels == big)
    g = planner.grid
    assert g is not None, "Planner.set_map first"
    out: list[tuple[tuple[float, float], tuple[float, float]]] = []
    while len(out) < count:
        i, j = rng.integers(xs.size, size=2)
        if math.hypot(xs[i] - xs[j], ys[i] - ys[j]) >= 0.5 * g.width:
            out.append((g.cell_to_world(xs[i], ys[i]), g.cell_to_world(xs[j], ys[j])))
    return out


def _change(grid: OccupancyGrid, path: np.ndarray, kind: str) -> tuple[slice, slice, np.ndarray]:
    """A 1 m square at the middle of ``path`` (cells): a wall across the path ("block"), or
    the walls round the wall cell nearest to it opened ("open"). Returns the square and its
    new cells."""
    cx, cy = path[len(path) // 2]
    half = int(round(0.5 / grid.meters_per_cell))
    if kind == "open":
        r = 10 * half  # the nearest wall within 5 m (a room of the building is 10 m)
        ys, xs = np.nonzero(grid.cells[max(cy - r, 0):cy + r, max(cx - r, 0):cx + r] > 0)
        cx, cy = max(cx, r), max(cy, r)
        i = int(np.argmin((xs - r) ** 2 + (ys - r) ** 2))
        cx, cy = cx - r + xs[i], cy - r + ys[i]
    rows = slice(max(cy - half, 1), min(cy + half, grid.height - 1))
    cols = slice(max(cx - half, 1), min(cx + half, grid.width - 1))
    new = grid.cells[rows, cols].copy()
    new[:] = 100 if kind == "block" else -100
    return rows, cols, new


def _local_pair(grid: OccupancyGrid, path: np.ndarray, metres: float = 5.0):
    """The cells of ``path`` about ``metres`` before and after its middle: a replan at
    exploration's scale round a change at the middle."""
    steps = np.r_[0.0, np.cumsum(np.hypot(*np.diff(path, axis=0).T))] * grid.meters_per_cell
    mid = len(path) // 2
    a = int(np.searchsorted(steps, steps[mid] - metres))
    b = min(int(np.searchsorted(steps, steps[mid] + metres)), len(path) - 1)
    return grid.cell_to_world(*path[a]), grid.cell_to_world(*path[b])


def _update_replan(planner: Planner, grid: OccupancyGrid, plan, start, goal, kind: str, repeats: int) -> dict:
    """Map update (a change at the middle of ``plan``) + the replan from ``start`` to ``goal``,
    timed together, each time on a copy of ``planner`` as it stands (map set, landmarks made);
    and the same replan after a full rebuild on a new planner."""
    rows, cols, new = _change(grid, plan.cells, kind)
    changed = grid.copy()
    changed.cells[rows, cols] = new
    current = [planner]

    def fresh_copy():
        current[0] = copy.deepcopy(planner)

    def update_replan():
        current[0].set_map(changed)
        return current[0].plan(start, goal)

    inc = timings(update_replan, repeats, warmup=1, setup=fresh_copy)
    kept_landmarks = bool(current[0].landmarks.size)
    incremental_cost = current[0].plan(start, goal).cost

    def rebuild_replan():
        current[0] = Planner(planner.params, planner.robot_radius, planner.unknown_is_obstacle, planner.n_landmarks)
        current[0].set_map(changed)
        return current[0].plan(start, goal)

    full = timings(rebuild_replan, max(1, repeats // 3), warmup=0)
    rebuilt_cost = current[0].plan(start, goal).cost
    same = math.isclose(incremental_cost, rebuilt_cost, rel_tol=1e-9) or incremental_cost == rebuilt_cost
    return {"incremental": inc, "full": full, "same_cost": bool(same), "kept_landmarks": kept_landmarks,
            "cells_changed": int(np.count_nonzero(changed.cells != grid.cells))}


def _update_only(planner: Planner, grid: OccupancyGrid, plan, repeats: int = 7) -> Timings:
    """``Planner.set_map`` of a map changed at the middle of ``plan`` (distances, labels)."""
    rows, cols, new = _change(grid, plan.cells, "block")
    changed = grid.copy()
    changed.cells[rows, cols] = new
    current = [planner]
    return timings(lambda: current[0].set_map(changed), repeats, warmup=0,
                   setup=lambda: current.__setitem__(0, copy.deepcopy(planner)))


def _big_figures(config: Config, quick: bool) -> list[dict]:
    pyastar2d = peer("pyastar2d")
    figures = []
    radius = config.planner.robot_radius
    for name, make in (("maze", big_maze), ("building", big_building)):
        grid = make()
        planner = planner_for(config, radius)
        plain = Planner(planner.params, radius, planner.unknown_is_obstacle, landmarks=0)
        pre = _precompute(planner, grid)
        plain.set_map(grid)
        weights = _step_multiplier(planner).astype(np.float32)
        params = {"map": f"{name} {grid.width}x{grid.height} @ {grid.meters_per_cell} m", "robot_radius": radius,
                  "landmarks": planner.n_landmarks}
        pairs = _pairs(planner, 2 if quick else 4)
        repeats = 1 if quick else 3
        mine, plain_runs, peer_runs = [], [], []
        for start, goal in pairs:
            mine.append(timings(partial(planner.plan, start, goal), repeats))
            plain_runs.append(timings(partial(plain.plan, start, goal), repeats))
            s = world_to_cell32(*start, 0.0, 0.0, grid.meters_per_cell)
            g = world_to_cell32(*goal, 0.0, 0.0, grid.meters_per_cell)
            if pyastar2d:
                peer_runs.append(timings(partial(pyastar2d.astar_path, weights, (s[1], s[0]), (g[1], g[0]),
                                                 allow_diagonal=True), repeats))
        ours, plain_t = sum(mine[1:], mine[0]), sum(plain_runs[1:], plain_runs[0])
        pya = sum(peer_runs[1:], peer_runs[0]) if peer_runs else None
        pp = {**params, "pairs": len(pairs), "repeats": repeats}
        peers = {"botlab without landmarks": figure(f"botlab without landmarks {name}", plain_t, "ms", scale=1e3,
                                                    params=pp)}
        if pya is not None:
            peers["pyastar2d"] = figure(f"pyastar2d {name}", pya, "ms", scale=1e3, params=pp)
        fig = figure(f"astar {name} 2000x2000: plan time", ours, "ms", scale=1e3, params=pp, peers=peers,
                     precompute={k: figure(k, t, "ms", scale=1e3) for k, t in pre.items()})
        fig["speedup_vs_pyastar2d"] = _ratio(peers.get("pyastar2d"), fig)
        fig["speedup_vs_pyastar2d_without_landmarks"] = _ratio(peers.get("pyastar2d"), peers["botlab without landmarks"])
        figures.append(fig)
        far = planner.plan(*pairs[0])
        for kind in ("block", "open"):
            for scale, (start, goal) in (("local", _local_pair(grid, far.cells)), ("far", pairs[0])):
                r = _update_replan(planner, grid, far, start, goal, kind, 3 if quick else 5)
                full = figure(f"full rebuild + replan {name}", r["full"], "ms", scale=1e3, params=params)
                f = figure(f"astar {name} 2000x2000: map update ({kind}, 1 m square) + {scale} replan",
                           r["incremental"], "ms", scale=1e3, peers={"full rebuild + replan": full},
                           params={**params, "change": kind, "cells_changed": r["cells_changed"],
                                   "replan": "10 m of path round the change" if scale == "local"
                                   else "the far pair's whole path"},
                           same_cost_as_full_rebuild=r["same_cost"], landmarks_kept=r["kept_landmarks"])
                f["targets"] = {f"under_{UPDATE_REPLAN_MS:g}_ms_cpu": f["median"] < UPDATE_REPLAN_MS,
                                f"under_{UPDATE_REPLAN_MS:g}_ms_wall": f["wall"]["median"] < UPDATE_REPLAN_MS}
                figures.append(f)
        update = _update_only(planner, grid, far)
        figures.append(figure(f"astar {name} 2000x2000: map update alone (block, 1 m square)", update, "ms",
                              scale=1e3, params=params))
    return figures


def run(config: Config, quick: bool = False) -> list[dict]:
    warm_up()
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _lab_figures(config, quick) + _big_figures(config, quick)
    finally:
        if gc_was_enabled:
            gc.enable()
