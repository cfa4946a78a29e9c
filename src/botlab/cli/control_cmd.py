"""The acting tools: ``botlab calibrate``, ``step-test``, ``drive-square``, ``umbmark``,
``drive-waypoints``.

Each runs against the simulated MBot in lockstep (the default: simulated time, as fast as the
CPU allows) or against a live robot over LCM with ``--url`` (real time; the robot's own firmware
answers, and ``TRUE_POSE`` is used where something publishes it). Matplotlib
(:mod:`botlab.control.plots`) is imported only by a command that draws.
"""

from __future__ import annotations

import argparse
import ast
import itertools
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from botlab.cli.common import add_json, config_from_args, emit
from botlab.progress import progress
from botlab.config import Config
from botlab.control.calibration import CalibrationError, fit_tables, save_calibration
from botlab.control.calibration_sweep_node import CalibrationSweepNode
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.control.path_run_node import PathRunNode
from botlab.control.step_test_node import StepTestNode, step_config
from botlab.control.umbmark import return_error, square_path, umbmark
from botlab.errors import BotlabError
from botlab.geometry import wrap_angle
from botlab.missions.drive import read_waypoints
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.realtime import RealtimeRunner

Pose = tuple[float, float, float]


def _number(text: str) -> float:
    """A number, or arithmetic of numbers and ``pi`` (``pi/4``, ``-2*pi/3``)."""

    def value(node: ast.AST) -> float:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.UAdd, ast.USub)):
            v = value(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Sub, ast.Mult, ast.Div)):
            a, b = value(node.left), value(node.right)
            if isinstance(node.op, ast.Div):
                if b == 0:
                    raise ValueError
                return a / b
            return a + b if isinstance(node.op, ast.Add) else a - b if isinstance(node.op, ast.Sub) else a * b
        raise ValueError

    try:
        result = value(ast.parse(text.strip(), mode="eval").body)
    except (SyntaxError, ValueError):
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(result):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return result


def _numbers(text: str) -> list[float]:
    return [_number(p) for p in text.split(",") if p.strip()]


def _add_robot_args(p: argparse.ArgumentParser, world: str | None, default_help: str = "") -> None:
    p.add_argument("--url", default=None,
                   help="drive a live robot over LCM at this URL (e.g. udpm://239.255.76.67:7667?ttl=1) "
                        "instead of the simulated one")
    p.add_argument("--world", default=world,
                   help=f"simulated world: a built-in name, maze:SEED[:WxH], a map file, or 'open' (an empty "
                        f"10 m x 10 m room) (default {default_help or world})")
    p.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    add_json(p)


class _Robot:
    """The robot a tool drives: the simulator in lockstep, or a live robot over ``--url``."""

    def __init__(self, args: argparse.Namespace, config: Config, world=None) -> None:
        self.args, self.config = args, config
        self.sim_node = None
        if not args.url:
            from botlab.sim.sim_node import SimNode
            from botlab.sim.worlds import load_world
            if world is None:
                world = load_world(args.world)
            self.sim_node = SimNode(config, world, seed=args.seed)

    @property
    def simulated(self) -> bool:
        return self.sim_node is not None

    def run(self, nodes: list[Node], done: Callable[[], bool], expected_s: float, limit_s: float,
            desc: str) -> float:
        """Run ``nodes`` with the robot until ``done()`` or ``limit_s`` s; returns the seconds run."""
        with progress(total=round(expected_s, 1), desc=desc, unit="s") as bar:
            if self.sim_node is not None:
                runner = LockstepRunner([self.sim_node, *nodes])
                t0 = runner.utime
                while not done() and runner.utime - t0 < limit_s * 1e6:
                    runner.run_for(0.5, stop=done)
                    bar.update(round(min((runner.utime - t0) * 1e-6, expected_s) - bar.n, 1))
                runner.stop()
                return (runner.utime - t0) * 1e-6
            live = RealtimeRunner(nodes, url=self.args.url)
            start = time.monotonic()

            def stop() -> bool:
                bar.update(round(min(time.monotonic() - start, expected_s) - bar.n, 1))
                return done()

            live.run(limit_s, stop=stop)
            return time.monotonic() - start


# ---------------------------------------------------------------- calibrate

