"""Beyond the lab: a frontier-exploration mission (map, path, coverage over time) and a global
localization run (the particle cloud converging), with the missions' own functions
(:func:`botlab.missions.explore.build_mission` / :func:`run_mission`,
:func:`botlab.missions.localize.run_localization`)."""

from __future__ import annotations

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.messages import channels
from botlab.missions.explore import build_mission, run_mission
from botlab.missions.localize import known_map, run_localization
from botlab.planning.exploration import State
from botlab.report.common import (
    Collector,
    Context,
    Figure,
    Item,
    Table,
    new_figure,
    save,
)
from botlab.report.map_picture import mission_picture
from botlab.runtime.node import Node
from botlab.sim.worlds import load_world
from botlab.messages import decode_particles

LOCALIZE_SEED = 1
KEPT_PARTICLES = 5000   # per SLAM_PARTICLES message, for the pictures


def _worlds(ctx: Context) -> tuple[str, str]:
    """(exploration world, localization world): the built-in lab-like maze, a small one quick."""
    return ("maze:1:3x3", "maze") if ctx.quick else ("maze", "maze")


def explore(ctx: Context) -> list[Item]:
    """One exploration mission: the final map with the true and SLAM paths, coverage over time."""
    world_name = _worlds(ctx)[0]
    world = load_world(world_name)
    out = ctx.data / "explore"
    out.mkdir(parents=True, exist_ok=True)
    mission = build_mission(ctx.config, world, ctx.seed, out_dir=out)
    status = Collector({channels.EXPLORATION_STATUS: msgs.exploration_status_t})
    mission.runner.add(status)
    s = run_mission(mission, time_limit_s=600.0, picture=mission_picture)
    command = f"botlab explore --world {world_name} --seed {ctx.seed} --time-limit 600 --out {ctx.rel(out)}"
    map_png = mission_picture(mission, s, ctx.out / "explore_map.png")
    fig, ax = new_figure(size=(8, 4))
    hist = s["coverage_over_time"]
    ax.plot([h["sim_s"] for h in hist], [h["coverage"] for h in hist], "o-", label="coverage")
    changes: list[tuple[float, list[str]]] = []   # (s, states entered then), changes within 3 s merged
    state = None
    for _, m in status.messages[channels.EXPLORATION_STATUS]:
        if m.state == state:
            continue
        state, t, name = m.state, m.utime * 1e-6, State(m.state).name.lower().replace("_", " ")
        if changes and t - changes[-1][0] < 3.0:
            changes[-1][1].append(name)
        else:
            changes.append((t, [name]))
    for t, names in changes:
        ax.axvline(t, color="tab:gray", lw=0.8, ls=":")
        ax.text(t, 0.02, " " + " > ".join(names), rotation=90, fontsize=7, va="bottom", color="tab:gray")
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("simulated time (s)")
    ax.set_ylabel("share of reachable free space known free")
    ax.grid(alpha=0.3)
    ax.set_title(f"exploration of {world_name}: coverage over time (sampled every 10 s) and state changes", fontsize=9)
    keys = ("status", "sim_seconds", "wall_seconds", "distance_driven_true_m", "collisions", "home_error_true_m",
            "coverage", "map_accuracy", "slam_error_vs_true_m")
    return [
        Figure("Exploration: the final map and the path driven", ctx.rel(map_png),
               "Frontier exploration with full SLAM, the planner and the motion controller in the simulator, "
               "returning home; the true and SLAM paths over the map SLAM built (white: free cells counted as explored, "
               "log-odds <= -10; pale blue: seen free but not yet sure).", command),
        Figure("Exploration: coverage over time", save(fig, ctx, "explore_coverage.png"),
               "Coverage: share of the free cells the robot can reach that the map is confident are free "
               "(log-odds <= -10).", command),
        Table("Exploration summary", ["", "value"], [[k, s[k]] for k in keys],
              f"World {world_name}, seed {ctx.seed}; the run's log, map and summary are in {ctx.rel(out)}.", command),
    ]


