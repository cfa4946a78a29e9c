"""``botlab bench carmen_slam``: SLAM on a CARMEN dataset, scored as the SLAM benchmarks do.

For two robots, the default MBot and a worn one (left wheel 3 % large, true wheel base 1 cm
wider than the firmware's, no gyro), this runs the command-line pipeline a user runs on a
classic dataset: ``botlab export carmen-sim`` (two laps of the office, SICK-like laser),
``botlab import carmen``, ``botlab slam --mode mapping-only`` (the map from the file's
corrected poses, the reference map) and ``botlab slam --mode full`` (from the file's odometry,
started at the first corrected pose), each with the bench's configuration, then ``botlab compare trajectory`` and ``botlab compare
map``. Full SLAM runs once per particle-filter seed (``slam.seed`` 0, 1, 2; one in quick mode).

Figures: ATE and RPE over 1 m of SLAM_POSE against the corrected poses (peer: the odometry's,
in the same run), the share of the mapping-only map's wall cells that are one cell thick, the
agreement of the full-SLAM map with it, and the import and full-SLAM speeds.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from botlab.bench.common import figure
from botlab.bridges.metrics import wall_thickness
from botlab.config import Config
from botlab.maps.grid import OccupancyGrid

ROBOTS = {
    "default MBot": [],
    "worn MBot": ["sim.wheel_diameter_scale_left=1.03", "sim.wheel_base_true=0.165",
                  "odometry.use_gyrodometry=false"],
}


def _botlab(config_file: Path, sets: list[str], *argv: str) -> dict:
    """Run one ``botlab`` command, as a user does (its own process), with the bench's
    configuration, ``sets`` and ``--json``."""
    flags = ["--config", str(config_file), *(a for s in sets for a in ("--set", s))]
    done = subprocess.run([sys.executable, "-m", "botlab", *flags, *argv, "--json"],
                          capture_output=True, text=True)
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1:] or [""]
        raise RuntimeError(f"botlab {' '.join(argv)} exited {done.returncode}: {last[0]}")
    return json.loads(done.stdout)


def run(config: Config, quick: bool = False) -> list[dict]:
    laps, seeds = (1, [0]) if quick else (2, [0, 1, 2])
    figures = []
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        cfg = d / "config.toml"  # the configuration this bench was given, for every command
        cfg.write_text(config.to_toml())
        for robot, sets in ROBOTS.items():
            name = robot.replace(" ", "_")
            clf, log = d / f"{name}.clf.gz", d / f"{name}.log"
            data = _botlab(cfg, sets, "export", "carmen-sim", str(clf), "--laps", str(laps))
            t0 = time.perf_counter()
            imp = _botlab(cfg, [], "import", "carmen", str(clf), "--out", str(log))
            import_s = time.perf_counter() - t0
            _botlab(cfg, [], "slam", str(log), "--mode", "mapping-only", "--out-map", str(d / f"{name}_mo.map"),
                    "--out-log", str(d / f"{name}_mo.log"))
            walls = wall_thickness(OccupancyGrid.load_map(d / f"{name}_mo.map"))
            x, y, th = imp["true_pose_first"]
            start = [f"slam.start_x={x}", f"slam.start_y={y}", f"slam.start_theta={th}"]
            ate, rpe, odo_ate, odo_rpe, agree, speed = [], [], [], [], [], []
            for seed in seeds:
                out_log, out_map = d / f"{name}_full{seed}.log", d / f"{name}_full{seed}.map"
                res = _botlab(cfg, [*start, f"slam.seed={seed}"], "slam", str(log), "--mode", "full",
                              "--out-map", str(out_map), "--out-log", str(out_log))
                speed.append(res["scans"] / res["wall_s"])
                slam = _botlab(cfg, [], "compare", "trajectory", str(out_log), "--deltas", "1")
                odom = _botlab(cfg, [], "compare", "trajectory", str(out_log), "--estimate", "ODOMETRY", "--deltas", "1")
                ate.append(slam["ate"]["rmse"])
                rpe.append(slam["rpe"][0]["trans_rmse"])
                odo_ate.append(odom["ate"]["rmse"])
                odo_rpe.append(odom["rpe"][0]["trans_rmse"])
                agree.append(_botlab(cfg, [], "compare", "map", str(out_map), str(d / f"{name}_mo.map"))["agreement"])
            params = {"robot": robot, "sets": sets, "laps": laps, "scans": data["scans"],
                      "travelled_m": round(data["travelled_m"], 2), "particles": config.slam.num_particles,
                      "seeds": seeds}
            figures += [
                figure(f"full SLAM ATE rmse vs corrected poses, {robot}", ate, "m", params=params,
                       peers={"odometry": figure("odometry ATE rmse", odo_ate, "m")}),
                figure(f"full SLAM RPE over 1 m, translation rmse, {robot}", rpe, "m", params=params,
                       peers={"odometry": figure("odometry RPE over 1 m", odo_rpe, "m")}),
                figure(f"full SLAM map agreement with the mapping-only map, {robot}", agree, "fraction",
                       params=params),
                figure(f"mapping-only wall cells one cell thick, {robot}", [walls["one_cell_fraction"]],
                       "fraction", params={**params, "median_thickness_cells": walls["median_cells"]}),
                figure(f"full SLAM speed, {robot}", speed, "scans/s", params=params),
                figure(f"CARMEN import speed, {robot}", [imp["scans"] / import_s], "scans/s",
                       params={"scans": imp["scans"], "rays_per_scan": 181}),
            ]
    return figures
