"""Perception: SLAM on botlab's own recording of the obstacle arena (map, pose error, RMS),
particle-filter update times, the particle cloud around the square, and the SLAM block diagram.

The recordings are made here (:func:`botlab.missions.drive.drive_in_sim`, the drive of
``botlab sim --drive tour``) and replayed through the SLAM node with
:func:`botlab.missions.slam_log.slam_on_log` (what ``botlab slam LOG`` runs); the pictures are the
SLAM engineer's (:func:`botlab.report.plots.plot_map_paths`, :func:`plot_pose_error`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

import mbot_lcm_msgs as msgs
from botlab.report.plots import plot_map_paths, plot_pose_error, read_log
from botlab.missions.slam_log import slam_on_log
from botlab.control.umbmark import square_path
from botlab.messages import channels
from botlab.geometry import interpolate_poses, wrap_angle
from botlab.missions.drive import drive_in_sim, record_tour
from botlab.missions.explore import build_mission
from botlab.progress import counted
from botlab.report.common import Context, Figure, Item, Table, new_figure, save
from botlab.runtime.lcmlog import read_events
from botlab.sim.worlds import load_world
from botlab.messages import decode_particles

PF_COUNTS = (100, 300, 500, 1000)   # the lab report's table
SQUARE_PARTICLES = 300


def arena_slam(ctx: Context) -> list[Item]:
    """Full SLAM on a recording of the obstacle arena: the map with the paths, the pose error
    against time, and the RMS errors."""
    laps = 1 if ctx.quick else 2
    # quick: fewer particles (a quick report is a smoke run; the full one uses slam.num_particles)
    particles = 300 if ctx.quick else ctx.config.slam.num_particles
    log = ctx.data / "obstacle_arena.log"
    sim_s = record_tour(ctx.config, load_world("obstacle_arena"), laps, log, seed=ctx.seed).sim_s
    out_log, out_map = ctx.data / "obstacle_arena_slam.log", ctx.data / "obstacle_arena_slam.map"
    r = slam_on_log(ctx.config, log, out_map=out_map, out_log=out_log, mode="full", num_particles=particles)
    ctx.shared["arena_slam"] = r
    poses, grid = read_log(str(out_log), {})
    if grid is None:
        raise RuntimeError(f"{out_log}: botlab slam recorded no SLAM_MAP")
    rec = f"botlab sim --world obstacle_arena --drive tour --laps {laps} --seed {ctx.seed} --log {ctx.rel(log)}"
    slam = (f"botlab slam {ctx.rel(log)} --mode full --particles {particles} --out-log {ctx.rel(out_log)} "
            f"--out-map {ctx.rel(out_map)}")
    map_png = plot_map_paths(grid, poses, ctx.out / "arena_map.png",
                             f"obstacle arena: full SLAM, {particles} particles")["png"]
    err = plot_pose_error(poses, ctx.out / "arena_pose_error.png",
                          "obstacle arena: pose error of SLAM_POSE and ODOMETRY against TRUE_POSE")
    rows = [["SLAM_POSE (full SLAM)", f"{r['slam_rms_position_m']:.4f}", f"{r['slam_rms_heading_deg']:.2f}",
             f"{r['slam_max_position_m']:.4f}"],
            ["ODOMETRY (dead reckoning)", f"{r['odometry_rms_position_m']:.4f}",
             f"{r['odometry_rms_heading_deg']:.2f}", ""]]
    return [
        Figure("Map of the obstacle arena (SLAM on botlab's own recording)", ctx.rel(map_png),
               f"{counted(laps, 'lap')} of the arena's tour ({sim_s:.0f} s simulated, {r['scans']} scans), replayed through "
               f"full SLAM with {particles} particles at {r['speed_x_realtime']:.0f}x real time; the true, "
               f"odometry and SLAM paths over the final map.", f"{rec}; {slam}; botlab plot map-paths {ctx.rel(out_log)}"),
        Figure("Pose error of SLAM and of odometry against time", ctx.rel(err["png"]),
               "Each pose against the true pose interpolated at its own time; the odometry is put in the "
               "true frame at its first pose.", f"{rec}; {slam}; botlab plot pose-error {ctx.rel(out_log)}"),
        Table("SLAM RMS error (obstacle arena)", ["estimate", "RMS position (m)", "RMS heading (deg)",
                                                  "max position (m)"], rows,
              f"{r['compared_poses']} SLAM poses compared; replay {r['wall_s']:.1f} s wall for "
              f"{r['log_duration_s']:.0f} s of log.", f"{rec}; {slam}"),
    ]


def pf_timing(ctx: Context) -> list[Item]:
    """Particle-filter update times against particle count, beside the amcl peer, and the most
    particles that fit in 100 ms."""
    from botlab.bench import pf

    figures = ctx.shared.get("bench:pf")
    if figures is None:
        figures = ctx.shared["bench:pf"] = pf.run(ctx.config, quick=ctx.quick)
    lf = [f for f in figures if f["params"].get("model") == "likelihood-field"]
    ep = {f["params"]["particles"]: f for f in figures if f["params"].get("model") == "endpoint"}
    most = next(f for f in figures if f["unit"] == "particles")
    fig, ax = new_figure(size=(8, 5))
    n = [f["params"]["particles"] for f in lf]
    ax.loglog(n, [f["median"] for f in lf], "o-", label="botlab likelihood field (CPU median)")
    ax.fill_between(n, [f["spread"]["p25"] for f in lf], [f["spread"]["p75"] for f in lf], alpha=0.3)
    ax.loglog(n, [ep[k]["median"] for k in n], "o-", label="botlab end-point model (CPU median)")
    for peer in sorted({p for f in [*lf, *ep.values()] for p in f["peers"]}):
        pts = [(f["params"]["particles"], f["peers"][peer]["median"]) for f in [*lf, *ep.values()]
               if peer in f["peers"]]
        ax.loglog(*zip(*sorted(pts)), "s--", label=f"{peer} (CPU median)")
    ax.axhline(100.0, color="k", lw=0.8, ls=":", label="100 ms (10 Hz)")
    ax.axvline(most["median"], color="tab:red", lw=0.8, ls=":",
               label=f"most at 10 Hz: {most['median']:.0f} particles")
    ax.set_xlabel("particles")
    ax.set_ylabel("one full update, CPU time (ms)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"particle filter update, {lf[0]['params']['rays']} scored rays, {lf[0]['params']['map']} map")

    def ratio(f, name):
        return f"{f['speedup_vs'][name]:.0f}x" if name in f.get("speedup_vs", {}) else ""

    def peer_ms(f, name):
        return f"{f['peers'][name]['median']:.2f}" if name in f["peers"] else ""

    rows = []
    for f in lf:
        k = f["params"]["particles"]
        th = f.get("threads", {}).get("figures", {})
        rows.append([k, f"{f['median']:.3f}", f"{f['wall']['median']:.3f}", peer_ms(f, pf.NAV2_LF),
                     ratio(f, pf.NAV2_LF), f"{ep[k]['median']:.3f}", peer_ms(ep[k], pf.NAV2_BEAM),
                     ratio(ep[k], pf.NAV2_BEAM),
                     " / ".join(f"{v['median']:.2f}" for v in th.values())])
    peer_most = next(iter(most["peers"].values()), None)
    rows.append(["most within 100 ms", f"{most['median']:.0f}", "", f"{peer_most['median']:.0f}" if peer_most else "",
                 "", "", "", "", ""])
    command = "botlab bench pf" + (" --quick" if ctx.quick else "")
    caption = ("Resampling + action model + sensor model + estimate on one scan, per particle count, in process "
               "CPU time (botlab on one thread, as nav2 runs); nav2's AMCL core compiled from the amcl package's "
               "sources on the same map, rays and particle count in the same run: its likelihood field against "
               "botlab's, its beam model against botlab's end-point model. Threads: wall time of one thread / two "
               "threads / the configuration's measured choice, interleaved.")
    header = ["particles", "botlab LF CPU (ms)", "botlab LF wall (ms)", "nav2 LF CPU (ms)", "nav2 LF / botlab",
              "botlab end-point CPU (ms)", "nav2 beam CPU (ms)", "nav2 beam / botlab end-point",
              "wall ms: 1 thread / 2 threads / as configured"]
    items: list[Item] = [
        Figure("Particle-filter update time against particle count", save(fig, ctx, "pf_update_times.png"),
               caption, command),
        Table("Particle-filter update times (the lab's counts) and the most particles at 10 Hz", header,
              [r for r in rows if r[0] in PF_COUNTS] + [rows[-1]], caption, command),
        Table("Particle-filter update times from 1000 particles up, beside nav2", header,
              [r for r in rows[:-1] if r[0] >= 1000], caption, command),
    ]
    loc = [f for f in figures if f["name"].startswith("pf localization")]
    if loc:
        lrows = []
        for f in loc:
            lrows.append([f["name"].split(": ", 1)[1], "botlab", f"{f['median']:.4f} {f['unit']}",
                          "yes" if f["no_worse_than_peers"] else "NO"])
            lrows += [[f["name"].split(": ", 1)[1], name, f"{p['median']:.4f} {p['unit']}", ""]
                      for name, p in f["peers"].items()]
        items.append(Table(f"Localization error on a recorded drive, {loc[0]['params']['particles']} particles",
                           ["error", "filter", "value", "botlab no worse"], lrows,
                           "The obstacle arena's tour recorded, replayed in localization-only mode on the known map "
                           "from the known start; the peer gets the same scans, map, odometry and particle count "
                           "(nav2's default beam model).", command))
    return items


def _particle_snapshots(out_log: str, targets: list[tuple[str, float, float, float | None]]):
    """For each target (label, x, y, heading mid-turn or None), the SLAM_PARTICLES message
    taken nearest to it (the true pose interpolated at the message's time), in order along the
    drive: a midpoint is passed once, a corner is taken mid-turn."""
    rows: list[tuple[int, float, float, float]] = []
    clouds = []
    for ev in read_events(out_log):
        if ev.channel == channels.TRUE_POSE:
            m = msgs.pose_xyt_t.decode(ev.data)
            rows.append((m.utime, m.x, m.y, m.theta))
        elif ev.channel == channels.SLAM_PARTICLES:
            clouds.append(decode_particles(ev.data))
    truth = np.array(rows, dtype=float)
    times = np.array([c[0] for c in clouds], dtype=float)
    at = interpolate_poses(times, truth[:, 0], truth[:, 1:])
    out, k = [], 0
    for label, x, y, heading in targets:
        cost = np.hypot(at[:, 0] - x, at[:, 1] - y)
        if heading is not None:
            cost = cost + 0.1 * np.abs(wrap_angle(at[:, 2] - heading))
        cost[:k] = np.inf   # in order along the drive
        k = int(np.argmin(cost))
        out.append((label, at[k], clouds[k][1]))
    return out


def particles_square(ctx: Context) -> list[Item]:
    """300 particles at the midpoints and the turns of the 1 m square."""
    world = load_world("square")
    log = ctx.data / "square.log"
    # the last corner is turned too (the path's last pose faces the start's heading)
    cfg = ctx.config.replace(motion_controller={"final_heading": True})
    drive_in_sim(cfg, world, [lambda start: square_path(start, 1.0, False, 1)], seed=ctx.seed,
                 limit_s=200.0, log=log)
    out_log, out_map = ctx.data / "square_slam.log", ctx.data / "square_slam.map"
    slam_on_log(ctx.config, log, out_map=out_map, out_log=out_log, mode="full",
                num_particles=SQUARE_PARTICLES, log_particles=True)
    corners = square_path(world.start, 1.0, False, 1)
    targets: list[tuple[str, float, float, float | None]] = []
    for i in range(4):
        a, b = corners[i], corners[i + 1]
        targets.append((f"midpoint of side {i + 1}", (a[0] + b[0]) / 2, (a[1] + b[1]) / 2, None))
        turn_in, turn_out = a[2], b[2]
        mid = math.atan2(math.sin(turn_in) + math.sin(turn_out), math.cos(turn_in) + math.cos(turn_out))
        targets.append((f"turn at corner {i + 1}", b[0], b[1], mid))
    snaps = _particle_snapshots(str(out_log), targets)
    fig, axes = new_figure(2, 4, (14, 7.5))
    half = 0.12
    for ax, (label, true, p) in zip(axes.T.ravel(), snaps):
        ax.scatter(p["x"], p["y"], c=p["weight"], s=5, cmap="viridis")
        ax.quiver([true[0]], [true[1]], [math.cos(true[2])], [math.sin(true[2])], color="r", scale=8,
                  width=0.006, label="true pose")
        ax.set_xlim(true[0] - half, true[0] + half)
        ax.set_ylim(true[1] - half, true[1] + half)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{SQUARE_PARTICLES} particles (colour: weight) around the 1 m square, full SLAM")
    rec = (f"botlab --set motion_controller.final_heading=true sim --world square --drive square "
           f"--seed {ctx.seed} --log {ctx.rel(log)}")
    slam = (f"botlab slam {ctx.rel(log)} --mode full --particles {SQUARE_PARTICLES} --log-particles "
            f"--out-log {ctx.rel(out_log)}")
    return [Figure(f"{SQUARE_PARTICLES} particles at the midpoints and turns of the square",
                   save(fig, ctx, "square_particles.png"),
                   "SLAM_PARTICLES after the filter update nearest each side's midpoint and the middle of each "
                   "corner's turn, in a 0.24 m window around the true pose.", f"{rec}; {slam}")]


# ----- the SLAM block diagram ------------------------------------------------------------------

def node_graph(ctx: Context, seconds: float = 3.0) -> dict[str, dict[str, set[str]]]:
    """Which channels each node of the exploration stack publishes and subscribes to, found by
    running the stack (``build_mission``) for ``seconds`` with each node's publish watched."""
    mission = build_mission(ctx.config, load_world("maze"), ctx.seed, out_dir=None)
    graph: dict[str, dict[str, Any]] = {}
    for node in mission.runner.nodes:
        pub: set[str] = set()
        graph[node.name] = {"pub": pub, "sub": set(node.subscribed_channels)}

        def watched(channel, msg, publish=node.publish, pub=pub):
            pub.add(channel)
            publish(channel, msg)

        node.publish = watched  # type: ignore[method-assign]  # a tap on what each node publishes
    mission.runner.run_for(seconds)
    mission.runner.stop()
    graph["slam"]["stages"] = _slam_stages(mission.slam.slam)
    return graph


def _slam_stages(slam) -> list[str]:
    """The SLAM core's parts, named by their classes and modules."""
    pf = slam.filter
    parts = [("moving laser scan", "botlab.slam.moving_laser_scan"),
             (type(pf.action).__name__, type(pf.action).__module__),
             (type(pf.sensor).__name__, type(pf.sensor).__module__),
             (type(pf).__name__, type(pf).__module__),
             (type(slam.mapping).__name__, type(slam.mapping).__module__)]
    return [f"{name}\n({module.rsplit('.', 1)[-1]})" for name, module in parts]


def _box(ax, x, y, w, h, text, colour, size=9):
    ax.add_patch(FancyBboxPatch((x - w / 2, y - h / 2), w, h, boxstyle="round,pad=0.02", fc=colour, ec="k"))
    ax.text(x, y, text, ha="center", va="center", fontsize=size)


def _arrow(ax, a, b, colour="k", rad=0.0, lw=1.2):
    ax.add_patch(FancyArrowPatch(a, b, arrowstyle="-|>", mutation_scale=12, color=colour,
                                 connectionstyle=f"arc3,rad={rad}", lw=lw))


def _label(ax, x, y, text, colour, ha="center"):
    ax.text(x, y, text, ha=ha, va="center", fontsize=8, color=colour, bbox={"fc": "white", "ec": "none", "pad": 0.5})


def block_diagram(ctx: Context) -> list[Item]:
    """The SLAM node and the channels around it, from the running stack; its core's stages inside."""
    g = node_graph(ctx)
    slam = g["slam"]
    # publisher -> the channels of it that SLAM reads; reader -> the channels of SLAM's it reads
    sources: dict[str, list[str]] = {}
    for c in sorted(slam["sub"]):
        for n in sorted(n for n, e in g.items() if c in e["pub"] and n != "slam") or ["(a log)"]:
            sources.setdefault(n, []).append(c)
    readers: dict[str, list[str]] = {}
    for c in sorted(slam["pub"]):
        for n in sorted(n for n, e in g.items() if c in e["sub"] and n != "slam") or ["(GUI, logs)"]:
            readers.setdefault(n, []).append(c)
    fig, ax = new_figure(size=(14, 7))
    ax.set_xlim(0, 14)
    ax.set_ylim(0, 7)
    ax.axis("off")
    _box(ax, 7, 3.5, 6.0, 4.8, "", "#eef3fb")
    ax.text(7, 5.6, "slam node (botlab.slam.slam_node)", ha="center", fontsize=10, weight="bold")
    # the core's stages: (x, y) centres of 1.6 x 0.8 boxes
    at = {"scan": (5.2, 4.4), "action": (5.2, 2.6), "sensor": (7.0, 4.4), "filter": (8.8, 3.5), "mapping": (7.0, 1.6)}
    for key, text in zip(at, slam["stages"]):
        _box(ax, *at[key], 1.6, 0.8, text, "white", 8)
    (sx, sy), (ax_, ay), (nx, ny), (fx, fy), (mx, my) = at.values()
    _arrow(ax, (sx + 0.8, sy), (nx - 0.8, ny))                   # rays in the robot frame
    _arrow(ax, (nx + 0.8, ny), (fx - 0.4, fy + 0.4))             # likelihood of each particle
    _arrow(ax, (ax_ + 0.8, ay), (fx - 0.4, fy - 0.4))            # sampled motion
    _arrow(ax, (fx, fy - 0.4), (mx + 0.8, my))                   # the estimate maps the scan
    _label(ax, fx - 0.3, 2.3, "pose", "k")
    _arrow(ax, (nx, my + 0.4), (nx, ny - 0.4), "tab:gray")       # the map builds the likelihood field
    _label(ax, nx + 0.1, 3.0, "map", "tab:gray", ha="left")
    _arrow(ax, (ax_, ay + 0.4), (sx, sy - 0.4), "tab:gray")      # odometry places each ray
    _label(ax, ax_ + 0.1, 3.5, "odometry per ray", "tab:gray", ha="left")
    for i, (node, chans) in enumerate(sources.items()):
        y = 3.5 + (len(sources) - 1) * 0.6 - i * 1.2
        _box(ax, 1.4, y, 2.0, 0.8, node, "#f7f1e1")
        for c in chans:
            dest = (sx - 0.8, sy) if c == channels.LIDAR else (ax_ - 0.8, ay)
            _arrow(ax, (2.4, y), dest, "tab:blue")
            _label(ax, 3.3, y + (dest[1] - y) * 0.45, c, "tab:blue")
    top = 3.5 + (len(readers) - 1) * 0.65
    for i, (node, chans) in enumerate(readers.items()):
        y = top - i * 1.3
        _box(ax, 12.7, y, 2.0, 0.8, node, "#e6f4ea")
        src = (mx + 0.8, my) if chans == [channels.SLAM_MAP] else (fx + 0.8, fy)
        _arrow(ax, src, (11.7, y), "tab:green")
        _label(ax, 10.9, src[1] + (y - src[1]) * 0.75, "\n".join(chans), "tab:green")
    ax.set_title("SLAM block diagram: the slam node's channels, found by running the exploration stack", fontsize=11)
    rows = [[n, ", ".join(sorted(e["sub"])), ", ".join(sorted(e["pub"]))] for n, e in sorted(g.items())]
    return [
        Figure("SLAM block diagram", save(fig, ctx, "slam_block_diagram.png"),
               "Drawn from the running stack: each node's subscriptions and what it published during 3 simulated "
               "seconds of an exploration run; inside the slam node, the classes of its core.",
               "botlab report (botlab.report.perception.node_graph)"),
        Table("Nodes and channels of the exploration stack", ["node", "subscribes", "publishes"], rows,
              "From the same run as the block diagram.", "botlab report (botlab.report.perception.node_graph)"),
    ]


STEPS = (("obstacle arena SLAM", arena_slam), ("particle-filter timing", pf_timing),
         ("particles around the square", particles_square), ("SLAM block diagram", block_diagram))