class ParticleClouds(Node):
    """Keeps a subsample of every SLAM_PARTICLES message (decoded from the raw bytes: the
    generated decoder builds an object per particle) and the true poses."""

    name = "report_particle_clouds"

    def __init__(self, keep: int = KEPT_PARTICLES) -> None:
        super().__init__()
        self.keep = keep
        self.clouds: list[tuple[float, np.ndarray]] = []   # (s, rows x, y, weight)
        self.truth: list[tuple[float, float, float, float]] = []
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t,
                       lambda m: self.truth.append((m.utime * 1e-6, m.x, m.y, m.theta)))

    def attach(self, bus, clock, call_at=None) -> None:
        super().attach(bus, clock, call_at)
        bus.subscribe_raw(channels.SLAM_PARTICLES, self._on_particles)

    def _on_particles(self, _channel: str, data: bytes) -> None:
        utime, p = decode_particles(data)
        step = max(1, len(p) // self.keep)
        self.clouds.append((utime * 1e-6, np.column_stack([p["x"][::step], p["y"][::step], p["weight"][::step]])))


def localization(ctx: Context) -> list[Item]:
    """Global localization from a seeded random pose: snapshots of the particle cloud."""
    world_name = _worlds(ctx)[1]
    world = load_world(world_name)
    cfg = ctx.config
    clouds = ParticleClouds()
    limit = 20.0 if ctx.quick else 60.0
    r = run_localization(cfg, world, LOCALIZE_SEED, time_limit_s=limit, observers=[clouds])
    truth = np.array(clouds.truth)
    times = np.array([t for t, _ in clouds.clouds])
    t_end = r["time_to_converge_s"] if r["converged"] else times[-1]
    picks = sorted({int(np.argmin(np.abs(times - (times[0] + f * (t_end - times[0])))))
                    for f in (0.0, 0.1, 0.25, 0.5, 0.75, 1.0)})
    grid = known_map(world.with_start(*r["start"]))
    mpc = grid.meters_per_cell
    extent = (grid.origin_x, grid.origin_x + grid.width * mpc, grid.origin_y, grid.origin_y + grid.height * mpc)
    shade = np.where(grid.cells > 0, 0.0, np.where(grid.cells < 0, 1.0, 0.6))
    fig, axes = new_figure(2, 3, (13, 8.5))
    for ax, k in zip(axes.ravel(), picks):
        t, cloud = clouds.clouds[k]
        ax.imshow(shade, cmap="gray", vmin=0, vmax=1, origin="lower", extent=extent, interpolation="nearest")
        ax.scatter(cloud[:, 0], cloud[:, 1], s=3, c="tab:blue", alpha=0.4, zorder=3)
        j = min(int(np.searchsorted(truth[:, 0], t)), len(truth) - 1)
        ax.plot(truth[j, 1], truth[j, 2], "o", mfc="none", mec="red", ms=14, mew=1.5, zorder=4)
        ax.set_title(f"t = {t:.1f} s" + (" (converged)" if r["converged"] and k == picks[-1] else ""), fontsize=9)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(picks):]:
        ax.axis("off")
    particles = cfg.slam.global_particles
    fig.suptitle(f"global localization in {world_name}: {particles} particles over the free space "
                 f"({min(KEPT_PARTICLES, particles)} drawn), red circle: true pose")
    command = f"botlab localize --world {world_name} --global --seed {LOCALIZE_SEED} --time-limit {limit:g}"
    keys = ("converged", "time_to_converge_s", "final_error_m", "final_heading_error_deg", "claims_while_wrong",
            "particles", "sim_seconds", "wall_seconds", "collisions")
    return [
        Figure("Global localization: the particle cloud converging", save(fig, ctx, "localization_particles.png"),
               "Localization-only SLAM on the known map with particles spread over all its free space, while the "
               "robot turns in place and then wanders on its lidar, until the estimate can be trusted.", command),
        Table("Global localization summary", ["", "value"], [["start (x, y, theta)", r["start"]]]
              + [[k, r[k]] for k in keys], f"World {world_name}, seed {LOCALIZE_SEED}.", command),
    ]


STEPS = (("exploration", explore), ("global localization", localization))
