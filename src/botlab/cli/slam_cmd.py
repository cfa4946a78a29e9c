"""``botlab slam LOG --mode MODE``: run SLAM on a log as fast as possible
(:func:`botlab.missions.slam_log.slam_on_log`)."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from botlab.cli.common import add_json, config_from_args, emit, parse_remap
from botlab.errors import BotlabError
from botlab.fileio import check_outputs
from botlab.maps.files import load_grid
from botlab.messages import channels
from botlab.runtime.lcmlog import LogReader
from botlab.missions.slam_log import MAP_LOG_SHARE, slam_on_log
from botlab.slam.slam import MAPPING_ONLY, MODES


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
    p.add_argument("--all-maps", action="store_true",
                   help=f"record every SLAM_MAP (default: maps up to {MAP_LOG_SHARE:g}x the input log's size)")
    p.add_argument("--remap", action="append", default=[], metavar="OLD=NEW",
                   help="rename a log channel, e.g. ODO=ODOMETRY (repeatable)")
    p.add_argument("--no-aliases", action="store_true",
                   help="do not read the lab's older names (RPLIDAR_LASER as LIDAR; a log's own SLAM_POSE "
                        "as the reference TRUE_POSE when it has none)")
    p.add_argument("--png", metavar="FILE", help="also draw the final map with the SLAM path and the "
                                                 "reference to this PNG")
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    if args.particles is not None and args.particles < 1:
        raise BotlabError(f"--particles must be positive, got {args.particles}")
    if args.map and (args.mode or config.slam.mode) != "localization-only":
        raise BotlabError("--map is for --mode localization-only")
    path = Path(args.log)
    mode = args.mode or config.slam.mode
    remap = parse_remap(args.remap)
    aliases = {} if args.no_aliases else legacy_aliases({ev.channel for ev in LogReader(path)}, remap)
    # outputs go into the current folder (never beside the log, which may be read-only data)
    out_map = Path(args.out_map or f"{path.stem}_slam.map")
    out_log = Path(args.out_log or f"{path.stem}_slam.log")
    check_outputs({"--out-map": out_map, "--out-log": out_log, "--png": args.png}, (path, args.map))
    if os.path.abspath(out_map) == os.path.abspath(out_log):
        raise BotlabError(f"--out-map and --out-log are the same file {out_map}")
    result = slam_on_log(config, path, mode=mode, grid=load_grid(args.map) if args.map else None,
                         num_particles=args.particles,
                         global_localization=args.global_localization or None,
                         out_map=out_map, out_log=out_log,
                         remap={**aliases, **remap}, log_particles=args.log_particles,
                         all_maps=args.all_maps, out_trajectory=Path(args.out_trajectory) if args.out_trajectory else None)
    result["aliases"] = aliases
    result["reference"] = (f"{channels.SLAM_POSE} of the log (its own SLAM), read as {channels.TRUE_POSE}"
                           if aliases.get(channels.SLAM_POSE) == channels.TRUE_POSE else channels.TRUE_POSE)
    if mode == MAPPING_ONLY and config.slam.mapping_pose_channel == channels.TRUE_POSE:
        # mapping-only publishes the poses it maps with: its SLAM_POSE is the reference itself
        for key in ("slam_rms_position_m", "slam_rms_heading_deg", "slam_max_position_m", "compared_poses"):
            result.pop(key, None)
        result["slam_error"] = (f"not measured: mapping-only mode maps with the reference's poses "
                                f"({result['reference']}), so its SLAM_POSE is the reference itself")
    if args.png:
        from botlab.maps.picture import map_picture
        from botlab.report.plots import read_log

        poses, _ = read_log(result["out_log"], {})
        names = {channels.TRUE_POSE: ("reference: " + result["reference"] if aliases else channels.TRUE_POSE),
                 channels.SLAM_POSE: channels.SLAM_POSE}
        drawn = (channels.TRUE_POSE,) if mode == MAPPING_ONLY else (channels.TRUE_POSE, channels.SLAM_POSE)
        paths = {names[c]: poses[c][:, 1:3] for c in drawn if len(poses[c])}
        start = next((tuple(p[0]) for p in paths.values()), None)
        result["png"] = str(map_picture(load_grid(result["map"]), args.png,
                                        f"{Path(result['map']).name}: {mode} SLAM on {path.name}",
                                        paths=paths, start=start))
    emit(args, result, _text)
    return 1 if result["log_problem"] else 0  # a damaged log: the job ran on part of it


def legacy_aliases(names_in_log: set[str], remap: dict[str, str]) -> dict[str, str]:
    """Renames that make a log of the lab's real robot readable as it is: its older channel
    names (:data:`channels.LEGACY_NAMES`) where botlab's are missing, and its own SLAM_POSE (the
    lab's SLAM on the robot) as the reference TRUE_POSE where it has none. Channels the user
    renamed with ``--remap`` are left alone."""
    names = {remap.get(c, c) for c in names_in_log}
    out = {old: new for old, new in channels.LEGACY_NAMES.items()
           if old in names_in_log and old not in remap and new not in names}
    if channels.SLAM_POSE in names_in_log and channels.SLAM_POSE not in remap and channels.TRUE_POSE not in names:
        out[channels.SLAM_POSE] = channels.TRUE_POSE
    return out



def _text(r: dict) -> str:
    lines = [f"{r['log']}: {r['mode']}, {r['scans']} scans in {r['wall_s']:.2f} s "
             f"({r['speed_x_realtime']:.1f}x real time; CPU {r['cpu_s']:.2f} s, "
             f"{r['speed_x_realtime_cpu']:.1f}x), {r['particles']} particles",
             f"  map {r['map']} ({r['occupied_cells']} occupied cells), outputs {r['out_log']}"
             + (f", picture {r['png']}" if r.get("png") else "")]
    if r.get("aliases"):
        lines.append("  read " + ", ".join(f"{old} as {new}" for old, new in r["aliases"].items())
                     + " (the lab's names; --no-aliases to read the log as it is)")
    if "slam_rms_position_m" in r and r["slam_rms_position_m"] is not None:
        lines.append(f"  SLAM_POSE vs {r.get('reference', 'TRUE_POSE')}: RMS {r['slam_rms_position_m']:.4f} m, "
                     f"{r['slam_rms_heading_deg']:.2f} deg ({r['compared_poses']} poses)")
    if r.get("slam_error"):
        lines.append(f"  SLAM_POSE error {r['slam_error']}")
    if r.get("odometry_rms_position_m") is not None:
        lines.append(f"  ODOMETRY  vs {r.get('reference', 'TRUE_POSE')}: RMS {r['odometry_rms_position_m']:.4f} m, "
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
