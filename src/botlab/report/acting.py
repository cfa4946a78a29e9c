"""Acting: motor calibration, the controller's parameters, speed steps, the 1 m square.

All on the simulated MBot with the acting engineer's nodes and plots: the calibration sweep
(:class:`~botlab.control.calibration_sweep_node.CalibrationSweepNode`), speed steps
(:class:`~botlab.control.step_test_node.StepTestNode`), and paths driven by the motion
controller (:func:`botlab.missions.drive.drive_in_sim`).
"""

from __future__ import annotations

import math
from dataclasses import fields

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.control import plots
from botlab.control.calibration import DIRECTIONS, WHEELS
from botlab.control.calibration_sweep_node import CalibrationSweepNode
from botlab.control.step_test_node import StepTestNode, speeds_from_poses, step_config
from botlab.control.umbmark import square_path
from botlab.messages import channels
from botlab.geometry import wrap_angle
from botlab.missions.drive import drive_in_sim
from botlab.progress import counted
from botlab.report.common import (
    Collector,
    Context,
    Figure,
    Item,
    Table,
    new_figure,
    run_lockstep,
    save,
)
from botlab.sim.sim_node import SimNode
from botlab.sim.worlds import load_world

# The lab report's steps: (speed, seconds held).
FORWARD_STEPS = ((0.25, 2.0), (0.5, 2.0), (1.0, 1.0))
TURN_STEPS = ((math.pi / 8, 2.0), (math.pi / 2, 2.0), (math.pi, 1.0))
TURN_LABELS = {math.pi / 8: "pi/8", math.pi / 2: "pi/2", math.pi: "pi"}
SQUARE_SPEED, SQUARE_TURN = 0.2, math.pi / 4   # the lab's slow square


def calibration(ctx: Context) -> list[Item]:
    """Loaded wheel speed against duty from the sweep, with the fitted lines."""
    step = 0.1 if ctx.quick else 0.05
    sweep = CalibrationSweepNode(ctx.config, duty_step=step)
    sim = SimNode(ctx.config, load_world("square"), seed=ctx.seed)
    run_lockstep([sim, sweep], lambda: sweep.done, sweep.duration_s + 30)
    source = f"botlab calibrate sweep (simulated robot, world square, seed {ctx.seed})"
    cal = sweep.calibration(source)
    png = plots.plot_calibration(sweep.samples(), cal, ctx.out / "calibration.png",
                                 f"loaded wheel speed vs duty, sweep step {step:g}").name
    command = f"botlab calibrate --world square --seed {ctx.seed} --duty-step {step:g} --out calibration.toml"
    rows = []
    for w in WHEELS:
        for d in DIRECTIONS:
            f = cal.fit(w, d)
            rows.append([w, d, f"{f.dead_band:.3f}", f"{f.intercept:.4f}", f"{f.slope:.4f}",
                         f"{f.speed(1.0):.3f}"])
    return [
        Figure("Motor calibration: wheel speed vs PWM (loaded wheels) with fits", png,
               "Each wheel and direction swept up and down in duty while the robot spins in place; "
               "the steady-state speed per step (dots) and the fitted line duty = intercept + slope * speed "
               "above the dead band.", command),
        Table("Calibration fits", ["wheel", "direction", "dead band (duty)", "intercept (duty)",
                                   "slope (duty per m/s)", "speed at full duty (m/s)"], rows,
              "The line the firmware's feed-forward uses, from this run's sweep.", command),
    ]


def pid_table(ctx: Context) -> list[Item]:
    """The controllers' gains, filters and limits, from the configuration in force."""
    rows = []
    for section in ("wheel_controller", "velocity_controller", "motion_controller"):
        values = getattr(ctx.config, section)
        for f in fields(values):
            v = getattr(values, f.name)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                rows.append([section, f.name, f"{v:g}"])
    return [Table("Controller parameters (PID gains, filters, limits)", ["section", "key", "value"], rows,
                  "Wheel-speed PID (per wheel, in the firmware loop), the body-frame velocity controller and "
                  "the motion controller, as configured for this run (units in default.toml).",
                  "botlab config --json")]


def _step(ctx: Context, forward: bool, value: float, hold: float) -> StepTestNode:
    cfg = step_config(ctx.config, forward, value)
    node = StepTestNode(cfg, value if forward else 0.0, 0.0 if forward else value, hold_s=hold)
    run_lockstep([SimNode(cfg, load_world("open"), seed=ctx.seed), node], lambda: node.done, node.duration_s + 10)
    return node


