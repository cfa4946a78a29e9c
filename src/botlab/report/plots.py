"""The report's SLAM figures: pose error over time and the map with the paths over it, read from
a log (``botlab plot pose-error|map-paths``, the report, the benchmarks)."""

from __future__ import annotations

import math
from typing import Any
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.fileio import atomic_path
from botlab.maps.grid import OccupancyGrid
from botlab.messages import channels
from botlab.runtime.lcmlog import read_events
from botlab.slam.pose_error import align_to, pose_errors, rms

POSE_CHANNELS = (channels.TRUE_POSE, channels.ODOMETRY, channels.SLAM_POSE)
COLOURS = {channels.TRUE_POSE: "tab:green", channels.ODOMETRY: "tab:red", channels.SLAM_POSE: "tab:blue"}


def read_log(path: str, remap: dict[str, str]) -> tuple[dict[str, np.ndarray], OccupancyGrid | None]:
    """Poses per channel as (n, 4) arrays of (utime, x, y, theta), and the last SLAM_MAP."""
    poses: dict[str, list] = {c: [] for c in POSE_CHANNELS}
    last_map = None
    for ev in read_events(path, strict=True):
        ch = remap.get(ev.channel, ev.channel)
        if ch in poses:
            m = msgs.pose_xyt_t.decode(ev.data)
            poses[ch].append((m.utime, m.x, m.y, m.theta))
        elif ch == channels.SLAM_MAP:
            last_map = ev.data
    grid = None
    if last_map is not None:
        grid = OccupancyGrid.from_message(msgs.occupancy_grid_t.decode(last_map))
    return {c: np.array(v, dtype=np.float64).reshape(-1, 4) for c, v in poses.items()}, grid


def _figure():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_pose_error(poses: dict[str, np.ndarray], out: Path, title: str) -> dict:
    """Position and heading error of ODOMETRY and SLAM_POSE against TRUE_POSE over time (``poses``
    as :func:`read_log` gives them, with at least two true poses), drawn to the PNG ``out``;
    returns each channel's RMS errors and the picture's path."""
    truth = poses[channels.TRUE_POSE]
    tt, tp = truth[:, 0], truth[:, 1:]
    plt = _figure()
    fig, (ax_xy, ax_th) = plt.subplots(2, 1, sharex=True, figsize=(9, 6))
    result: dict[str, Any] = {}
    t0 = tt[0]
    for ch in (channels.ODOMETRY, channels.SLAM_POSE):
        p = poses[ch]
        if len(p) == 0:
            continue
        est = align_to(p[:, 0], p[:, 1:], tt, tp) if ch == channels.ODOMETRY else p[:, 1:]
        t, e_xy, e_th = pose_errors(p[:, 0], est, tt, tp)
        ax_xy.plot((t - t0) / 1e6, e_xy, color=COLOURS[ch], label=f"{ch} (RMS {rms(e_xy) or 0:.3f} m)")
        ax_th.plot((t - t0) / 1e6, np.degrees(e_th), color=COLOURS[ch],
                   label=f"{ch} (RMS {math.degrees(rms(e_th) or 0):.2f} deg)")
        result[ch] = {"rms_position_m": rms(e_xy), "rms_heading_deg": math.degrees(rms(e_th) or 0),
                      "poses": int(e_xy.size)}
    ax_xy.set_ylabel("position error (m)")
    ax_th.set_ylabel("heading error (deg)")
    ax_th.set_xlabel("time (s)")
    for ax in (ax_xy, ax_th):
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper left")
    ax_xy.set_title(title)
    result["png"] = str(_save(fig, plt, Path(out)))
    return result


def plot_map_paths(grid: OccupancyGrid, poses: dict[str, np.ndarray], out: Path, title: str) -> dict:
    """The map with the true, odometry (put in the true frame at its first pose) and SLAM paths
    over it (``poses`` as :func:`read_log` gives them, at least one channel with poses), drawn
    to the PNG ``out``; returns the picture's path and the poses drawn per channel."""
    plt = _figure()
    fig, ax = plt.subplots(figsize=(8, 8))
    l = grid.cells.astype(np.float32)
    grey = np.where(l > 0, 0.5 - l / 254, np.where(l < 0, 0.67 - l / 384, 0.67))
    extent = (grid.origin_x, grid.origin_x + grid.width * grid.meters_per_cell,
              grid.origin_y, grid.origin_y + grid.height * grid.meters_per_cell)
    ax.imshow(grey, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
    truth = poses[channels.TRUE_POSE]
    drawn = {}
    for ch in POSE_CHANNELS:
        p = poses[ch]
        if len(p) == 0:
            continue
        xy = p[:, 1:]
        if ch == channels.ODOMETRY and len(truth) > 1:
            xy = align_to(p[:, 0], p[:, 1:], truth[:, 0], truth[:, 1:])
        ax.plot(xy[:, 0], xy[:, 1], color=COLOURS[ch], lw=1.2, label=ch)
        drawn[ch] = int(len(p))
    pts = np.vstack([poses[c][:, 1:3] for c in drawn])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    occ = np.argwhere(grid.cells > 0)
    if occ.size:
        ox, oy = grid.cell_to_world(occ[:, 1], occ[:, 0])
        lo = np.minimum(lo, [ox.min(), oy.min()])
        hi = np.maximum(hi, [ox.max(), oy.max()])
    pad = 0.3
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    ax.set_title(title)
    png = _save(fig, plt, Path(out))
    return {"png": str(png), "paths": drawn}


def _save(fig, plt, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches="tight", format="png")
    plt.close(fig)
    return path
