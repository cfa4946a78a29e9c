"""Planning: an A* path planned in a maze and driven there by the motion controller, and the
timing statistics of the lab's six A* tests.

The planner is :class:`botlab.planning.astar.Planner` (what ``botlab plan`` runs), the drive
:func:`botlab.missions.drive.drive_in_sim` (what ``botlab drive-waypoints`` runs), the tests
:mod:`botlab.planning.astar_test` (``botlab astar-test``).
"""

from __future__ import annotations

import numpy as np

from botlab.bench.astar import DATA
from botlab.fileio import atomic_open
from botlab.missions.drive import drive_in_sim
from botlab.missions.localize import known_map
from botlab.planning.astar import Planner, warm_up
from botlab.planning.astar_test import (
    LAB_TESTS,
    builtin_suite,
    load_folder,
    planner_for,
    run_grid_test,
    timing_stats,
)
from botlab.report.common import Context, Figure, Item, Table, new_figure, save
from botlab.sim.worlds import load_world

MAZE = "maze"
GOAL = (2.4, 2.4)   # the maze's far corner cell


def astar_drive(ctx: Context) -> list[Item]:
    """Plan from the maze's start to its far corner on the known map, drive the path, overlay."""
    world = load_world(MAZE)
    grid = known_map(world)
    map_file, path_file = ctx.data / "maze.map", ctx.data / "maze_path.txt"
    grid.save_map(map_file)
    planner = Planner.from_config(ctx.config)
    planner.set_map(grid)
    plan = planner.plan(world.start, (*GOAL, 0.0))
    if not plan.found:
        raise RuntimeError(f"no A* path in the {MAZE} world: {plan.reason}")
    with atomic_open(path_file, "w") as fh:
        fh.write("# A* path from botlab plan, start left out (x y, m, map frame)\n")
        fh.writelines(f"{x:.17g} {y:.17g}\n" for x, y, _ in plan.poses[1:])  # exact: the same drive
    poses = [(float(x), float(y), float(t)) for x, y, t in plan.poses]
    drive = drive_in_sim(ctx.config, world, [lambda start: [start, *poses[1:]]], seed=ctx.seed, limit_s=300.0)
    trace = drive.runs.trace
    true = np.array([p[2][:2] for p in trace if p[2]])
    odo = np.array([p[1][:2] for p in trace])
    fig, ax = new_figure(size=(7, 7))
    cells = grid.cells.astype(float)
    mpc = grid.meters_per_cell
    extent = (grid.origin_x, grid.origin_x + grid.width * mpc, grid.origin_y, grid.origin_y + grid.height * mpc)
    ax.imshow(np.where(cells > 0, 0.0, np.where(cells < 0, 1.0, 0.6)), cmap="gray", vmin=0, vmax=1,
              origin="lower", extent=extent, interpolation="nearest")
    ax.plot(plan.poses[:, 0], plan.poses[:, 1], "o--", color="tab:red", ms=4, lw=1.5, label="A* path (planned)")
    ax.plot(true[:, 0], true[:, 1], color="tab:green", lw=1.2, label="driven (true pose)")
    ax.plot(odo[:, 0], odo[:, 1], ":", color="tab:blue", lw=1.2, label="driven (odometry)")
    ax.plot(*world.start[:2], "s", color="lime", ms=8, label="start")
    ax.plot(*GOAL, "*", color="orange", ms=12, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=8, loc="lower right")
    run = drive.runs.runs[-1]
    end = run.end.get("true_pose", poses[-1])
    miss = float(np.hypot(end[0] - GOAL[0], end[1] - GOAL[1]))
    ax.set_title(f"A* in the {MAZE} world: {len(poses)} poses, cost {plan.cost:.2f} m; "
                 f"drive ended {miss * 100:.1f} cm from the goal, {drive.sim.sim.collisions} collisions", fontsize=9)
    command = (f"botlab plan --map {ctx.rel(map_file)} --start 0,0 --goal {GOAL[0]:g},{GOAL[1]:g}; "
               f"botlab drive-waypoints {ctx.rel(path_file)} --world {MAZE} --seed {ctx.seed}")
    return [Figure("A* planned path against the driven path", save(fig, ctx, "astar_driven.png"),
                   "Planned on the maze's known map (8-connected A* with the obstacle cost, simplified), then "
                   "followed by the motion controller on odometry in the simulator.", command)]


def astar_timing(ctx: Context) -> list[Item]:
    """The six lab tests: correctness and planning-time statistics (the lab's harness output)."""
    repeats = 3 if ctx.quick else 50
    folder = DATA / "astar"
    if folder.is_dir():
        tests, radius, source = load_folder(folder), 0.1, "../shared/data/botlab/astar"
        command = f"botlab astar-test --data {source} --robot-radius 0.1 --repeats {repeats}"
    else:
        tests, radius, source = builtin_suite(), ctx.config.planner.robot_radius, "the built-in suite"
        command = f"botlab astar-test --repeats {repeats}"
    planner = planner_for(ctx.config, radius)
    warm_up()
    results = [run_grid_test(t, planner, repeats) for t in tests]
    rows = []
    for r in results:
        for kind, samples in (("success", r.success_us), ("fail", r.fail_us)):
            s = timing_stats(samples)
            if s is None:
                continue
            rows.append([r.name, "pass" if r.passed else "FAIL", kind, s["n"], f"{s['min']:.1f}", f"{s['mean']:.1f}",
                         f"{s['median']:.1f}", f"{s['max']:.1f}", f"{s['std']:.1f}"])
    fig, ax = new_figure(size=(9, 4.5))
    order = [n for n in LAB_TESTS if any(r.name == n for r in results)]
    data, labels = [], []
    for n in order:
        r = next(r for r in results if r.name == n)
        for kind, samples in (("found", r.success_us), ("none", r.fail_us)):
            if samples:
                data.append(samples)
                labels.append(f"{n}\n({kind})")
    ax.boxplot(data, tick_labels=labels, showfliers=True)
    ax.set_yscale("log")
    ax.set_ylabel("planning time per attempt (us)")
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(f"A* timing of the lab's six tests on {source} (robot radius {radius:g} m, {repeats} repeats)",
                 fontsize=9)
    passed = sum(r.passed for r in results)
    return [
        Figure("A* planning time per test", save(fig, ctx, "astar_timing.png"),
               "Each case planned repeatedly, the distance grid built once per map outside the timed call.", command),
        Table(f"A* timing statistics of the six tests ({passed}/{len(results)} passed)",
              ["test", "verdict", "attempts", "n", "min (us)", "mean (us)", "median (us)", "max (us)", "std (us)"],
              rows, f"The lab's harness rules on {source}; timings of successful and failed planning attempts.",
              command),
    ]


STEPS = (("A* plan and drive", astar_drive), ("A* tests", astar_timing))
