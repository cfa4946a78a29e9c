"""``botlab bench explore``: wall seconds per exploration mission on a few seeded mazes.

Each mission is ``botlab explore --world maze:SEED:WxH --seed SEED`` (simulator, full SLAM,
planner, motion controller and exploration in one lockstep runner, no log), run to completion
or the lab competition's 10 simulated minutes. Figures: the wall time per mission (median and
spread over the mazes), the simulated time, the missions' coverage and map accuracy, and the
longest call of the exploration core in each (thread CPU time, its wall time beside it); each
figure's ``params`` lists every mission's world, status, home error and collisions.
"""

from __future__ import annotations

from botlab.bench.common import figure
from botlab.config import Config
from botlab.missions.explore import build_mission, mission_succeeded, run_mission
from botlab.sim.worlds import load_world

MAZES = ("maze:0:4x4", "maze:1:5x5", "maze:2:6x6", "maze:3:4x4", "maze:4:5x5")
QUICK_MAZES = ("maze:0:3x3",)
TIME_LIMIT_S = 600.0


def run(config: Config, quick: bool = False) -> list[dict]:
    summaries = []
    for spec in QUICK_MAZES if quick else MAZES:
        seed = int(spec.split(":")[1])
        mission = build_mission(config, load_world(spec), seed, out_dir=None)
        s = run_mission(mission, TIME_LIMIT_S)
        summaries.append({"world": spec, "seed": seed, "status": s["status"], "sim_s": s["sim_seconds"],
                          "wall_s": s["wall_seconds"], "coverage": s["coverage"], "map_accuracy": s["map_accuracy"],
                          "home_error_true_m": s["home_error_true_m"], "collisions": s["collisions"],
                          "succeeded": mission_succeeded(s),
                          "planning_call_max_wall_ms": s.get("planning_call_max_wall_ms"),
                          "planning_call_max_cpu_ms": s.get("planning_call_max_cpu_ms")})
    params = {"missions": summaries, "time_limit_s": TIME_LIMIT_S,
              "succeeded": sum(s["succeeded"] for s in summaries), "of": len(summaries)}
    return [
        figure("explore: wall seconds per mission", [s["wall_s"] for s in summaries], "s", params=params),
        figure("explore: simulated seconds per mission", [s["sim_s"] for s in summaries], "s", params=params),
        figure("explore: coverage", [s["coverage"] for s in summaries], "fraction", params=params),
        figure("explore: map accuracy", [s["map_accuracy"] for s in summaries], "fraction", params=params),
        figure("explore: the longest exploration call (map update, frontiers, plan) per mission, CPU",
               [s["planning_call_max_cpu_ms"] or 0.0 for s in summaries], "ms", params=params,
               wall_ms=[s["planning_call_max_wall_ms"] for s in summaries]),
    ]
