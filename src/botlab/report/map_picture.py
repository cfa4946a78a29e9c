"""A map picture people can read: the one way botlab draws an occupancy grid for a person.

Cropped to the known part of the grid (and any path drawn) with a margin, north up, axes in
metres, a scale bar, the start and the driven paths where known, and a title naming the file.
Cells are drawn in four classes: occupied (log-odds > 0) black, free with confidence (log-odds
at most ``-confident``, what coverage counts as explored) white, free but unsure (between)
light grey-blue, unknown (0) grey. ``map show``, ``explore``'s ``map.png``, ``slam --png`` and
the report all draw with :func:`draw_map` / :func:`map_picture` (a mission's with
:func:`mission_picture`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from botlab.fileio import atomic_path
from botlab.maps import OccupancyGrid
from botlab.missions.scoring import EXPLORED_LOG_ODDS as CONFIDENT_FREE

# Colours of the classes unknown, occupied, unsure free, confident free (in this order).
_CLASS_COLOURS = ("#9a9a9a", "#111111", "#c9d6e3", "#ffffff")
_CMAP = ListedColormap(_CLASS_COLOURS)
# Colours of well-known path labels (channel names); any other label gets the next default colour.
PATH_COLOURS = {"TRUE_POSE": "tab:green", "ODOMETRY": "tab:red", "SLAM_POSE": "tab:blue"}
PATH_NAMES = {"TRUE_POSE": "true pose (TRUE_POSE)", "ODOMETRY": "odometry (ODOMETRY)", "SLAM_POSE": "SLAM (SLAM_POSE)"}
MARGIN_M = 0.3


def cell_classes(cells: np.ndarray, confident: int = CONFIDENT_FREE) -> np.ndarray:
    """Per cell 0 unknown, 1 occupied, 2 free but unsure, 3 free with log-odds <= -confident."""
    out = np.zeros(cells.shape, np.int8)
    out[cells > 0] = 1
    out[cells < 0] = 2
    out[cells <= -confident] = 3
    return out


def _bounds(grid: OccupancyGrid, points: list[np.ndarray], margin: float) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) in metres: the known cells and the points, plus ``margin``; the whole
    grid when nothing is known."""
    mpc = grid.meters_per_cell
    ys, xs = np.nonzero(grid.cells)
    if len(xs):
        lo = [grid.origin_x + xs.min() * mpc, grid.origin_y + ys.min() * mpc]
        hi = [grid.origin_x + (xs.max() + 1) * mpc, grid.origin_y + (ys.max() + 1) * mpc]
    else:
        lo = [grid.origin_x, grid.origin_y]
        hi = [grid.origin_x + grid.width * mpc, grid.origin_y + grid.height * mpc]
    for p in points:
        if len(p):
            lo = np.minimum(lo, p.min(axis=0))
            hi = np.maximum(hi, p.max(axis=0))
    return lo[0] - margin, hi[0] + margin, lo[1] - margin, hi[1] + margin


def _scale_length(span_m: float) -> float:
    """A round length (1, 2 or 5 times a power of ten) near a fifth of ``span_m``."""
    target = max(span_m / 5, 1e-3)
    p = 10 ** math.floor(math.log10(target))
    return max((k * p for k in (1, 2, 5) if k * p <= target), default=p)


def _scale_bar(ax: Axes, x0: float, x1: float, y0: float, y1: float) -> None:
    length = _scale_length(x1 - x0)
    bx, by = x0 + 0.04 * (x1 - x0), y0 + 0.05 * (y1 - y0)
    ax.plot([bx, bx + length], [by, by], color="black", lw=3, solid_capstyle="butt", zorder=6)
    label = f"{length:g} m" if length >= 1 else f"{length * 100:g} cm"
    ax.text(bx + length / 2, by + 0.015 * (y1 - y0), label, ha="center", va="bottom", fontsize=8, zorder=6,
            bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.7, "pad": 1})


