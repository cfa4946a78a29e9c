"""``botlab sim``: run the simulated MBot, drive it, and record the lab's log channels.

Drives: ``none`` (stand still), ``square`` (the lab's drive_square: ``--laps`` squares of
``--side`` m, turning left), ``tour`` (the world's built-in tour), ``path:FILE`` (waypoints
``x y`` per line, world frame), ``teleop`` (real time over LCM: something else, such as the GUI,
sends ``MBOT_MOTOR_COMMAND``). Square, tour and path drives go through the motion controller
(``botlab.control.motion_controller_node``) on ``CONTROLLER_PATH``, after the robot has stood
still for its gyro bias. The log holds the channels the lab's logs carried
(``channels.LAB_LOG_CHANNELS``), or every channel with ``--all-channels``.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import time

from botlab.cli.common import add_gui_options, add_json, config_from_args, emit, hold_gui, start_gui
from botlab.cli.foxglove_cmd import add_foxglove_options, start_foxglove
from botlab.progress import progress
from botlab.errors import BotlabError
from botlab.missions.drive import path_length, read_waypoints, waypoint_path
from botlab.messages import channels
from botlab.geometry import compose, wrap_angle
from botlab.runtime.bus import UDPM

Pose = tuple[float, float, float]
DRIVES = ("none", "square", "tour", "path:FILE", "teleop")


def _drive_spec(text: str) -> str:
    if text in ("none", "square", "tour", "teleop") or (text.startswith("path:") and len(text) > 5):
        return text
    raise argparse.ArgumentTypeError(f"{text!r}: expected one of {', '.join(DRIVES)}")


def _pose(text: str) -> Pose:
    try:
        x, y, theta = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected X,Y,THETA (m, m, rad)") from None
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise argparse.ArgumentTypeError(f"{text!r}: values must be finite")
    return x, y, theta


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sim", help="run the simulated MBot and record a log like the lab's",
        description="Run the simulated MBot in a world, drive it, and record a log with the channels "
                    "the lab's logs carried (LIDAR, MBOT_ENCODERS, MBOT_IMU, MBOT_MOTOR_COMMAND, "
                    "MBOT_TIMESYNC, ODOMETRY, TRUE_POSE, CONTROLLER_PATH). Simulated time, as fast as "
                    "the CPU allows, unless --realtime or --drive teleop. Exit 1 if a drive did not "
                    "finish within --duration.")
    p.add_argument("--world", default=None,
                   help="maze, obstacle_arena, hexagon, square, maze:SEED[:WxH], or a map file "
                        "(.map .png .pgm .yaml); default sim.world")
    p.add_argument("--drive", type=_drive_spec, default="none", metavar="|".join(DRIVES),
                   help="how the robot is driven (default none)")
    p.add_argument("--duration", type=float, default=None,
                   help="seconds to run (default: until the drive is done; 30 s for none and teleop)")
    p.add_argument("--log", metavar="OUT.log", help="record the log here")
    p.add_argument("--all-channels", action="store_true", help="record every channel, not the lab's set")
    p.add_argument("--seed", type=int, default=None, help="simulator seed (default sim.seed)")
    p.add_argument("--start", type=_pose, default=None, metavar="X,Y,THETA",
                   help="start pose in the world (default the world's start)")
    p.add_argument("--laps", type=int, default=1, help="laps of the square or the tour (default 1)")
    p.add_argument("--side", type=float, default=1.0, help="side of the square, m (default 1)")
    p.add_argument("--speed", type=float, default=None,
                   help="top forward speed of the drive, m/s (default motion_controller.max_forward_speed)")
    p.add_argument("--realtime", action="store_true",
                   help="run on the wall clock over LCM (--url) so that a GUI can watch or drive")
    p.add_argument("--url", default=UDPM, help=f"LCM URL with --realtime (default {UDPM})")
    p.add_argument("--gui", action="store_true",
                   help="watch and drive it in the browser (adds SLAM and the motion controller; paced to real "
                        "time); the address is printed, and the final state stays served until Ctrl-C")
    add_gui_options(p)
    add_foxglove_options(p)
    add_json(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from botlab.control.motion_controller_node import MotionControllerNode
    from botlab.control.path_run_node import PathRunNode
    from botlab.control.umbmark import square_path
    from botlab.runtime.lockstep import LockstepRunner
    from botlab.runtime.realtime import RealtimeRunner
    from botlab.runtime.recorder import LogRecorder
    from botlab.sim.sim_node import SimNode
    from botlab.sim.worlds import load_world

    config = config_from_args(args)
    if args.duration is not None and not args.duration > 0:
        raise BotlabError(f"--duration {args.duration}: must be positive")
    if args.laps < 1:
        raise BotlabError(f"--laps {args.laps}: must be at least 1")
    if not args.side > 0:
        raise BotlabError(f"--side {args.side}: must be positive")
    if args.speed is not None:
        if not args.speed > 0:
            raise BotlabError(f"--speed {args.speed}: must be positive")
        config = config.replace(motion_controller={"max_forward_speed": args.speed})
    world = load_world(args.world or config.sim.world)
    if args.start is not None:
        world = world.with_start(*args.start)
    seed = config.sim.seed if args.seed is None else args.seed
    sim = SimNode(config, world, seed)

    drive = args.drive
    make_path = None
    if drive == "square":
        make_path = lambda start: square_path(start, args.side, clockwise=False, laps=args.laps)  # noqa: E731
    elif drive == "tour":
        if not world.tour:
            raise BotlabError(f"world {world.name} has no tour: use --drive path:FILE")
        make_path = waypoint_path(world.start, list(world.tour), args.laps)
    elif drive.startswith("path:"):
        make_path = waypoint_path(world.start, read_waypoints(drive[5:]), 1)

    mc = config.motion_controller
    if make_path is not None:
        path = make_path((0.0, 0.0, 0.0))
        expected = (path_length(path) / mc.max_forward_speed * 1.5
                    + len(path) * math.pi / mc.max_turn_speed + 5.0)
    else:
        expected = args.duration or 30.0
    limit = args.duration or (expected * 3 + 30 if make_path is not None else 30.0)
    runner_node = PathRunNode(config, [make_path], run_timeout_s=limit) if make_path is not None else None
    nodes = [sim] + ([MotionControllerNode(config), runner_node] if runner_node else [])
    recorded = channels.ALL if args.all_channels else channels.LAB_LOG_CHANNELS
    recorder = LogRecorder(args.log, () if args.all_channels else recorded) if args.log else None
    if recorder:
        nodes.append(recorder)
    done = (lambda: runner_node.done) if runner_node else (lambda: False)  # noqa: E731
    gui = None

    realtime = args.realtime or drive == "teleop"
    t_wall = time.perf_counter()
    with progress(total=round(min(expected, limit), 1), desc=f"sim {world.name}", unit="s") as bar:
        if realtime:
            live = RealtimeRunner(nodes, url=args.url)
            start = time.monotonic()

            def stop() -> bool:
                bar.update(round(min(time.monotonic() - start, expected) - bar.n, 1))
                return done()

            live.run(limit, stop=stop)
            published = live.bus.published
        elif args.gui or args.host or args.port is not None or args.speed_up != 1.0 or args.foxglove:
            from botlab.runtime.pacing import PacedRunner
            from botlab.slam.slam_node import SlamNode

            if runner_node is None:
                nodes.append(MotionControllerNode(config))
            runner = LockstepRunner([*nodes, SlamNode(config, mode="full")])
            with contextlib.ExitStack() as viewers:
                if args.gui or args.host or args.port is not None or args.speed_up != 1.0:
                    gui = start_gui(config, runner, args)     # kept serving after the run: see below
                if args.foxglove:
                    viewers.enter_context(start_foxglove(runner, args.foxglove_port))
                PacedRunner(runner, speed=args.speed_up).run(args.duration, stop=done)
            runner.stop()
            published = runner.bus.published
        else:
            runner = LockstepRunner(nodes)
            t0 = runner.utime
            while not done() and runner.utime - t0 < limit * 1e6:
                runner.run_until(min(runner.utime + 500_000, t0 + round(limit * 1e6)), stop=done)
                bar.update(round(min((runner.utime - t0) * 1e-6, expected) - bar.n, 1))
            runner.stop()
            published = runner.bus.published
    wall = time.perf_counter() - t_wall

    reading = sim.reading
    assert reading is not None  # the simulator's node reads its sensors when the run starts
    sim_s = (reading.utime - sim.start_utime) * 1e-6
    odo_world = compose(world.start, sim.firmware.pose)
    result = {
        "world": world.name, "drive": drive, "seed": seed, "log": args.log,
        "sim_seconds": sim_s, "wall_seconds": wall, "realtime_factor": sim_s / wall if wall > 0 else None,
        "messages": {ch: int(published.get(ch, 0)) for ch in recorded},
        "lidar_scans": sim.scans, "collisions": reading.collisions,
        "true_pose": list(reading.pose), "odometry": list(sim.firmware.pose),
        "odometry_error": math.dist(odo_world[:2], reading.pose[:2]),
        "odometry_heading_error": abs(wrap_angle(odo_world[2] - reading.pose[2])),
    }
    ok = True
    if runner_node is not None:
        last = runner_node.runs[-1] if runner_node.runs else None
        finished = last is not None and bool(last.end) and not last.timed_out
        result["drive_done"] = finished
        result["path_poses"] = len(runner_node.runs[-1].path) if runner_node.runs else 0
        ok = finished
    text = lambda r: (  # noqa: E731
        f"sim {r['world']} ({r['drive']}, seed {r['seed']}): {r['sim_seconds']:.1f} s simulated in "
        f"{r['wall_seconds']:.1f} s ({r['realtime_factor']:.0f}x real time), {r['lidar_scans']} scans, "
        f"{r['collisions']} collisions; odometry {r['odometry_error'] * 100:.1f} cm off the true pose"
        + (f"; log {r['log']}" if r["log"] else "")
        + ("" if r.get("drive_done", True) else "; the drive did NOT finish"))
    emit(args, result, text)
    if gui is not None:
        try:
            state = ("simulation ended" if runner_node is None else
                     "mission completed" if ok else "mission did not finish")
            hold_gui(gui, state, text(result))
        finally:
            gui.stop()
    return 0 if ok else 1