def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate", help="motor calibration: sweep duty, fit speed vs PWM per wheel and direction",
        description="Spin the robot in place through duty sweeps (up and down, each wheel, each "
                    "direction), fit |duty| = intercept + slope * |speed| above the dead band, write the "
                    "calibration file the firmware reads, and plot speed vs PWM with the fitted lines. "
                    "With --from-table, fit the lab's measured tables instead (one file: both wheels; "
                    "two: left then right). Exit 1 if a wheel never moved.")
    p.add_argument("--from-table", nargs="+", metavar="FILE", help="fit calibrationMotor*.txt tables")
    p.add_argument("--out", default="calibration.toml", help="calibration file to write (default calibration.toml)")
    p.add_argument("--plot", default=None, metavar="PNG", help="speed vs PWM figure (default: OUT with .png)")
    p.add_argument("--duty-step", type=float, default=0.05, help="sweep step in duty (default 0.05)")
    p.add_argument("--settle", type=float, default=0.4, help="seconds to reach steady state per step (default 0.4)")
    p.add_argument("--measure", type=float, default=0.3, help="seconds averaged per step (default 0.3)")
    _add_robot_args(p, "square")
    p.set_defaults(func=calibrate)

    s = sub.add_parser(
        "step-test", help="speed step tests: rise time, overshoot, steady-state error, plots",
        description="Command body-speed steps and measure the body speed from the encoders (the lab's "
                    "plot_step): rise time (10-90 %), overshoot and steady-state error, and a PNG per step "
                    "of commanded and measured speed, wheel set-points, duty, x and heading against time. "
                    "In simulation each step starts a fresh robot, and the velocity controller's limits are "
                    "raised to the step sizes. Exit 1 if a step misses --tolerance.")
    s.add_argument("--forward", type=_numbers, default=[0.25, 0.5, 1.0], metavar="LIST",
                   help="forward steps in m/s (default 0.25,0.5,1.0)")
    s.add_argument("--turn", type=_numbers, default=[math.pi / 8, math.pi / 2, math.pi], metavar="LIST",
                   help="turn steps in rad/s, pi allowed (default pi/8,pi/2,pi)")
    s.add_argument("--hold", type=float, default=2.0, help="seconds each step is held (default 2)")
    s.add_argument("--tolerance", type=float, default=0.05,
                   help="largest steady-state error as a fraction of the step (default 0.05)")
    s.add_argument("--plot-dir", default="step_tests", help="folder for the PNGs (default step_tests)")
    _add_robot_args(s, "open")
    s.set_defaults(func=step_test)

    d = sub.add_parser(
        "drive-square", help="drive a 1 m square several laps; final pose and odometry errors",
        description="Drive a square (the lab used 0.2 m/s with pi/4 rad/s and 0.8 m/s with pi rad/s) with "
                    "the motion controller and report the final true pose's distance from the start, and the "
                    "odometry's error against the truth with and without gyrodometry. Exit 1 if the final "
                    "true pose misses --tolerance / --heading-tolerance (needs TRUE_POSE) or the robot collided.")
    d.add_argument("--speed", type=_number, default=0.2, help="top forward speed m/s (default 0.2)")
    d.add_argument("--turn-speed", type=_number, default=math.pi / 4, help="top turn speed rad/s (default pi/4)")
    d.add_argument("--laps", type=int, default=4, help="laps (default 4)")
    d.add_argument("--side", type=float, default=1.0, help="side in m (default 1)")
    d.add_argument("--clockwise", action="store_true", help="drive clockwise (default counter-clockwise)")
    d.add_argument("--weak-wheel", choices=("none", "left", "right"), default=None,
                   help="simulate a weak wheel (less traction: it slips; sim.weak_wheel)")
    d.add_argument("--tolerance", type=float, default=0.05, help="final position tolerance m (default 0.05)")
    d.add_argument("--heading-tolerance", type=float, default=5.0, help="final heading tolerance deg (default 5)")
    d.add_argument("--plot", default=None, metavar="PNG", help="draw the driven paths")
    _add_robot_args(d, None, "square, whose course turns left; open with --clockwise")
    d.set_defaults(func=drive_square)

    u = sub.add_parser(
        "umbmark", help="Borenstein's UMBmark: CW and CCW squares, corrected wheel base and diameter ratio",
        description="Drive the square --runs times clockwise and counter-clockwise on plain odometry "
                    "(the simulated firmware's gyrodometry off; on a robot, turn its own off), measure each run's return error (TRUE_POSE minus odometry), and "
                    "compute Borenstein's corrections: the wheel base b_actual = E_b b and the wheel-diameter "
                    "ratio E_d = D_R / D_L. Without TRUE_POSE, measure the errors by hand and give them with "
                    "--errors. Exit 1 if a run failed.")
    u.add_argument("--runs", type=int, default=5, help="runs in each direction (default 5)")
    u.add_argument("--side", type=float, default=1.0, help="side in m (default 1)")
    u.add_argument("--speed", type=_number, default=0.2, help="top forward speed m/s (default 0.2)")
    u.add_argument("--turn-speed", type=_number, default=math.pi / 4, help="top turn speed rad/s (default pi/4)")
    u.add_argument("--errors", metavar="FILE",
                   help="measured return errors instead of driving: lines 'cw|ccw x y' (m, start frame)")
    _add_robot_args(u, "open")
    u.set_defaults(func=umbmark_cmd)

    w = sub.add_parser(
        "drive-waypoints", help="follow a list of waypoints (e.g. through a maze)",
        description="Follow waypoints from a file (one 'x y' per line, metres, map frame; '#' comments), or "
                    "the simulated world's tour, with the motion controller from the robot's pose. Reports the "
                    "final position error and the collisions. Exit 1 if it did not reach the last waypoint "
                    "within --tolerance or collided.")
    w.add_argument("file", metavar="FILE", nargs="?", help="the waypoints (or --tour)")
    w.add_argument("--tour", action="store_true",
                   help="follow the simulated world's tour (every maze cell and back) instead of a file")
    w.add_argument("--speed", type=_number, default=None, help="top forward speed m/s (default: config)")
    w.add_argument("--turn-speed", type=_number, default=None, help="top turn speed rad/s (default: config)")
    w.add_argument("--smooth", action="store_true", help="smooth mode (drive while turning)")
    w.add_argument("--tolerance", type=float, default=0.1, help="final position tolerance m (default 0.1)")
    w.add_argument("--plot", default=None, metavar="PNG", help="draw the driven path")
    _add_robot_args(w, "maze")
    w.set_defaults(func=drive_waypoints)


