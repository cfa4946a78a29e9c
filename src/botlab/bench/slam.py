"""``botlab bench slam``: full SLAM replayed as fast as possible on botlab's own recording of
the obstacle arena, made in the bench.

The simulated MBot drives the arena's tour (two laps, about two minutes; one lap quick) with the
motion controller, recording the lab's log channels (``botlab sim --world obstacle_arena --drive
tour --laps 2 --log LOG``); the log is then replayed through the SLAM node in full mode with the
configured particle count (``botlab slam LOG --mode full``), three times (once quick).

Figures: scans per second and times faster than real time of the replay (the whole node: moving
laser scan, particle filter, mapping, the outputs published and logged), and the RMS position and
heading error of SLAM_POSE against TRUE_POSE, with the odometry's in the same run as the peer.
The CPU seconds per scan of the same replay in a map that starts at 2000 x 2000 cells (100 m)
against one of 200 x 200, replays interleaved: a scan's cost does not depend on the map's size.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from botlab.bench.common import figure
from botlab.missions.slam_log import slam_on_log
from botlab.config import Config
from botlab.missions.drive import record_tour
from botlab.sim.worlds import load_world


def run(config: Config, quick: bool = False) -> list[dict]:
    laps, repeats = (1, 1) if quick else (2, 3)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "obstacle_arena.log"
        drive = record_tour(config, load_world("obstacle_arena"), laps, log, seed=config.sim.seed)
        runs: list[dict] = []
        small: list[float] = []
        big: list[float] = []
        for i in range(repeats):
            for cells, out in ((200, small), (2000, big)):
                size = {"map_width": cells, "map_height": cells, "map_origin_x": -cells * 0.025,
                        "map_origin_y": -cells * 0.025, "meters_per_cell": 0.05}
                res = slam_on_log(config.replace(slam=size), log, out_map=Path(tmp) / f"m{cells}_{i}.map",
                                  out_log=Path(tmp) / f"m{cells}_{i}.log", mode="full")
                out.append(res["cpu_s"] / res["scans"])
            runs.append(slam_on_log(config, log, out_map=Path(tmp) / f"slam{i}.map",
                                    out_log=Path(tmp) / f"slam{i}.log", mode="full"))
    r = runs[0]
    params = {"world": "obstacle_arena", "laps": laps, "log_s": round(r["log_duration_s"], 1),
              "scans": r["scans"], "particles": r["particles"], "replays": repeats, "sim_seed": config.sim.seed,
              "recorded_in_s": round(drive.wall_s, 2)}
    return [
        figure("slam full replay, obstacle arena: scans per second", [x["scans"] / x["wall_s"] for x in runs],
               "scans/s", params=params),
        figure("slam full replay, obstacle arena: times faster than real time",
               [x["speed_x_realtime"] for x in runs], "x real time", params=params),
        figure("slam full, obstacle arena: RMS position error vs TRUE_POSE",
               [x["slam_rms_position_m"] for x in runs], "m", params=params,
               peers={"odometry": figure("odometry RMS position error", [r["odometry_rms_position_m"]], "m")}),
        figure("slam full replay, obstacle arena: CPU per scan, 2000x2000 map / 200x200 map",
               [b / s for b, s in zip(big, small)], "ratio",
               params={**params, "cpu_ms_per_scan_200": [1e3 * v for v in small],
                       "cpu_ms_per_scan_2000": [1e3 * v for v in big], "meters_per_cell": 0.05}),
        figure("slam full, obstacle arena: RMS heading error vs TRUE_POSE",
               [x["slam_rms_heading_deg"] for x in runs], "deg", params=params,
               peers={"odometry": figure("odometry RMS heading error", [r["odometry_rms_heading_deg"]], "deg")}),
    ]