def _label(forward: bool, value: float) -> str:
    return f"{value:g} m/s" if forward else f"{TURN_LABELS.get(value, f'{value:g}')} rad/s"


def step_tests(ctx: Context) -> list[Item]:
    """x position against time for the forward steps, heading against time for the turn steps,
    each step's figures, and the lab's plot_step of each."""
    items: list[Item] = []
    rows = []
    step_pngs = []
    for forward, steps, col, what in ((True, FORWARD_STEPS, 1, "x position (m)"),
                                      (False, TURN_STEPS, 3, "heading (rad)")):
        fig, ax = new_figure(size=(8, 4.5))
        for (value, hold), colour in zip(steps, ("tab:blue", "tab:orange", "tab:green")):
            node = _step(ctx, forward, value, hold)
            a = node.arrays()
            for key, style, tag in (("odometry", "-", "odometry"), ("true_pose", ":", "true")):
                p = a[key]
                y = p[:, col] if forward else np.unwrap(p[:, col])
                ax.plot(p[:, 0] - node.before_s, y, style, color=colour,
                        label=f"{_label(forward, value)} for {hold:g} s ({tag})")
            r, t = node.response(), node.response("true_pose")
            rows.append([_label(forward, value), f"{hold:g}", f"{r.rise_time:.3f}", f"{r.overshoot_percent:.1f}",
                         f"{r.steady_state_error:+.4f}", f"{t.rise_time:.3f}", f"{t.overshoot_percent:.1f}",
                         f"{t.steady_state_error:+.4f}"])
            if ctx.quick:   # the lab's plot_step of each step only in a full report
                continue
            name = f"step_{'forward' if forward else 'turn'}_{value:.3f}".replace(".", "p")
            unit = "m/s" if forward else "rad/s"
            step_pngs.append(plots.plot_step(
                {**a, "true_speed": node.measured_speed("true_pose")}, forward, ctx.out / f"{name}.png",
                f"{'forward' if forward else 'turn'} step {_label(forward, value)} for {hold:g} s: rise "
                f"{r.rise_time:.3f} s, overshoot {r.overshoot_percent:.1f} %, ss error {r.steady_state_error:+.4f} "
                f"{unit}").name)
        ax.set_xlabel("time since the step (s)")
        ax.set_ylabel(what)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        ax.set_title(("x position" if forward else "heading") + " against time, speed steps")
        items.append(Figure(
            f"{'x position' if forward else 'Heading'} vs time: "
            + ", ".join(f"{_label(forward, v)} for {h:g} s" for v, h in steps),
            save(fig, ctx, f"steps_{'x' if forward else 'heading'}.png"),
            "Dead reckoning (firmware odometry, solid) and the simulator's true pose (dotted) after a "
            "body-speed step command from rest.", _step_commands(forward, steps)))
    items.append(Table(
        "Step responses", ["step", "held (s)", "rise (s)", "overshoot (%)", "ss error", "rise, true (s)",
                           "overshoot, true (%)", "ss error, true"], rows,
        "Body speed measured from the encoders (overshoot and steady state on a 3-interval mean), and from "
        "the true pose; rise 10-90 %, steady state over the last 30 % of the hold.",
        _step_commands(True, FORWARD_STEPS) + "; " + _step_commands(False, TURN_STEPS)))
    items += [Figure(f"plot_step: {png[5:-4].replace('_', ' ')}", png,
                     "Commanded and measured speed, wheel set-points and speeds, duty, x and heading.",
                     "botlab step-test (as above)") for png in step_pngs]
    return items


def _step_commands(forward: bool, steps) -> str:
    by_hold: dict[float, list[str]] = {}
    for v, h in steps:
        by_hold.setdefault(h, []).append(f"{v:g}" if forward else TURN_LABELS.get(v, f"{v:g}"))
    flag = "--forward" if forward else "--turn"
    other = "--turn ''" if forward else "--forward ''"
    return "; ".join(f"botlab step-test {flag} {','.join(vs)} {other} --hold {h:g} --world open"
                     for h, vs in by_hold.items())