def calibrate(args: argparse.Namespace) -> int:
    from botlab.control import plots

    config = config_from_args(args)
    plot_path = Path(args.plot) if args.plot else Path(args.out).with_suffix(".png")
    if args.from_table:
        cal, per_wheel = fit_tables(args.from_table, config.robot.wheel_diameter)
        samples = {(w, d): (per_wheel[w]["duty"], per_wheel[w]["speed"])
                   for w in per_wheel for d in ("forward",)}
        polarity = {w: per_wheel[w]["polarity"] for w in per_wheel}
    else:
        if not 0.005 <= args.duty_step <= 0.5:
            raise BotlabError(f"--duty-step {args.duty_step}: must be in [0.005, 0.5]")
        robot = _Robot(args, config)
        sweep = CalibrationSweepNode(config, args.duty_step, args.settle, args.measure)
        robot.run([sweep], lambda: sweep.done, sweep.duration_s, sweep.duration_s + 30, "calibrate")
        where = f"simulated robot, world {args.world}, seed {args.seed}" if robot.simulated else args.url
        try:
            cal = sweep.calibration(f"botlab calibrate sweep ({where})")
        except CalibrationError as exc:
            emit(args, {"ok": False, "error": str(exc)}, f"calibration failed: {exc}")
            return 1
        samples, polarity = sweep.samples(), None
    save_calibration(cal, args.out)
    plots.plot_calibration(samples, cal, plot_path)
    fits = {f"{w}_{d}": cal.fit(w, d).__dict__ for w in ("left", "right") for d in ("forward", "backward")}
    result = {"ok": True, "file": str(args.out), "plot": str(plot_path), "source": cal.source, "fits": fits}
    if polarity:
        result["table_polarity"] = polarity

    def text(r: dict) -> str:
        lines = [f"wrote {r['file']} and {r['plot']} ({r['source']})",
                 f"  {'wheel/direction':<16} {'slope duty/(m/s)':>17} {'intercept':>10} {'dead band':>10}"]
        for k, f in r["fits"].items():
            lines.append(f"  {k:<16} {f['slope']:>17.4f} {f['intercept']:>10.4f} {f['dead_band']:>10.4f}")
        return "\n".join(lines)

    emit(args, result, text)
    return 0


