"""``botlab plot pose-error LOG`` and ``botlab plot map-paths LOG``: pictures of a SLAM run.

- ``pose-error``: position and heading error of SLAM_POSE and of ODOMETRY against TRUE_POSE
  over time (the odometry put in the true frame at its first pose).
- ``map-paths``: the map (``--map FILE``, else the log's last SLAM_MAP) with the true, odometry
  and SLAM paths drawn over it.

LOG is typically the output log of ``botlab slam`` (which records SLAM_POSE, SLAM_MAP,
ODOMETRY and TRUE_POSE); ``--remap`` renames a log's channels first.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from botlab.cli.common import add_json, emit, parse_remap
from botlab.errors import BotlabError
from botlab.maps.files import load_grid
from botlab.messages import channels
from botlab.report.plots import POSE_CHANNELS, plot_map_paths, plot_pose_error, read_log


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plot", help="plots of SLAM runs (PNG)")
    psub = p.add_subparsers(dest="plot_command", metavar="PLOT", required=True)
    e = psub.add_parser("pose-error", help="SLAM and odometry error against TRUE_POSE over time")
    m = psub.add_parser("map-paths", help="the map with the true, odometry and SLAM paths")
    m.add_argument("--map", metavar="FILE", help="map file (default: the log's last SLAM_MAP)")
    for q, func in ((e, pose_error), (m, map_paths)):
        q.add_argument("log", metavar="LOG")
        q.add_argument("--out", metavar="PNG", help="picture to write (default: LOG's name + _<plot>.png)")
        q.add_argument("--remap", action="append", default=[], metavar="OLD=NEW", help="rename a channel")
        add_json(q)
        q.set_defaults(func=func)


def _out(args, suffix: str) -> Path:
    return Path(args.out or f"{Path(args.log).stem}_{suffix}.png")


def pose_error(args: argparse.Namespace) -> int:
    poses, _ = read_log(args.log, parse_remap(args.remap))
    if len(poses[channels.TRUE_POSE]) < 2:
        raise BotlabError(f"{args.log}: needs {channels.TRUE_POSE} to plot errors against")
    result = {"log": args.log, **plot_pose_error(poses, _out(args, "pose_error"),
                                                 f"pose error against {channels.TRUE_POSE}: {Path(args.log).name}")}
    emit(args, result, lambda r: f"wrote {r['png']}")
    return 0


def map_paths(args: argparse.Namespace) -> int:
    poses, logged_map = read_log(args.log, parse_remap(args.remap))
    grid = load_grid(args.map) if args.map else logged_map
    if grid is None:
        raise BotlabError(f"{args.log}: no {channels.SLAM_MAP} in the log; give the map with --map FILE")
    if not any(len(poses[ch]) for ch in POSE_CHANNELS):
        raise BotlabError(f"{args.log}: no poses on {', '.join(POSE_CHANNELS)}")
    drawn = plot_map_paths(grid, poses, _out(args, "map_paths"), Path(args.log).name)
    emit(args, {"log": args.log, **drawn}, lambda r: f"wrote {r['png']}")
    return 0