def square(ctx: Context) -> list[Item]:
    """The 1 m square driven 4 times at the lab's slow speed: dead-reckoning estimate against
    the true pose, and the linear and angular velocity over the first lap."""
    laps = 1 if ctx.quick else 4
    cfg = ctx.config.replace(motion_controller={"max_forward_speed": SQUARE_SPEED, "max_turn_speed": SQUARE_TURN,
                                                "final_heading": True, "pose_source": "ODOMETRY"})
    seen = Collector({channels.MBOT_MOTOR_COMMAND: msgs.mbot_motor_command_t,
                      channels.TRUE_POSE: msgs.pose_xyt_t, channels.ODOMETRY: msgs.odometry_t})
    drive = drive_in_sim(cfg, load_world("square"), [lambda start: square_path(start, 1.0, False, laps)],
                         seed=ctx.seed, limit_s=120 * laps + 60, nodes=[seen])
    run = drive.runs.runs[-1]
    command = (f"botlab drive-square --laps {laps} --speed 0.2 --turn-speed pi/4 --world square "
               f"--seed {ctx.seed} --plot square.png")
    traces = {"odometry (dead reckoning)": np.array([p[1][:2] for p in drive.runs.trace]),
              "true pose": np.array([p[2][:2] for p in drive.runs.trace if p[2]])}
    png = plots.plot_paths(traces, [p[:2] for p in run.path], ctx.out / "square_paths.png",
                           f"1 m square, {counted(laps, 'lap')} at 0.2 m/s, pi/4 rad/s").name
    final = run.end["true_pose"], run.start["true_pose"]
    odo = run.end["odometry"], run.end["true_pose"]
    rows = [["true pose at the end vs the start", f"{math.dist(final[0][:2], final[1][:2]) * 100:.1f}",
             f"{math.degrees(wrap_angle(final[0][2] - final[1][2])):+.2f}"],
            ["odometry vs true pose at the end", f"{math.dist(odo[0][:2], odo[1][:2]) * 100:.1f}",
             f"{math.degrees(wrap_angle(odo[0][2] - odo[1][2])):+.2f}"]]
    items: list[Item] = [
        Figure(f"Dead-reckoning pose over a 1 m square driven {counted(laps, 'time')}, with the true pose", png,
               "The motion controller follows the square on the firmware's odometry (gyrodometry on); "
               "the simulator's true path beside it.", command),
        Table("Square: final errors", ["", "position (cm)", "heading (deg)"], rows,
              f"After {counted(laps, 'lap')} ({drive.sim_s:.0f} s simulated).", command)]
    items.append(_lap_velocities(ctx, seen, command))
    return items


def _lap_velocities(ctx: Context, seen: Collector, command: str) -> Figure:
    true = seen.poses(channels.TRUE_POSE)
    odo = seen.poses(channels.ODOMETRY)
    # The first lap ends when the robot has driven 4 m and turned a full turn (its 4th corner).
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(true[:, 1]), np.diff(true[:, 2])))])
    turned = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(np.unwrap(true[:, 3]))))])
    moving = np.flatnonzero(dist > 0.005)
    t_start = true[moving[0], 0] - 0.5 if moving.size else true[0, 0]
    lap_done = np.flatnonzero((dist >= 3.95) & (turned >= 2 * math.pi - 0.05))
    t_end = true[lap_done[0], 0] + 0.5 if lap_done.size else true[-1, 0]
    cmd = np.array([(m.utime * 1e-6, m.trans_v, m.angular_v) for _, m in seen.messages[channels.MBOT_MOTOR_COMMAND]])
    true_v = speeds_from_poses(true)
    odo_v = speeds_from_poses(odo)
    k = np.ones(5) / 5  # odometry counts whole encoder ticks: a 0.1 s mean
    odo_v[:, 1], odo_v[:, 2] = np.convolve(odo_v[:, 1], k, "same"), np.convolve(odo_v[:, 2], k, "same")
    fig, axes = new_figure(2, 1, (9, 6), sharex=True)
    for ax, col, unit in ((axes[0], 1, "linear velocity (m/s)"), (axes[1], 2, "angular velocity (rad/s)")):
        for rows, style, label in ((odo_v, "-", "odometry (0.1 s mean)"), (true_v, ":", "true")):
            sel = (rows[:, 0] >= t_start) & (rows[:, 0] <= t_end)
            ax.plot(rows[sel, 0] - t_start, rows[sel, col], style, lw=1, label=label)
        sel = (cmd[:, 0] >= t_start) & (cmd[:, 0] <= t_end)
        ax.step(cmd[sel, 0] - t_start, cmd[sel, col], "k", where="post", lw=1, label="commanded")
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[1].set_xlabel("time since the lap began (s)")
    axes[0].set_title("one lap of the 1 m square at 0.2 m/s, pi/4 rad/s")
    return Figure("Linear and angular velocity over one lap of the square", save(fig, ctx, "square_velocity.png"),
                  "MBOT_MOTOR_COMMAND from the motion controller, the speed from the odometry, and the true "
                  "speed, over the first lap.", command)


STEPS = (("calibration", calibration), ("controller parameters", pid_table), ("speed steps", step_tests),
         ("1 m square", square))
