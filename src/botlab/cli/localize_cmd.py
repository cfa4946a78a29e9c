"""``botlab localize``: global localization of a robot that does not know where it is."""

from __future__ import annotations

import argparse

from botlab.cli.common import add_json, config_from_args, emit
from botlab.errors import BotlabError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "localize", help="global localization in a known map, in simulation",
        description="Put the simulated robot at a seeded random pose in a known world without "
                    "telling it where; spread particles over the free space, turn in place, wander "
                    "on the lidar until SLAM says the estimate can be trusted. Exit status 0 when "
                    "it converged within the time limit to within 0.05 m and 5 degrees.")
    p.add_argument("--world", default="maze", help="built-in world, maze:SEED[:WxH] or a map file")
    p.add_argument("--global", dest="global_", action="store_true",
                   help="the robot does not know its start (the default; kept for the lab's spelling)")
    p.add_argument("--seed", type=int, default=0, help="seed of the start pose and the simulator")
    p.add_argument("--time-limit", type=float, default=60.0, metavar="S", help="simulated seconds (default 60)")
    p.add_argument("--particles", type=int, default=None, help="particles spread over the map (default slam.global_particles)")
    add_json(p)
    p.set_defaults(func=run)


def _text(r: dict) -> str:
    if not r["converged"]:
        return f"{r['world']} seed {r['seed']}: did not converge in {r['sim_seconds']:.0f} simulated s"
    return (f"{r['world']} seed {r['seed']}: converged after {r['time_to_converge_s']:.1f} simulated s "
            f"({r['wall_seconds']:.1f} s wall); final error {r['final_error_m'] * 100:.1f} cm, "
            f"{r['final_heading_error_deg']:.1f} deg")


def run(args: argparse.Namespace) -> int:
    from botlab.missions.localize import run_localization
    from botlab.sim.worlds import load_world

    if not args.time_limit > 0:
        raise BotlabError(f"--time-limit must be positive, got {args.time_limit}")
    config = config_from_args(args)
    if args.particles is not None:
        if args.particles <= 0:
            raise BotlabError(f"--particles must be positive, got {args.particles}")
        config = config.replace(slam={"global_particles": args.particles})
    result = run_localization(config, load_world(args.world), args.seed, args.time_limit)
    emit(args, result, _text)
    return 0 if result["success"] else 1