def draw_map(ax: Axes, grid: OccupancyGrid, *, paths: Mapping[str, np.ndarray] | None = None,
             start: tuple[float, ...] | None = None, confident: int = CONFIDENT_FREE,
             margin: float = MARGIN_M, legend: bool = True) -> None:
    """Draw ``grid`` on ``ax`` (metres, north up), cropped to its known cells and the paths plus
    ``margin`` metres, with a scale bar; ``paths`` maps a label (a channel name picks its usual
    colour) to an (n, 2) array of x, y in the map's frame; ``start`` is (x, y[, theta])."""
    paths = {k: np.asarray(v, float).reshape(-1, 2) for k, v in (paths or {}).items()}
    mpc = grid.meters_per_cell
    extent = (grid.origin_x, grid.origin_x + grid.width * mpc, grid.origin_y, grid.origin_y + grid.height * mpc)
    ax.imshow(cell_classes(grid.cells, confident), cmap=_CMAP, vmin=-0.5, vmax=3.5, origin="lower",
              extent=extent, interpolation="nearest")
    pts = list(paths.values()) + ([np.array([start[:2]], float)] if start is not None else [])
    x0, x1, y0, y1 = _bounds(grid, pts, margin)
    handles = [Patch(facecolor=c, edgecolor="#666666", label=t) for c, t in zip(
        _CLASS_COLOURS, ("unknown", "occupied", "free, unsure", f"free, log-odds <= -{confident} (explored)"))]
    for label, xy in paths.items():
        if len(xy):
            (line,) = ax.plot(xy[:, 0], xy[:, 1], lw=1.2, label=PATH_NAMES.get(label, label), color=PATH_COLOURS.get(label), zorder=4)
            handles.append(line)
    if start is not None:
        (mark,) = ax.plot(start[0], start[1], marker="o", ms=8, mfc="none", mec="tab:orange", mew=2,
                          ls="none", label="start", zorder=5)
        handles.append(mark)
        if len(start) > 2:
            r = 0.05 * (x1 - x0)
            ax.annotate("", (start[0] + r * math.cos(start[2]), start[1] + r * math.sin(start[2])),
                        (start[0], start[1]), arrowprops={"arrowstyle": "->", "color": "tab:orange", "lw": 1.5},
                        zorder=5)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.tick_params(labelsize=8)
    _scale_bar(ax, x0, x1, y0, y1)
    if legend:
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)


def map_picture(grid: OccupancyGrid, out: str | Path, title: str, *,
                paths: Mapping[str, np.ndarray] | None = None, start: tuple[float, ...] | None = None,
                confident: int = CONFIDENT_FREE, margin: float = MARGIN_M, width_in: float = 6.0,
                dpi: int = 100) -> Path:
    """Write the picture of :func:`draw_map` with ``title`` (name the file in it) to the PNG
    ``out`` (atomically: written then renamed); return ``out``."""
    out = Path(out)
    fig = Figure(figsize=(width_in + 2.4, width_in))
    ax = fig.add_axes((0.1, 0.08, 0.6, 0.84))
    draw_map(ax, grid, paths=paths, start=start, confident=confident, margin=margin)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    fig.set_size_inches(width_in + 2.4, max(3.0, min(2 * width_in, width_in * (y1 - y0) / (x1 - x0))) + 0.8)
    ax.set_title(title, fontsize=10)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png", dpi=dpi, bbox_inches="tight")
    return out


def mission_picture(m, summary: dict, out: str | Path) -> Path:
    """The picture of an exploration mission (:class:`botlab.missions.explore.Mission`): the map
    SLAM built with the true and SLAM paths and the start, titled with the map file's name."""
    name = f"{m.out_dir.name}/map.map" if m.out_dir is not None else "map"
    return map_picture(m.slam.slam.grid, out,
                       f"{name}: {m.world.name}, {summary['status']} in {summary['sim_seconds']:.0f} s simulated",
                       paths={c: np.array(p) for c, p in m.monitor.paths.items()}, start=m.world.start)
