"""``botlab bench astar``: planning time per lab A* test, beside pyastar2d and networkx.

For each of the lab's six tests (``../shared/data/botlab/astar`` with a 0.1 m robot and
``astar_f18`` with 0.075 m, or the built-in suite when the data is absent) every case is planned
``repeats`` times, as the lab's harness does: ``Planner.set_map`` (distance grid and regions)
and ``Planner.prepare`` (ALT landmarks) once per map outside the timed call (``set_map_ms``
reports them), then ``Planner.plan`` from pose to poses timed.
The peers get the same problem, built once per map outside their timed calls too: the same
start and goal cells, the same blocked cells (within the clearance) and the same per-cell cost
(``pyastar2d.astar_path`` with those weights and diagonals; ``networkx.astar_path`` on the
8-connected graph of the passable cells with our step costs and the octile heuristic). A case
whose start or goal is off the map is not given to the peers (they cannot take one).

Each figure is the test's planning time (ms) over all its attempts, with the peers' figures
measured in the same run, ``max_ms`` (the slowest single plan), the CPU time of this thread
for the same calls (``cpu_median_ms``, ``cpu_max_ms``: on a shared machine a plan's wall time
includes whatever the scheduler gave other processes meanwhile), and the targets, on wall and
on CPU time: median at most pyastar2d's, and no plan over 5 ms. Garbage collection is paused
while timing. ``Planner.plan`` returns the poses as an array; its ``robot_path_t`` (Python
objects) is built on first use, after the timed call, as the lab's harness reads its C++ struct.
"""

from __future__ import annotations

import gc
import math
import time

import numpy as np

from botlab.bench.common import SHARED_DATA, figure, peer
from botlab.config import Config
from botlab.planning.astar import SQRT2, Planner, warm_up, world_to_cell32
from botlab.planning.astar_test import GridTest, builtin_suite, load_folder, planner_for

DATA = SHARED_DATA
MAX_PLAN_MS = 5.0


def _step_multiplier(planner: Planner) -> np.ndarray:
    """Per-cell cost multiplier of a step into the cell (inf where blocked), as in the kernel."""
    p = planner.params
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


def _timed(fn, repeats: int) -> list[tuple[float, float]]:
    """(wall ms, this thread's CPU ms) of each of ``repeats`` calls."""
    out = []
    for _ in range(repeats):
        c0 = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        fn()
        t1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        out.append(((t1 - t0) * 1e-6, (c1 - c0) * 1e-6))
    return out


def _bench_test(test: GridTest, planner: Planner, repeats: int, nx_repeats: int) -> dict:
    nx, pyastar2d = peer("networkx"), peer("pyastar2d")

    t0 = time.perf_counter()
    planner.set_map(test.grid)
    planner.prepare()
    set_map_ms = (time.perf_counter() - t0) * 1e3
    grid = test.grid
    mult = _step_multiplier(planner)
    weights = mult.astype(np.float32)
    graph = _nx_graph(nx, mult, grid.meters_per_cell) if nx else None
    mpc = grid.meters_per_cell

    def octile(a, b):
        dx, dy = abs(a[0] - b[0]), abs(a[1] - b[1])
        return (max(dx, dy) + (SQRT2 - 1.0) * min(dx, dy)) * mpc

    ours, pya, netx = [], [], []
    for case in test.cases:
        start = tuple(float(np.float32(v)) for v in case.start)
        goal = tuple(float(np.float32(v)) for v in case.goal)
        planner.plan(start, goal)  # warm the caches as the peers' first call is warmed below
        ours += _timed(lambda: planner.plan(start, goal), repeats)
        s = world_to_cell32(*start, grid.origin_x, grid.origin_y, mpc)
        g = world_to_cell32(*goal, grid.origin_x, grid.origin_y, mpc)
        if not (grid.in_grid(*s) and grid.in_grid(*g)):
            continue

        def run_pya():
            pyastar2d.astar_path(weights, (s[1], s[0]), (g[1], g[0]), allow_diagonal=True)

        def run_nx():
            try:
                nx.astar_path(graph, s, g, heuristic=octile, weight="weight")
            except (nx.NetworkXNoPath, nx.NodeNotFound):
                pass

        if pyastar2d:
            run_pya()
            pya += _timed(run_pya, repeats)
        if nx:
            netx += _timed(run_nx, nx_repeats)
    return {"ours": ours, "pyastar2d": pya, "networkx": netx, "set_map_ms": set_map_ms,
            "cells": grid.width * grid.height}


def run(config: Config, quick: bool = False) -> list[dict]:
    warm_up()
    repeats, nx_repeats = (5, 1) if quick else (50, 2)
    suites = [(name, radius, DATA / name) for name, radius in (("astar", 0.1), ("astar_f18", 0.075))
              if (DATA / name).is_dir()]
    figures = []
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        for label, radius, folder in suites or [("built-in", config.planner.robot_radius, None)]:
            tests = load_folder(folder) if folder else builtin_suite()
            planner = planner_for(config, radius)
            for test in tests:
                r = _bench_test(test, planner, repeats, nx_repeats)
                params = {"data": label, "test": test.name, "robot_radius": radius,
                          "cases": len(test.cases), "repeats": repeats, "cells": r["cells"]}
                wall = {k: np.array([t[0] for t in r[k]]) for k in ("ours", "pyastar2d", "networkx")}
                cpu = {k: np.array([t[1] for t in r[k]]) for k in ("ours", "pyastar2d", "networkx")}
                peers = {name: figure(f"{name} {label}/{test.name}", wall[name], "ms", params=params,
                                      cpu_median_ms=float(np.median(cpu[name])))
                         for name in ("pyastar2d", "networkx") if wall[name].size}
                figures.append(figure(
                    f"astar {label}/{test.name}: plan time", wall["ours"], "ms", params=params,
                    peers=peers, set_map_ms=r["set_map_ms"],
                    max_ms=float(wall["ours"].max()), cpu_median_ms=float(np.median(cpu["ours"])),
                    cpu_max_ms=float(cpu["ours"].max()),
                    ratio_to_pyastar2d=(float(np.median(wall["ours"]) / np.median(wall["pyastar2d"]))
                                        if wall["pyastar2d"].size else None),
                    targets=_targets(wall), targets_cpu=_targets(cpu)))
    finally:
        if gc_was_enabled:
            gc.enable()
    return figures


def _targets(times: dict[str, np.ndarray]) -> dict[str, bool]:
    """The issue's targets: median at most pyastar2d's, no single plan over 5 ms."""
    ours = times["ours"]
    peer = np.median(times["pyastar2d"]) if times["pyastar2d"].size else math.inf
    return {"median_at_most_pyastar2d": bool(np.median(ours) <= peer),
            f"no_plan_over_{MAX_PLAN_MS:g}_ms": bool(ours.max() <= MAX_PLAN_MS)}