# ---------------------------------------------------------------- step-test

def _run_step(args: argparse.Namespace, cfg: Config, forward: bool, value: float, desc: str) -> StepTestNode:
    """One step to ``value`` (m/s forward, else rad/s turning) on the robot of ``args``."""
    robot = _Robot(args, cfg)
    node = StepTestNode(cfg, value if forward else 0.0, 0.0 if forward else value, hold_s=args.hold)
    robot.run([node], lambda: node.done, node.duration_s, node.duration_s + 10, desc)
    return node


def step_test(args: argparse.Namespace) -> int:
    from botlab.control import plots

    config = config_from_args(args)
    steps = [("forward", v) for v in args.forward] + [("turn", w) for w in args.turn]
    if not steps:
        raise BotlabError("no steps: give --forward and/or --turn")
    if any(v == 0 for _, v in steps):
        raise BotlabError("a step of 0 is not a step")
    out_dir = Path(args.plot_dir)
    results = []
    ok = True
    for kind, value in steps:
        forward = kind == "forward"
        cfg = config if args.url else step_config(config, forward, value)
        node = _run_step(args, cfg, forward, value, f"step {kind} {value:g}")
        try:
            r = node.response()
        except ValueError as exc:
            raise BotlabError(f"step {kind} {value:g}: {exc} (is the robot publishing MBOT_ENCODERS?)") from None
        try:
            truth = node.response("true_pose").to_dict()
        except ValueError:
            truth = None  # no TRUE_POSE: a real robot
        unit = "m/s" if forward else "rad/s"
        name = f"step_{kind}_{value:g}".replace(".", "p").replace("-", "m")
        png = plots.plot_step({**node.arrays(), "true_speed": node.measured_speed("true_pose")}, forward, out_dir / f"{name}.png",
                              f"{kind} step {value:g} {unit}: rise {r.rise_time:.3f} s, overshoot "
                              f"{r.overshoot_percent:.1f} %, steady-state error {r.steady_state_error:+.4f} {unit}")
        passed = not math.isnan(r.rise_time) and abs(r.steady_state_error) <= args.tolerance * abs(value)
        ok &= passed
        results.append({"kind": kind, "unit": unit, **r.to_dict(), "passed": passed, "plot": str(png),
                        "true_pose": truth})

    def row(label: str, r: dict, tail: str) -> str:
        rise = "never" if r["rise_time"] is None else f"{r['rise_time']:.3f}"
        return (f"{label:<22} {rise:>7} {r['overshoot_percent']:>11.1f} {r['steady_state_error']:>+10.4f} "
                f"{r['steady_state_ripple']:>8.4f}  {tail}")

    def text(rs: list) -> str:
        lines = ["measured body speed (encoders; overshoot and steady state on a 3-interval mean)"
                 + ("; (true) from TRUE_POSE" if any(r["true_pose"] for r in rs) else ""),
                 f"{'step':<22} {'rise s':>7} {'overshoot %':>11} {'ss error':>10} {'ripple':>8}  plot"]
        for r in rs:
            label = f"{r['kind']} {r['target']:.4g} {r['unit']}"
            lines.append(row(label, r, r["plot"] + ("" if r["passed"] else "  MISSED")))
            if r["true_pose"]:
                lines.append(row("  (true)", r["true_pose"], ""))
        return "\n".join(lines)

    emit(args, {"ok": ok, "steps": results}, lambda r: text(r["steps"]))
    return 0 if ok else 1


# ---------------------------------------------------------------- path runs

def _path_config(config: Config, speed: float | None, turn_speed: float | None, **mc) -> Config:
    changes = dict(mc)
    if speed is not None:
        changes["max_forward_speed"] = speed
    if turn_speed is not None:
        changes["max_turn_speed"] = turn_speed
    return config.replace(motion_controller=changes)


def _error(a: Pose, b: Pose) -> dict:
    return {"distance": math.hypot(a[0] - b[0], a[1] - b[1]), "heading_deg": math.degrees(wrap_angle(a[2] - b[2]))}


