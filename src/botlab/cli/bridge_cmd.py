"""``botlab import carmen|rosbag``, ``botlab export mcap`` and ``botlab compare map|trajectory``:
other tools' files in and out, and the metrics SLAM benchmarks report."""

from __future__ import annotations

import argparse
from pathlib import Path

from botlab.cli.common import add_json, emit
from botlab.fileio import check_outputs
from botlab.progress import progress


def register(sub: argparse._SubParsersAction) -> None:
    imp = sub.add_parser("import", help="turn CARMEN logs and ROS bags into LCM logs")
    isub = imp.add_subparsers(dest="import_command", metavar="FORMAT", required=True)
    c = isub.add_parser(
        "carmen", help="a CARMEN log (.clf/.log, gzip accepted) -> LCM log",
        description="Read FLASER / ROBOTLASER1 (else RAWLASER1 / LASER1), ODOM, TRUEPOS and PARAM "
                    "lines into an LCM log: LIDAR (clockwise angles), ODOMETRY, and TRUE_POSE when "
                    "the file carries TRUEPOS lines or corrected laser poses.")
    c.add_argument("file", metavar="FILE")
    c.add_argument("--out", metavar="LOG", help="the LCM log to write (default: FILE's name with .lcm.log)")
    c.add_argument("--true-pose", choices=("auto", "truepos", "laser", "none"), default="auto",
                   help="where TRUE_POSE comes from: auto (TRUEPOS lines, else corrected laser "
                        "poses, else none), truepos, laser (the laser lines' pose even if it is "
                        "raw odometry), none")
    add_json(c)
    c.set_defaults(func=import_carmen)
    r = isub.add_parser(
        "rosbag", help="a ROS 1 .bag or ROS 2 bag (folder, .mcap, .db3) -> LCM log",
        description="Read sensor_msgs/LaserScan (LIDAR), nav_msgs/Odometry (ODOMETRY; tf odom->base "
                    "without one) and tf (the laser's mount; map->base on TRUE_POSE) into an LCM log.")
    r.add_argument("path", metavar="PATH")
    r.add_argument("--out", metavar="LOG", help="the LCM log to write (default: PATH's name with .lcm.log)")
    r.add_argument("--scan-topic", metavar="T", help="the LaserScan topic (default: the only one)")
    r.add_argument("--odom-topic", metavar="T", help="the Odometry topic (default: the only one)")
    r.add_argument("--base-frame", metavar="F", help="the robot's frame (default: the odometry's "
                   "child frame, else base_link or base_footprint)")
    r.add_argument("--map-frame", metavar="F", default="map", help="the frame of TRUE_POSE (default map)")
    r.add_argument("--odom-frame", metavar="F", default="odom", help="the frame of tf odometry (default odom)")
    add_json(r)
    r.set_defaults(func=import_rosbag)


    exp = sub.add_parser("export", help="write LCM logs in other tools' formats")
    esub = exp.add_subparsers(dest="export_command", metavar="FORMAT", required=True)
    x = esub.add_parser(
        "mcap", help="LCM logs of a run -> MCAP with Foxglove schemas (opens in Foxglove / Lichtblick)",
        description="Scans (LaserScan), poses (PoseInFrame), maps (Grid), particles (PosesInFrame "
                    "and a PointCloud of weights) and paths (PosesInFrame), with map -> base_link "
                    "on /tf. Needs foxglove-sdk (pip install 'botlab[viewers]').")
    x.add_argument("logs", metavar="LOG", nargs="+",
                   help="one or more logs of a run, merged in time (a channel in several is taken "
                        "from the first that has it), e.g. the input log and botlab slam's output log")
    x.add_argument("--out", metavar="FILE.mcap", required=True)
    x.add_argument("--map", metavar="MAP", help="also a static map on /map (.map, .yaml, .png, .pgm)")
    x.add_argument("--frame-source", metavar="CHANNEL",
                   help="the pose channel that places base_link (default SLAM_POSE, else TRUE_POSE, else ODOMETRY)")
    add_json(x)
    x.set_defaults(func=export_mcap)
    cs = esub.add_parser(
        "carmen-sim", help="a CARMEN dataset (FLASER + ODOM) from a drive of the simulated MBot",
        description="Drive a world's tour with the simulated MBot and write what a classic 2D SLAM "
                    "dataset holds: a SICK-like 181-beam front laser at 5 Hz with the corrected "
                    "(here: true) laser pose on FLASER lines, and the firmware's odometry on ODOM lines.")
    cs.add_argument("out", metavar="OUT.clf", help="the file to write (gzipped when it ends in .gz)")
    cs.add_argument("--world", default="office", metavar="WORLD",
                    help="office (default), or a built-in world with a tour (maze, square, ...)")
    cs.add_argument("--laps", type=int, default=2, help="times round the tour (default 2)")
    cs.add_argument("--seed", type=int, default=0, help="the simulator's seed (default 0)")
    add_json(cs)
    cs.set_defaults(func=export_carmen_sim)
    cmp_ = sub.add_parser("compare", help="map and trajectory quality against a reference")
    csub = cmp_.add_subparsers(dest="compare_command", metavar="WHAT", required=True)
    m = csub.add_parser(
        "map", help="agreement of map A with reference map B",
        description="Lay the two grids on one frame by their origins; report the agreement of the "
                    "cells both know (a wall within --tolerance cells counts), occupied precision, "
                    "recall and F1, coverage of B, and the wall thickness of each.")
    m.add_argument("estimate", metavar="A", help="the map to judge (.map, .yaml, .png, .pgm)")
    m.add_argument("reference", metavar="B", help="the reference map")
    m.add_argument("--tolerance", type=int, default=1, metavar="CELLS", help="wall tolerance in cells (default 1)")
    add_json(m)
    m.set_defaults(func=compare_map)
    t = csub.add_parser(
        "trajectory", help="ATE and RPE of an estimated trajectory against a reference",
        description="Absolute trajectory error after rigid 2-D alignment (Umeyama) and relative "
                    "pose error over fixed travelled distances, of the poses on --estimate "
                    "against those on --reference (interpolated at the estimate's times).")
    t.add_argument("log", metavar="LOG")
    t.add_argument("--reference", default="TRUE_POSE", metavar="CHANNEL", help="reference poses (default TRUE_POSE)")
    t.add_argument("--estimate", default="SLAM_POSE", metavar="CHANNEL", help="estimated poses (default SLAM_POSE)")
    t.add_argument("--reference-log", metavar="LOG2", help="take the reference from this log instead")
    t.add_argument("--deltas", default="0.5,1,2", metavar="M,M,...", help="RPE distances in metres (default 0.5,1,2)")
    t.add_argument("--max-gap", type=float, default=0.5, metavar="S",
                   help="leave out estimates in a reference gap longer than this (default 0.5 s)")
    add_json(t)
    t.set_defaults(func=compare_trajectory)


