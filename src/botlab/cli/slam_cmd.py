"""``botlab slam LOG --mode MODE``: run SLAM on a log as fast as possible
(:func:`botlab.slam.replay.slam_on_log`)."""

from __future__ import annotations

import argparse
from pathlib import Path

from botlab.cli.common import add_json, config_from_args, emit, parse_remap
from botlab.errors import BotlabError
from botlab.maps.files import load_grid
from botlab.slam.replay import slam_on_log
from botlab.slam.slam import MODES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("slam", help="run SLAM on a log as fast as possible",
                       description="Replay LOG into the SLAM node as fast as possible; write the map "
                                   "and a log of the outputs; with TRUE_POSE in the log, report RMS "
                                   "errors of SLAM_POSE and ODOMETRY.")
    p.add_argument("log", metavar="LOG")
    p.add_argument("--mode", choices=MODES, default=None, help="SLAM mode (default: slam.mode)")
    p.add_argument("--map", metavar="FILE", help="the map for localization-only mode")
    p.add_argument("--global", dest="global_localization", action="store_true",
                   help="localization-only: start with particles over the whole free space")
    p.add_argument("--particles", type=int, metavar="N", help="number of particles")
    p.add_argument("--out-map", metavar="FILE", help="map to write (default: LOG's name + _slam.map)")
    p.add_argument("--out-log", metavar="FILE", help="log of the outputs (default: LOG's name + _slam.log)")
    p.add_argument("--out-trajectory", metavar="FILE",
                   help="graph mode: write every scan's optimized pose as 't x y theta' lines (s, m, rad)")
    p.add_argument("--log-particles", action="store_true", help="also record SLAM_PARTICLES (large)")
    p.add_argument("--remap", action="append", default=[], metavar="OLD=NEW",
                   help="rename a log channel, e.g. RPLIDAR_LASER=LIDAR (repeatable)")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    if args.particles is not None and args.particles < 1:
        raise BotlabError(f"--particles must be positive, got {args.particles}")
    if args.map and (args.mode or config.slam.mode) != "localization-only":
        raise BotlabError("--map is for --mode localization-only")
    path = Path(args.log)
    result = slam_on_log(config, path, mode=args.mode, grid=load_grid(args.map) if args.map else None,
                         num_particles=args.particles,
                         global_localization=args.global_localization or None,
                         out_map=Path(args.out_map or f"{path.stem}_slam.map"),
                         out_log=Path(args.out_log or f"{path.stem}_slam.log"),
                         remap=parse_remap(args.remap), log_particles=args.log_particles,
                         out_trajectory=Path(args.out_trajectory) if args.out_trajectory else None)
    emit(args, result, _text)
    return 0


def _text(r: dict) -> str:
    lines = [f"{r['log']}: {r['mode']}, {r['scans']} scans in {r['wall_s']:.2f} s "
             f"({r['speed_x_realtime']:.1f}x real time; CPU {r['cpu_s']:.2f} s, "
             f"{r['speed_x_realtime_cpu']:.1f}x), {r['particles']} particles",
             f"  map {r['map']} ({r['occupied_cells']} occupied cells), outputs {r['out_log']}"]
    if "slam_rms_position_m" in r and r["slam_rms_position_m"] is not None:
        lines.append(f"  SLAM_POSE vs TRUE_POSE: RMS {r['slam_rms_position_m']:.4f} m, "
                     f"{r['slam_rms_heading_deg']:.2f} deg ({r['compared_poses']} poses)")
    if r.get("odometry_rms_position_m") is not None:
        lines.append(f"  ODOMETRY  vs TRUE_POSE: RMS {r['odometry_rms_position_m']:.4f} m, "
                     f"{r['odometry_rms_heading_deg']:.2f} deg")
    if "graph" in r:
        g = r["graph"]
        lines.append(f"  graph: {g['nodes']} nodes, {g['submaps']} submaps, {g['loops_accepted']} loop closures "
                     f"({g['loop_searches']} searches, {g['loops_ambiguous']} look-alikes and "
                     f"{g['loops_rejected_by_graph']} disagreeing with the graph left out)")
        if g.get("optimized_rms_position_m") is not None:
            lines.append(f"  optimized trajectory vs TRUE_POSE: RMS {g['optimized_rms_position_m']:.4f} m, "
                         f"{g['optimized_rms_heading_deg']:.2f} deg")
    if r["dropped_scans"]:
        lines.append(f"  warning: {r['dropped_scans']} scans dropped (no poses for them)")
    if r["log_problem"]:
        lines.append(f"  warning: {r['log_problem']}")
    return "\n".join(lines)