def _drive(args, config: Config, make_paths, desc: str, expected_s: float, world=None):
    robot = _Robot(args, config, world=world)
    mc = MotionControllerNode(config)
    runs = PathRunNode(config, make_paths, run_timeout_s=max(60.0, 4 * expected_s / max(1, len(make_paths))))
    robot.run([mc, runs], lambda: runs.done, expected_s, 4 * expected_s + 60, desc)
    return robot, runs


def _square_seconds(side: float, laps: int, speed: float, turn_speed: float) -> float:
    return laps * 4 * (side / max(speed, 0.05) * 1.3 + (math.pi / 2) / max(turn_speed, 0.1) * 1.5) + 5


def drive_square(args: argparse.Namespace) -> int:
    from botlab.control import plots

    config = config_from_args(args)
    if args.weak_wheel:
        config = config.replace(sim={"weak_wheel": args.weak_wheel})
    if args.laps < 1 or args.side <= 0:
        raise BotlabError("--laps must be >= 1 and --side > 0")
    config = _path_config(config, args.speed, args.turn_speed, final_heading=True, pose_source="ODOMETRY")
    if args.world is None:
        args.world = "open" if args.clockwise else "square"
    paths = [lambda start: square_path(start, args.side, args.clockwise, args.laps)]
    robot, node = _drive(args, config, paths, "drive-square",
                         _square_seconds(args.side, args.laps, args.speed, args.turn_speed))
    run = node.runs[-1] if node.runs else None
    if run is None or not run.end:
        raise BotlabError("the drive never started: no ODOMETRY from the robot?")
    result = {"speed": args.speed, "turn_speed": args.turn_speed, "laps": args.laps, "side": args.side,
              "weak_wheel": config.sim.weak_wheel if robot.simulated else None,
              "gyrodometry_in_firmware": config.odometry.use_gyrodometry,
              "timed_out": run.timed_out, "duration_s": (run.end_utime - run.start_utime) * 1e-6}
    ok = not run.timed_out
    if "true_pose" in run.end:
        final = _error(run.end["true_pose"], run.start["true_pose"])
        result["final_true_error"] = final
        result["odometry_vs_true"] = {k: _error(run.end[k], run.end["true_pose"]) for k in ("odometry", "plain", "gyro")}
        ok &= final["distance"] <= args.tolerance and abs(final["heading_deg"]) <= args.heading_tolerance
    else:
        result["final_odometry_error"] = _error(run.end["odometry"], run.start["odometry"])
    if robot.simulated:
        result["collisions"] = robot.sim_node.sim.collisions
        ok &= result["collisions"] == 0
    result["ok"] = ok
    if args.plot:
        traces = {"odometry": np.array([p[1][:2] for p in node.trace])}
        if any(p[2] for p in node.trace):
            traces["true"] = np.array([p[2][:2] for p in node.trace if p[2]])
        result["plot"] = str(plots.plot_paths(traces, [p[:2] for p in run.path], args.plot,
                                              f"drive-square {args.laps} laps at {args.speed:g} m/s"))

    def text(r: dict) -> str:
        lines = [f"drive-square: {r['laps']} laps of {r['side']:g} m at {r['speed']:g} m/s, "
                 f"{r['turn_speed']:.3g} rad/s in {r['duration_s']:.1f} s" + (" (TIMED OUT)" if r["timed_out"] else "")]
        if "final_true_error" in r:
            f = r["final_true_error"]
            lines.append(f"  final true pose vs start: {f['distance'] * 100:.1f} cm, {f['heading_deg']:+.2f} deg")
            for k, label in (("odometry", "firmware odometry"), ("plain", "plain odometry"), ("gyro", "gyrodometry")):
                e = r["odometry_vs_true"][k]
                lines.append(f"  {label:<18} vs true: {e['distance'] * 100:.1f} cm, {e['heading_deg']:+.2f} deg")
        else:
            f = r["final_odometry_error"]
            lines.append(f"  no TRUE_POSE; odometry's final pose vs start: {f['distance'] * 100:.1f} cm, "
                         f"{f['heading_deg']:+.2f} deg")
        if "collisions" in r:
            lines.append(f"  collisions: {r['collisions']}")
        return "\n".join(lines)

    emit(args, result, text)
    return 0 if ok else 1


