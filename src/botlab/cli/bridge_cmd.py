"""``botlab import carmen|rosbag``, ``botlab export mcap`` and ``botlab compare map|trajectory``:
other tools' files in and out, and the metrics SLAM benchmarks report."""

from __future__ import annotations

import argparse
from pathlib import Path

from botlab.cli.common import add_json, emit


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
    if r.get("skipped"):
        lines.append("  skipped: " + ", ".join(f"{k} x{v}" for k, v in r["skipped"].items()))
    return "\n".join(lines)


def import_carmen(args: argparse.Namespace) -> int:
    from botlab.bridges.carmen import import_carmen as run

    result = run(args.file, args.out or _default_out(args.file), args.true_pose)
    emit(args, result, _import_text)
    return 0


def import_rosbag(args: argparse.Namespace) -> int:
    from botlab.bridges.rosbag import import_rosbag as run

    result = run(args.path, args.out or _default_out(args.path), args.scan_topic, args.odom_topic,
                 args.base_frame, args.map_frame, args.odom_frame)
    emit(args, result, _import_text)
    return 0
