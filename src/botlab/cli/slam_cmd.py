"""``botlab slam LOG --mode MODE``: run SLAM on a log as fast as possible
(:func:`botlab.slam.replay.slam_on_log`)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from botlab.cli.common import add_json, config_from_args, emit, parse_remap
from botlab.errors import BotlabError
from botlab.fileio import check_outputs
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
    out_map = Path(args.out_map or f"{path.stem}_slam.map")
    out_log = Path(args.out_log or f"{path.stem}_slam.log")
    check_outputs({"--out-map": out_map, "--out-log": out_log}, (path, args.map))
    if os.path.abspath(out_map) == os.path.abspath(out_log):
        raise BotlabError(f"--out-map and --out-log are the same file {out_map}")
    result = slam_on_log(config, path, mode=args.mode, grid=load_grid(args.map) if args.map else None,
                         num_particles=args.particles,
                         global_localization=args.global_localization or None,
                         out_map=out_map, out_log=out_log,
                         remap=parse_remap(args.remap), log_particles=args.log_particles)
    emit(args, result, _text)
    return 1 if result["log_problem"] else 0  # a damaged log: the job ran on part of it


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
    if r["dropped_scans"]:
        lines.append(f"  warning: {r['dropped_scans']} scans dropped (no poses for them)")
    if r["log_problem"]:
        lines.append(f"  warning: {r['log_problem']}")
    return "\n".join(lines)
