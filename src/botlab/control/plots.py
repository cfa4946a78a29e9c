"""Figures of the acting tools (PNG, written atomically): calibration lines, step responses
(the lab's ``plot_step``), and driven paths. Called by the CLI, never by a core or a node."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from botlab.control.calibration import DIRECTIONS, WHEELS, MotorCalibration
from botlab.fileio import atomic_path


def _figure(rows: int, cols: int, figsize: tuple[float, float], **kw):
    """A figure without pyplot (no GUI backend, no global state) and its axes."""
    fig = Figure(figsize=figsize)
    return fig, fig.subplots(rows, cols, **kw)


def _save(fig: Figure, path: str | Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return Path(path)


def plot_calibration(samples: dict, cal: MotorCalibration, path: str | Path, title: str = "") -> Path:
    """Measured loaded wheel speed against duty, with the fitted lines, per wheel and direction.
    ``samples[(wheel, direction)] = (duty magnitudes, speed magnitudes m/s)``."""
    fig, axes = _figure(1, 2, (10, 4), sharey=True)
    for ax, wheel in zip(axes, WHEELS):
        for direction, colour in zip(DIRECTIONS, ("tab:blue", "tab:orange")):
            if (wheel, direction) not in samples:
                continue
            duty, speed = samples[(wheel, direction)]
            fit = cal.fit(wheel, direction)
            ax.plot(duty, speed, "o", ms=4, color=colour, label=f"{direction} measured")
            d = np.linspace(0, 1, 101)
            ax.plot(d, [fit.speed(x) for x in d], "-", color=colour,
                    label=f"{direction} fit: duty = {fit.intercept:.3f} + {fit.slope:.3f} v")
        ax.set_title(f"{wheel} wheel")
        ax.set_xlabel("duty |PWM|")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("loaded wheel speed |v| (m/s)")
    fig.suptitle(title or cal.source)
    fig.tight_layout()
    return _save(fig, path)


def plot_step(arrays: dict[str, np.ndarray], forward: bool, path: str | Path, title: str) -> Path:
    """Commanded and measured speed, wheel set-points and speeds, duty, x and heading vs time."""
    fig, axes = _figure(4, 1, (8, 10), sharex=True)
    cmd, speed, wheels = arrays["command"], arrays["speed"], arrays["wheels"]
    col = 1 if forward else 2
    unit = "m/s" if forward else "rad/s"
    ax = axes[0]
    if len(cmd):
        ax.step(cmd[:, 0], cmd[:, col], where="post", color="k", label="commanded")
    if len(speed):
        ax.plot(speed[:, 0], speed[:, col], color="tab:red", label="measured (encoders)")
    true = arrays.get("true_speed")
    if true is not None and len(true):
        ax.plot(true[:, 0], true[:, col], ":", color="tab:gray", label="true (TRUE_POSE)")
    ax.set_ylabel(f"{'forward' if forward else 'turn'} speed ({unit})")
    ax.legend(fontsize=8)
    ax = axes[1]
    if len(wheels):
        ax.plot(wheels[:, 0], wheels[:, 1], "--", color="tab:blue", label="left set-point")
        ax.plot(wheels[:, 0], wheels[:, 2], "--", color="tab:orange", label="right set-point")
    if len(speed):
        ax.plot(speed[:, 0], speed[:, 3], color="tab:blue", label="left speed")
        ax.plot(speed[:, 0], speed[:, 4], color="tab:orange", label="right speed")
    ax.set_ylabel("wheel speed (m/s)")
    ax.legend(fontsize=8, ncol=2)
    ax = axes[2]
    if len(wheels):
        ax.plot(wheels[:, 0], wheels[:, 5], color="tab:blue", label="left duty")
        ax.plot(wheels[:, 0], wheels[:, 6], color="tab:orange", label="right duty")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no MBOT_WHEEL_SPEEDS", transform=ax.transAxes, ha="center")
    ax.set_ylabel("PWM duty")
    for key, style in (("odometry", "-"), ("true_pose", ":")):
        a = arrays[key]
        if len(a):
            axes[3].plot(a[:, 0], a[:, 1], style, color="tab:green", label=f"x ({key})")
            axes[3].plot(a[:, 0], a[:, 3], style, color="tab:purple", label=f"heading ({key})")
    axes[3].set_ylabel("x (m), heading (rad)")
    axes[3].set_xlabel("time (s)")
    axes[3].legend(fontsize=8, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    return _save(fig, path)


def plot_paths(traces: dict[str, np.ndarray], waypoints: list, path: str | Path, title: str) -> Path:
    """Driven paths (``traces[name]`` rows x, y) over the waypoints, in the map frame."""
    fig, ax = _figure(1, 1, (6, 6))
    if waypoints:
        w = np.array(waypoints)
        ax.plot(w[:, 0], w[:, 1], "k--", lw=1, label="path")
    for name, xy in traces.items():
        if len(xy):
            ax.plot(xy[:, 0], xy[:, 1], lw=1, label=name)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title)
    fig.tight_layout()
    return _save(fig, path)