def _default_out(path: str) -> Path:
    p = Path(path.rstrip("/"))
    name = p.name[:-3] if p.name.endswith(".gz") else p.name
    stem = name.rsplit(".", 1)[0] if "." in name else name
    return p.with_name(f"{stem}.lcm.log")


def _import_text(r: dict) -> str:
    lines = [f"wrote {r['out']}: {r['scans']} scans ({r['rays_per_scan'][0]}-{r['rays_per_scan'][1]} rays), "
             f"{r['odometry']} odometry poses ({r['odometry_source']}), {r['true_pose']} true poses "
             f"({r['true_pose_source']}) over {r['duration_s']:.1f} s"]
    mount = r.get("laser_mount")
    if mount and any(abs(v) > 1e-9 for v in mount):
        lines.append(f"  laser mount offset x {mount[0]:.3f} m, y {mount[1]:.3f} m, theta {mount[2]:.3f} rad "
                     f"({r.get('laser_mount_source', 'tf')}): set robot.lidar_offset_x for SLAM")
    frames = {"true_pose": "mapping-only maps in this frame", "odometry": "full SLAM maps in this frame moved to slam.start_*"}
    for ch, use in frames.items():
        if f"{ch}_extent" in r:
            x0, y0, x1, y1 = r[f"{ch}_extent"]
            lines.append(f"  {ch.upper()} spans x [{x0:g}, {x1:g}] m, y [{y0:g}, {y1:g}] m: {use} "
                         "(slam.map_origin_x/y, map_width/height must hold it and the walls seen)")
    if "true_pose_first" in r:
        x, y, th = r["true_pose_first"]
        lines.append(f"  to start full SLAM at the first reference pose: --set slam.start_x={x:g} "
                     f"--set slam.start_y={y:g} --set slam.start_theta={th:g}")
    if r.get("skipped"):
        lines.append("  skipped: " + ", ".join(f"{k} x{v}" for k, v in r["skipped"].items()))
    return "\n".join(lines)


def import_carmen(args: argparse.Namespace) -> int:
    from botlab.bridges.carmen import import_carmen as run

    out = args.out or _default_out(args.file)
    check_outputs({"--out": out}, (args.file,))
    result = run(args.file, out, args.true_pose)
    emit(args, result, _import_text)
    return 0


def import_rosbag(args: argparse.Namespace) -> int:
    from botlab.bridges.rosbag import import_rosbag as run

    out = args.out or _default_out(args.path)
    check_outputs({"--out": out}, (args.path,))
    result = run(args.path, out, args.scan_topic, args.odom_topic,
                 args.base_frame, args.map_frame, args.odom_frame)
    emit(args, result, _import_text)
    return 0