def _read_errors(path: str) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
    cw: list[tuple[float, float]] = []
    ccw: list[tuple[float, float]] = []
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise BotlabError(f"{path}: cannot read ({exc.strerror})") from None
    for n, line in enumerate(lines, start=1):
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        try:
            if len(parts) != 3 or parts[0].lower() not in ("cw", "ccw"):
                raise ValueError
            xy = (float(parts[1]), float(parts[2]))
        except ValueError:
            raise BotlabError(f"{path}:{n}: expected 'cw|ccw x y', got {line.strip()!r}") from None
        (cw if parts[0].lower() == "cw" else ccw).append(xy)
    if not cw or not ccw:
        raise BotlabError(f"{path}: needs at least one cw and one ccw line")
    return cw, ccw


def umbmark_cmd(args: argparse.Namespace) -> int:
    config = config_from_args(args)
    robot_cfg = config.robot
    result: dict = {"side": args.side, "nominal_wheel_base": robot_cfg.wheel_base,
                    "nominal_wheel_diameter": robot_cfg.wheel_diameter}
    ok = True
    if args.errors:
        cw, ccw = _read_errors(args.errors)
        result["source"] = args.errors
    else:
        if args.runs < 1:
            raise BotlabError("--runs must be >= 1")
        config = _path_config(config.replace(odometry={"use_gyrodometry": False}), args.speed, args.turn_speed,
                              final_heading=True, pose_source="ODOMETRY")
        paths = [lambda start, cw=cw: square_path(start, args.side, cw)
                 for cw in [True] * args.runs + [False] * args.runs]
        robot, node = _drive(args, config, paths, "umbmark",
                             2 * args.runs * (_square_seconds(args.side, 1, args.speed, args.turn_speed) + 2.5))
        if len(node.runs) < len(paths) or any(r.timed_out for r in node.runs):
            ok = False
        done = [r for r in node.runs if r.end and not r.timed_out]
        if any("true_pose" not in r.end for r in done):
            raise BotlabError("no TRUE_POSE from the robot: measure each run's return error and give them "
                              "with --errors FILE")
        errors = [(i < args.runs, return_error(r.start["true_pose"], r.end["true_pose"],
                                               r.start["odometry"], r.end["odometry"])) for i, r in enumerate(done)]
        cw = [e for is_cw, e in errors if is_cw]
        ccw = [e for is_cw, e in errors if not is_cw]
        if not cw or not ccw:
            emit(args, {**result, "ok": False, "runs_done": len(done)}, "umbmark: runs failed")
            return 1
        result["source"] = "simulated robot" if robot.simulated else args.url
        if robot.simulated:
            result["true_wheel_base"] = config.sim.wheel_base_true
            result["true_wheel_diameter_ratio"] = (config.sim.wheel_diameter_scale_right
                                                   / config.sim.wheel_diameter_scale_left)
            result["collisions"] = robot.sim_node.sim.collisions
    r = umbmark(cw, ccw, args.side, robot_cfg.wheel_base, robot_cfg.wheel_diameter)
    result.update({"cw_errors": cw, "ccw_errors": ccw, **r.__dict__})
    if "true_wheel_base" in result:
        result["wheel_base_error_percent"] = 100 * (r.wheel_base / result["true_wheel_base"] - 1)
    result["ok"] = ok

    def text(d: dict) -> str:
        lines = [
            (f"UMBmark over {len(d['cw_errors'])} CW and {len(d['ccw_errors'])} CCW runs of {d['side']:g} m "
             f"({d['source']})"),
            (f"  centre of gravity CW  ({d['cw_center'][0] * 100:+.1f}, {d['cw_center'][1] * 100:+.1f}) cm, "
             f"CCW ({d['ccw_center'][0] * 100:+.1f}, {d['ccw_center'][1] * 100:+.1f}) cm; "
             f"E_max,syst {d['e_max_systematic'] * 100:.1f} cm"),
            f"  alpha {math.degrees(d['alpha']):+.3f} deg, beta {math.degrees(d['beta']):+.3f} deg",
            (f"  wheel base: nominal {d['nominal_wheel_base']:.4f} m -> corrected {d['wheel_base']:.4f} m "
             f"(E_b {d['wheel_base_factor']:.4f})"
             + (f" +- {d['wheel_base_sigma']:.4f} m (1 sigma: the scatter of the runs, which UMBmark cannot "
                f"correct; a change under 2 sigma is not one, more --runs shrink it)"
                if d["wheel_base_sigma"] is not None else "")),
            (f"  wheel diameters: D_R/D_L {d['wheel_diameter_ratio']:.4f}; left {d['left_diameter'] * 1000:.2f} mm, "
             f"right {d['right_diameter'] * 1000:.2f} mm"),
        ]
        if "true_wheel_base" in d:
            lines.append(f"  true wheel base {d['true_wheel_base']:.4f} m: corrected is "
                         f"{d['wheel_base_error_percent']:+.2f} % off, nominal "
                         f"{100 * (d['nominal_wheel_base'] / d['true_wheel_base'] - 1):+.2f} %")
        return "\n".join(lines)

    emit(args, result, text)
    return 0 if ok else 1


