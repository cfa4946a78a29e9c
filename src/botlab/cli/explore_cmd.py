"""``botlab explore``: the main job, the simulated MBot exploring a world and returning home."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from botlab.cli.common import add_gui_options, add_json, config_from_args, emit, hold_gui, parse_pose, start_gui
from botlab.cli.foxglove_cmd import add_foxglove_options, start_foxglove
from botlab.progress import progress
from botlab.errors import BotlabError
from botlab.fileio import check_outputs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "explore", help="explore a world in simulation and return home (the main job)",
        description="Run simulator, SLAM, motion controller and frontier exploration together in "
                    "simulated time; write the map (.map and PNG), the run's LCM log and a JSON "
                    "summary into --out. Exit status 0 when exploration completed with no "
                    "collision and the robot stopped at home, 1 otherwise.")
    p.add_argument("--world", default="maze",
                   help="a built-in world (maze, obstacle_arena, hexagon, square), maze:SEED[:WxH], "
                        "or a map file (default: maze)")
    p.add_argument("--start", metavar="X,Y[,THETA]",
                   help="start pose (default: the built-in world's start; (0, 0, 0) for a file)")
    p.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    p.add_argument("--time-limit", type=float, default=600.0, metavar="S",
                   help="simulated seconds before giving up (default 600, the competition's limit)")
    p.add_argument("--out", metavar="DIR", default="explore_out", help="output folder (default explore_out)")
    p.add_argument("--no-log", action="store_true", help="do not record the run's LCM log")
    p.add_argument("--gui", action="store_true",
                   help="watch (and steer) the run in the browser, paced to real time; the address is printed, "
                        "and the final map stays served after the mission until Ctrl-C")
    add_gui_options(p)
    add_foxglove_options(p)
    add_json(p)
    p.set_defaults(func=run)


def _text(r: dict) -> str:
    return (f"{r['world']}: {r['status']} in {r['sim_seconds']:.0f} simulated s ({r['wall_seconds']:.1f} s wall); "
            f"driven {r['distance_driven_true_m']:.1f} m, {r['collisions']} collisions, home error "
            f"{r['home_error_true_m'] * 100:.1f} cm by the true pose, coverage {r['coverage']:.3f} (cells at "
            f"log-odds <= {r['explored_log_odds']}), map accuracy {r['map_accuracy']:.3f}"
            + (f" ({r['reason_by_slam']})" if r["status"] != "completed" and r["reason_by_slam"] else "")
            + (f"\nwrote {r['files']['summary']}" if r.get("files") else ""))


def run(args: argparse.Namespace) -> int:
    from botlab.missions.explore import (Mission, build_mission, install_mission_faults, kernel_warm_ups,
                                         mission_succeeded, run_mission)
    from botlab.runtime.kernel_cache import precompile
    from botlab.sim.worlds import load_world

    if not args.time_limit > 0:
        raise BotlabError(f"--time-limit must be positive, got {args.time_limit}")
    config = config_from_args(args)
    out = Path(args.out)
    check_outputs({"--out": out}, folders=("--out",))
    check_outputs([("--out", out / name) for name in ("map.map", "map.png", "run.log", "summary.json")],
                  (args.world if Path(args.world).suffix else None,))
    world = load_world(args.world)
    if args.start:
        world = world.with_start(*parse_pose(args.start, "--start"))
    elif Path(args.world).suffix:
        world = world.with_start(0.0, 0.0, 0.0)
    # with no kernel cache yet (a first run), the mission's kernels compile in parallel processes
    precompile(kernel_warm_ups(config, world, args.seed))
    if not world.disc_is_free(world.start[0], world.start[1], config.robot.radius):
        raise BotlabError(f"start ({world.start[0]:g}, {world.start[1]:g}) is not free for a robot of "
                          f"radius {config.robot.radius:g} m in world {world.name}")
    mission = build_mission(config, world, args.seed, out, record=not args.no_log)
    install_mission_faults(mission, args.seed)  # the [faults] keys (none by default)
    stepper: Callable[["Mission", float], None] | None = None
    gui = foxglove = None
    if args.gui or args.host or args.port is not None or args.speed_up != 1.0:
        gui = start_gui(config, mission.runner, args)
    if args.foxglove:
        foxglove = start_foxglove(mission.runner, args.foxglove_port)
    if gui is not None or args.foxglove:
        from botlab.runtime.pacing import PacedRunner

        paced = PacedRunner(mission.runner, speed=args.speed_up)

        def paced_step(m: "Mission", seconds: float) -> None:
            paced.run(seconds)

        stepper = paced_step
    bar = progress(total=args.time_limit, desc=f"explore {world.name}", unit="sim s")
    last = [0.0]

    def on_progress(sim_s: float) -> None:
        bar.update(sim_s - last[0])
        last[0] = sim_s

    try:
        try:
            summary = run_mission(mission, args.time_limit, on_progress, stepper)
        finally:
            bar.close()
        emit(args, summary, _text)
        ok = mission_succeeded(summary, config.exploration.home_tolerance)
        if gui is not None:
            hold_gui(gui, "mission completed" if ok else f"mission {summary['status']}",
                     _text({**summary, "files": None}))
    finally:
        if gui is not None:
            gui.stop()
        if foxglove is not None:
            foxglove.stop()
    return 0 if ok else 1