def compare_map(args: argparse.Namespace) -> int:
    from botlab.bridges.metrics import compare_maps
    from botlab.errors import BotlabError
    from botlab.maps.files import load_grid

    if args.tolerance < 0:
        raise BotlabError(f"--tolerance {args.tolerance}: must be 0 or more cells")
    result = {"estimate": args.estimate, "reference": args.reference,
              **compare_maps(load_grid(args.estimate), load_grid(args.reference), args.tolerance)}
    emit(args, result, lambda r: (
        f"{r['estimate']} against {r['reference']} (walls within {r['tolerance_cells']} cell): "
        f"agreement {r['agreement']:.3f} over {r['known_in_both']} cells known in both, "
        f"coverage {r['coverage_of_reference']:.3f}; occupied precision {r['occupied_precision']:.3f}, "
        f"recall {r['occupied_recall']:.3f}, F1 {r['occupied_f1']:.3f}; wall thickness median "
        f"{r['estimate_walls']['median_cells']:g} cells ({100 * r['estimate_walls']['one_cell_fraction']:.0f} % "
        f"one cell), reference {r['reference_walls']['median_cells']:g}"))
    return 0


def _trajectory_text(r: dict) -> str:
    a = r["ate"]
    lines = [f"{r['estimate_channel']} against {r['reference_channel']}: {r['matched']} poses over "
             f"{r['duration_s']:.1f} s, {r['travelled_m']:.2f} m travelled",
             f"  ATE  rmse {a['rmse']:.4f} m, mean {a['mean']:.4f} m, max {a['max']:.4f} m; "
             f"heading rmse {a['heading_rmse_rad']:.4f} rad"]
    for e in r["rpe"]:
        lines.append(f"  RPE over {e['delta_m']:g} m ({e['pairs']} pairs): translation rmse "
                     f"{e['trans_rmse']:.4f} m ({e['trans_percent']:.2f} %), rotation rmse "
                     f"{e['rot_rmse_rad']:.4f} rad")
    return "\n".join(lines)


def compare_trajectory(args: argparse.Namespace) -> int:
    from botlab.bridges.metrics import compare_trajectories, read_trajectory
    from botlab.errors import BotlabError

    try:
        deltas = [float(d) for d in args.deltas.split(",") if d.strip()]
    except ValueError:
        raise BotlabError(f"--deltas {args.deltas!r}: expected metres separated by commas") from None
    if not deltas or min(deltas) <= 0:
        raise BotlabError(f"--deltas {args.deltas!r}: need one or more positive distances")
    ref = read_trajectory(args.reference_log or args.log, args.reference)
    est = read_trajectory(args.log, args.estimate)
    result = {"log": args.log, "reference_log": args.reference_log or args.log,
              "reference_channel": args.reference, "estimate_channel": args.estimate,
              **compare_trajectories(ref, est, deltas, args.max_gap)}
    emit(args, result, _trajectory_text)
    return 0


def export_mcap(args: argparse.Namespace) -> int:
    import os

    from botlab.bridges.foxglove import export_mcap as run
    from botlab.runtime.lcmlog import LogError

    for log in args.logs:
        if not os.path.isfile(log):
            raise LogError(f"{log}: no such log file")
    check_outputs({"--out": args.out}, (*args.logs, args.map))
    total = sum(os.path.getsize(p) for p in args.logs)
    with progress(total=total, desc="export", unit="B", unit_scale=True) as bar:
        result = run(args.logs, args.out, args.map, args.frame_source, bar.update)
    emit(args, result, lambda r: (
        f"wrote {r['out']}: " + ", ".join(f"{k} x{v}" for k, v in r["topics"].items())
        + (f"; base_link from {r['frame_source']}" if r["frame_source"] else "")
        + (f"; skipped {', '.join(r['skipped'])}" if r["skipped"] else "")
        + (f"\nwarning: {r['warning']}" if r["warning"] else "")))
    return 0


def export_carmen_sim(args: argparse.Namespace) -> int:
    from botlab.bridges.sim_dataset import make_dataset
    from botlab.cli.common import config_from_args

    check_outputs({"OUT.clf": args.out}, (args.world if Path(args.world).suffix else None,))
    result = make_dataset(args.out, config_from_args(args), args.world, args.laps, args.seed)
    emit(args, result, lambda r: (f"wrote {r['file']}: {r['scans']} scans, {r['odometry']} odometry "
                                  f"poses, {r['duration_s']:.1f} s, {r['travelled_m']:.1f} m in {r['world']}"))
    return 0
