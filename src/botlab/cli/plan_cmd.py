"""``botlab astar-test`` (the lab's A* harness) and ``botlab plan`` (one path on a map)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from botlab.cli.common import add_json, config_from_args, emit, parse_pose
from botlab.progress import progress
from botlab.errors import BotlabError
from botlab.fileio import atomic_path, check_outputs


def register(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser(
        "astar-test", help="the lab's A* tests: six grids, correctness and timing",
        description="Run the lab's astar_test: empty, filled, narrow constriction, wide "
                    "constriction, convex and maze grids. Without --data, on grids botlab draws "
                    "itself; with --data DIR, on the lab's NAME.map and NAME_poses.txt files "
                    "(../shared/data/botlab/astar with --robot-radius 0.1, astar_f18 with 0.075). "
                    "Exit 0 when every test passes, 1 otherwise.")
    t.add_argument("--data", metavar="DIR", help="folder of the lab's .map and _poses.txt files")
    t.add_argument("--test", metavar="NAME", default="all",
                   help="empty, filled, narrow, wide, convex, maze, or all (default)")
    t.add_argument("--repeats", metavar="N", type=int, default=1,
                   help="plan each case N times for the timing (default 1)")
    t.add_argument("--robot-radius", metavar="R", type=float,
                   help="metres (default [planner].robot_radius); the planner keeps R from walls, "
                        "as the lab's harness sets minDistanceToObstacle to the robot radius")
    add_json(t)
    t.set_defaults(func=astar_test)

    p = sub.add_parser(
        "plan", help="plan one path on a map file",
        description="Plan a path with A* from START to GOAL on a map (.map, .png, ROS .yaml). "
                    "Exit 0 when a path is found, 1 when none exists. Write a pose that starts "
                    "with a minus sign as --goal=-1.4,1.9.")
    p.add_argument("--map", metavar="FILE", required=True)
    p.add_argument("--start", metavar="X,Y[,THETA]", required=True, help="metres (and radians)")
    p.add_argument("--goal", metavar="X,Y[,THETA]", required=True, help="metres (and radians)")
    p.add_argument("--robot-radius", metavar="R", type=float,
                   help="metres (default [planner].robot_radius); the planner keeps the larger "
                        "of R and [planner].min_distance_to_obstacle from walls")
    p.add_argument("--png", metavar="OUT", help="draw the path over the map and the distance grid")
    add_json(p)
    p.set_defaults(func=plan)


def _radius(args: argparse.Namespace, default: float) -> float:
    r = default if args.robot_radius is None else args.robot_radius
    if not (math.isfinite(r) and r >= 0):
        raise BotlabError(f"--robot-radius: must be a non-negative number of metres, got {r!r}")
    return r


# ----- astar-test ----------------------------------------------------------------------------

def astar_test(args: argparse.Namespace) -> int:
    from botlab.planning.astar import warm_up
    from botlab.planning.astar_test import (
        LAB_FUNCTIONS, LAB_TESTS, builtin_suite, load_folder, planner_for, run_grid_test, timing_stats)

    config = config_from_args(args)
    radius = _radius(args, config.planner.robot_radius)
    if args.repeats < 1:
        raise BotlabError(f"--repeats: must be at least 1, got {args.repeats}")
    by_function = {v: k for k, v in LAB_FUNCTIONS.items()}
    name = by_function.get(args.test, args.test)
    if name != "all" and name not in LAB_TESTS:
        raise BotlabError(f"--test: unknown test {args.test!r}; known: {', '.join(LAB_TESTS)}, all")
    names = LAB_TESTS if name == "all" else (name,)
    tests = load_folder(args.data, names) if args.data else [t for t in builtin_suite() if t.name in names]
    planner = planner_for(config, radius)
    warm_up()  # the lab's C++ has no compile step to charge to its first timed plan
    results = []
    bar = progress(total=sum(len(t.cases) for t in tests), desc="astar-test", unit="case")
    for test in tests:
        results.append(run_grid_test(test, planner, args.repeats))
        bar.update(len(test.cases))
    bar.close()
    passed = sum(r.passed for r in results)
    out = {
        "data": str(args.data) if args.data else "built-in", "robot_radius": radius,
        "repeats": args.repeats, "passed": passed, "total": len(results),
        "complete": passed == len(results),
        "tests": [{
            "name": r.name, "lab_test": LAB_FUNCTIONS[r.name], "source": r.source, "passed": r.passed,
            "cases": [{"start": list(c.case.start), "goal": list(c.case.goal),
                       "should_exist": c.case.should_exist, "found": c.found, "correct": c.correct,
                       "message": c.message, "poses": c.poses, "expanded": c.expanded,
                       "reason": c.reason} for c in r.cases],
            "timing_us": {"success": timing_stats(r.success_us), "fail": timing_stats(r.fail_us)},
        } for r in results],
    }
    emit(args, out, _astar_text)
    return 0 if out["complete"] else 1


def _timing_lines(tests: list[dict], kind: str) -> list[str]:
    lines = []
    for t in tests:
        s = t["timing_us"][kind]
        if s:
            lines.append(f"{t['lab_test']} :: (us)  n {s['n']}  min {s['min']:.1f}  mean {s['mean']:.1f}  "
                         f"median {s['median']:.1f}  max {s['max']:.1f}  std {s['std']:.1f}")
    return lines


def _astar_text(r: dict) -> str:
    lines = [f"A* tests on {r['data']}, robot radius {r['robot_radius']:g} m, {r['repeats']} repeat(s)"]
    for t in r["tests"]:
        lines.append(f"\nSTARTING: {t['lab_test']}  ({t['source']})")
        for c in t["cases"]:
            lines.append(c["message"] + (f"  [{c['reason']}]" if c["reason"] and not c["found"] else ""))
        lines.append(f"{'PASSED!' if t['passed'] else 'FAILED!'} {t['lab_test']}")
    lines.append("\nTiming information for successful planning attempts:")
    lines += _timing_lines(r["tests"], "success")
    lines.append("\nTiming information for failed planning attempts:")
    lines += _timing_lines(r["tests"], "fail")
    if r["complete"]:
        lines.append(f"\nCOMPLETE! All {r['total']} tests were passed.")
    else:
        lines.append(f"\nINCOMPLETE: Passed {r['passed']} of {r['total']} tests.")
    return "\n".join(lines)


# ----- plan ----------------------------------------------------------------------------------

def plan(args: argparse.Namespace) -> int:
    from botlab.planning.astar import Planner
    from botlab.maps.files import load_grid

    config = config_from_args(args)
    start = parse_pose(args.start, "--start")
    goal = parse_pose(args.goal, "--goal")
    radius = _radius(args, config.planner.robot_radius)
    check_outputs({"--png": args.png}, (args.map,))
    grid = load_grid(args.map)
    planner = Planner.from_config(config, radius)
    planner.set_map(grid)
    result = planner.plan(start, goal)
    poses = result.poses.tolist()
    length = float(np.hypot(*np.diff(np.array(poses)[:, :2], axis=0).T).sum()) if len(poses) > 1 else 0.0
    out = {"map": str(args.map), "start": list(start), "goal": list(goal), "robot_radius": radius,
           "clearance": planner.params.clearance, "found": result.found, "reason": result.reason,
           "poses": poses, "length_m": length,
           "cost": result.cost if result.found else None, "expanded": result.expanded}
    if args.png:
        out["png"] = str(_draw(planner, result, start, goal, args.png))
    emit(args, out, _plan_text)
    return 0 if result.found else 1


def _plan_text(r: dict) -> str:
    if not r["found"]:
        text = f"no path: {r['reason']}"
    else:
        text = (f"path of {len(r['poses'])} poses, {r['length_m']:.3f} m, cost {r['cost']:.3f}, "
                f"{r['expanded']} cells expanded\n"
                + "\n".join(f"  {x:8.3f} {y:8.3f} {th:7.3f}" for x, y, th in r["poses"]))
    return text + (f"\npicture {r['png']}" if "png" in r else "")


def _draw(planner, result, start, goal, out: str) -> Path:
    """The map (left) and the distance grid (right), the path drawn over both."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    grid, dg = planner.grid, planner.distances
    mpc = grid.meters_per_cell
    xy = result.poses[:, :2]
    # show the known part of the map and the path, with a margin
    ys, xs = np.nonzero(grid.cells != 0)
    px, py = [start[0], goal[0]], [start[1], goal[1]]
    x_lo = min([grid.origin_x + xs.min() * mpc] + px) if xs.size else min(px)
    x_hi = max([grid.origin_x + (xs.max() + 1) * mpc] + px) if xs.size else max(px)
    y_lo = min([grid.origin_y + ys.min() * mpc] + py) if ys.size else min(py)
    y_hi = max([grid.origin_y + (ys.max() + 1) * mpc] + py) if ys.size else max(py)
    pad = max(0.25, 0.05 * max(x_hi - x_lo, y_hi - y_lo))
    extent = (grid.origin_x, grid.origin_x + grid.width * mpc, grid.origin_y, grid.origin_y + grid.height * mpc)
    cells = grid.cells.astype(float)
    shade = np.where(cells > 0, 0.0, np.where(cells < 0, 1.0, 0.6))
    dist = np.minimum(dg.distances, 2.0 * planner.params.max_distance_with_cost)
    fig, axes = plt.subplots(1, 2, figsize=(12, 6), dpi=110)
    for ax, img, title, kw in (
            (axes[0], shade, "map", {"cmap": "gray", "vmin": 0, "vmax": 1}),
            (axes[1], dist, "obstacle distance (m)", {"cmap": "viridis"})):
        im = ax.imshow(img, origin="lower", extent=extent, interpolation="nearest", **kw)
        if ax is axes[1]:
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
            ax.contour(np.linspace(extent[0] + mpc / 2, extent[1] - mpc / 2, grid.width),
                       np.linspace(extent[2] + mpc / 2, extent[3] - mpc / 2, grid.height),
                       dg.distances, levels=[planner.params.clearance], colors="white", linewidths=0.6)
        if len(xy) > 1:
            ax.plot(xy[:, 0], xy[:, 1], "-o", color="red", markersize=3, linewidth=1.5)
        ax.plot(*start[:2], "s", color="lime", markersize=7, label="start")
        ax.plot(*goal[:2], "*", color="orange", markersize=11, label="goal")
        ax.set_xlim(x_lo - pad, x_hi + pad)
        ax.set_ylim(y_lo - pad, y_hi + pad)
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle("path found" if result.found else f"no path: {result.reason}", fontsize=9)
    fig.tight_layout()
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return Path(out)