def drive_waypoints(args: argparse.Namespace) -> int:
    from botlab.control import plots

    config = config_from_args(args)
    world = None
    if bool(args.file) == bool(args.tour):
        raise BotlabError("drive-waypoints: give a waypoint FILE or --tour (one of them)")
    if args.file:
        points = read_waypoints(args.file)
    elif args.url:
        raise BotlabError("give a waypoint file: --tour needs the simulated world")
    else:
        from botlab.sim.worlds import load_world
        world = load_world(args.world)
        if not world.tour:
            raise BotlabError(f"world {args.world} has no tour: give a waypoint file")
        points = [(float(x), float(y)) for x, y in world.tour]
    config = _path_config(config, args.speed, args.turn_speed, mode="smooth" if args.smooth else config.motion_controller.mode)

    def make_path(start: Pose) -> list[Pose]:
        seq = [start[:2], *points]
        return [(x, y, math.atan2(seq[i + 1][1] - y, seq[i + 1][0] - x) if i + 1 < len(seq) else 0.0)
                for i, (x, y) in enumerate(seq)]

    length = sum(math.dist(a, b) for a, b in itertools.pairwise(points)) + 1.0
    mcfg = config.motion_controller
    expected = length / mcfg.max_forward_speed * 1.5 + len(points) * math.pi / mcfg.max_turn_speed + 5
    robot, node = _drive(args, config, [make_path], "drive-waypoints", expected, world=world)
    run = node.runs[-1] if node.runs else None
    if run is None or not run.end:
        raise BotlabError("the drive never started: no ODOMETRY from the robot?")
    # Reaching is judged by the pose the controller follows (all a real robot knows); the truth,
    # where there is one, says how far dead reckoning drifted on the way.
    source = "slam_pose" if "slam_pose" in run.end and config.motion_controller.pose_source == "auto" else "odometry"
    final = math.dist(run.end[source][:2], points[-1])
    result = {"waypoints": len(points), "final_error": final, "pose_source": source, "timed_out": run.timed_out,
              "duration_s": (run.end_utime - run.start_utime) * 1e-6}
    if "true_pose" in run.end:
        result["final_true_error"] = math.dist(run.end["true_pose"][:2], points[-1])
        result["odometry_vs_true"] = _error(run.end["odometry"], run.end["true_pose"])
    ok = final <= args.tolerance and not run.timed_out
    if robot.simulated:
        result["collisions"] = robot.sim_node.sim.collisions
        ok &= result["collisions"] == 0
    result["ok"] = ok
    if args.plot:
        traces = {"odometry": np.array([p[1][:2] for p in node.trace])}
        if any(p[2] for p in node.trace):
            traces["true"] = np.array([p[2][:2] for p in node.trace if p[2]])
        result["plot"] = str(plots.plot_paths(traces, [p[:2] for p in run.path], args.plot, "drive-waypoints"))
    emit(args, result, lambda r: (
        f"drive-waypoints: {r['waypoints']} waypoints in {r['duration_s']:.1f} s; final {r['pose_source']} "
        f"{r['final_error'] * 100:.1f} cm from the last"
        + (f", true pose {r['final_true_error'] * 100:.1f} cm" if "final_true_error" in r else "")
        + (f", {r['collisions']} collisions" if "collisions" in r else "")
        + (" (TIMED OUT)" if r["timed_out"] else "")))
    return 0 if ok else 1
