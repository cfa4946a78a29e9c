"""``botlab bench pose_search``: one exhaustive pose search (what a global localization check,
or a lost SLAM, pays at once).

- the built-in 6 x 6 maze (``maze:8:6x6``, 5 cm cells), the scan history of one 360-ray turn;
- the same with the scans of a 1 m drive through it (thinned to ``slam.search_points``);
- the 2025 lab's ``center_maze`` (2.5 cm cells) when ``../shared/data/botlab`` is there.

Each figure gives the positions x headings tried and the points scored as its parameters.
"""

from __future__ import annotations

import math
import numpy as np

from botlab.bench.common import SHARED_DATA, figure, timings
from botlab.config import Config
from botlab.missions.localize import known_map
from botlab.sim.lidar import cast_rays
from botlab.sim.worlds import load_world
from botlab.slam.moving_laser_scan import MovingLaserScan
from botlab.slam.pose_search import PoseSearch, ScanHistory
from botlab.slam.sensor_model import SensorModel

LAB_MAZE = SHARED_DATA / "maps_w25" / "center_maze.map"


def _history(world, poses) -> ScanHistory:
    """The scans from ``poses`` (robot at each, odometry equal to the truth)."""
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    history = ScanHistory()
    for x, y, t in poses:
        d, _ = cast_rays(world, x, y, angles + t, 5.0)
        ok = d > 0
        n = int(ok.sum())
        history.add(MovingLaserScan(np.zeros(n), np.zeros(n), angles[ok], d[ok], np.zeros(n, np.int64)), (x, y, t))
    return history


def _search_figure(config: Config, name: str, world, poses, repeats: int) -> dict:
    s = config.slam
    search = PoseSearch(known_map(world), SensorModel.from_config(s), config.robot.radius * 0.8,
                        s.search_stride, math.radians(s.search_heading_step), s.search_sigma, s.search_points, s.search_peaks)
    x, y = _history(world, poses).relative_to(poses[-1])
    samples = timings(lambda: search.hypotheses(x, y), repeats)
    return figure(f"pose search, {name}", samples, "ms", scale=1e3, params={
        "positions": int(len(search.positions)), "headings": int(len(search.headings)),
        "points": int(min(x.size, s.search_points))})


def run(config: Config, quick: bool = False) -> list[dict]:
    repeats = 3 if quick else 15
    maze = load_world("maze:8:6x6")
    x0, y0 = maze.start[:2]
    figures = [_search_figure(config, "6x6 maze, one turn", maze, [(x0, y0, 0.0)], repeats),
               _search_figure(config, "6x6 maze, 1 m driven", maze,
                              [(x0 + 0.1 * k, y0, 0.0) for k in range(11)], repeats)]
    if LAB_MAZE.is_file():
        lab = load_world(str(LAB_MAZE))
        figures.append(_search_figure(config, "center_maze (2.5 cm cells), one turn", lab,
                                      [(*lab.start[:2], 0.0)], repeats))
    return figures
