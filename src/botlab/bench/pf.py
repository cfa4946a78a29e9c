"""``botlab bench pf``: one full particle-filter update (resampling + action model + sensor model
+ estimate) on a 200 x 200 map with a 290-ray scan, for 100 to 100000 particles, and the most
particles that fit in 100 ms (10 Hz); then the localization error on a recorded drive.

Peer, measured in the same run where installed: the ``amcl`` package (Python bindings of nav2's
AMCL core) on the same map, scan and particle count. The package reaches only nav2's beam model
(``nav2_amcl::BeamModel``), not its likelihood field. Its ``min_particles = max_particles``, so
KLD sampling keeps the count fixed, and ``max_beams`` = the scan's 290 rays, no more: it loops
forever when asked for more beams than the scan has. The peer is timed at every count up to
100000 (up to 3000 quick; once from 30000, where one of its updates takes seconds). botlab is
timed with numba's default threads and again on one thread (the peer's core is
single-threaded): ``speedup_vs_peer`` and ``speedup_vs_peer_single_thread`` are the peer's
median over ours, from this run.

Localization error: the simulated MBot drives the obstacle arena's tour (``botlab sim --world
obstacle_arena --drive tour``), recorded; botlab replays it in localization-only mode on the
world's known map from the known start (``botlab slam LOG --mode localization-only --map MAP``,
1000 particles, 100 quick), and the peer gets the same scans, map, odometry, start and particle
count with nav2's default beam-model parameters (60 beams). Both are scored by the RMS position
and heading error against TRUE_POSE, each pose at its scan's last ray.
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.bench.common import figure, peer, timings
from botlab.config import Config
from botlab.messages import channels
from botlab.runtime.lcmlog import read_events
from botlab.slam.action_model import ActionModel
from botlab.slam.moving_laser_scan import (
    LidarScan,
    interpolate_poses,
    moving_laser_scan,
)
from botlab.maps.grid import OccupancyGrid
from botlab.slam.particle_filter import ParticleFilter
from botlab.slam.pose_error import pose_errors, rms
from botlab.slam.synthetic import arena_grid, scan_msg

COUNTS = (100, 300, 500, 1000, 3000, 10000, 30000, 100000)
PEER_MAX_QUICK = 3000  # amcl needs ~40 ms per 1000 particles: a quick run times it up to here
NAV2_BEAMS = 60       # nav2 amcl's default max_beams
BUDGET_S = 0.1
POSE = (-0.2, 0.0, 0.3)
PEER = "amcl (nav2 AMCL core)"


def _setup(config: Config):
    grid = arena_grid()
    msg = scan_msg(grid, POSE, num_rays=290, noise=0.005, rng=np.random.default_rng(1))
    scan = LidarScan.from_msg(msg)
    body = moving_laser_scan(scan, [scan.end_time], [(0.0, 0.0, 0.0)], frame_pose=(0.0, 0.0, 0.0))
    am = ActionModel.from_config(config.slam)
    motions = (am.motion((0, 0, 0), (0.02, 0.0, 0.02)), am.motion((0, 0, 0), (-0.02, 0.0, -0.02)))
    return grid, scan, body, motions


def _botlab_update(config: Config, n: int, grid, body, motions) -> Callable[[], object]:
    pf = ParticleFilter.from_config(config.slam, num_particles=n, seed=0)
    pf.sensor.set_map(grid)
    pf.initialize(POSE, sigma_xy=0.05, sigma_theta=0.05)
    step = [0]

    def update():
        step[0] += 1
        return pf.update(motions[step[0] % 2], pf.sensor.rays(body))

    return update


def _amcl_grid(amcl, grid: OccupancyGrid):
    """The map as a ROS occupancy grid (100 occupied, 0 free, -1 unknown) for the peer."""
    ros = np.where(grid.cells > 0, 100, np.where(grid.cells < 0, 0, -1)).astype(int)
    return amcl.create_occupancy_grid_from_list(ros.tolist(), grid.meters_per_cell, grid.origin_x, grid.origin_y)


def _amcl_update(config: Config, n: int, grid, scan: LidarScan) -> Callable[[], object] | None:
    amcl = peer("amcl")
    if amcl is None:
        return None
    s = config.slam
    loc = amcl.AMCL(n, n, s.alpha_slow, s.alpha_fast, amcl.MotionParameters(0.05, 0.05, 0.05, 0.05, 0.05),
                    amcl.LaserParameters(s.z_hit, 0.0, 0.0, s.z_rand, s.sigma_hit, 0.1, 0.05, int(scan.ranges.size)),
                    "differential")
    loc.set_map(_amcl_grid(amcl, grid))
    loc.set_laser_pose(amcl.Vector3D(0.0, 0.0, 0.0))
    loc.set_initial_pose(amcl.Vector3D(*POSE), amcl.create_diagonal_covariance(0.0025, 0.0025, 0.0025))
    ascan = amcl.create_laser_scan_from_list(
        [[float(r), float(a)] for r, a in zip(scan.ranges, scan.angles)], 12.0)
    step = [0]

    def update():
        step[0] += 1
        loc.update(ascan, amcl.Vector3D(0.02 * (step[0] % 2), 0.0, 0.02 * (step[0] % 2)))

    return update


def _repeats(fn: Callable[[], object], quick: bool) -> int:
    t0 = time.perf_counter()
    fn()
    dt = time.perf_counter() - t0
    budget = 0.3 if quick else 1.5
    return int(min(300 if not quick else 30, max(5, budget / max(dt, 1e-6))))


def _most_within(make: Callable[[int], Callable[[], object]], n_ref: int, t_ref: float,
                 quick: bool) -> tuple[int, float]:
    """The largest particle count whose median update takes at most ``BUDGET_S``, searched from
    a linear guess; returns (count, its median seconds)."""
    n = max(100, int(n_ref * BUDGET_S / t_ref))
    best = (0, 0.0)
    for _ in range(3 if quick else 5):
        fn = make(n)
        t = float(np.median(timings(fn, 3 if quick else 7)))
        if t <= BUDGET_S and n > best[0]:
            best = (n, t)
        n = max(100, int(n * (BUDGET_S / t) * (0.995 if t > BUDGET_S else 1.0)))
        if best[0] and abs(n - best[0]) / best[0] < 0.01:
            break
    return best


def _single_thread(fn: Callable[[], object], repeats: int) -> np.ndarray:
    """``timings`` of ``fn`` with numba on one thread (restored after)."""
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        return timings(fn, repeats)
    finally:
        numba.set_num_threads(threads)


def run(config: Config, quick: bool = False) -> list[dict]:
    import numba

    grid, scan, body, motions = _setup(config)
    figures = []
    times: dict[int, float] = {}
    peer_times: dict[int, float] = {}
    for n in COUNTS:
        fn = _botlab_update(config, n, grid, body, motions)
        repeats = _repeats(fn, quick)
        samples = timings(fn, repeats)
        times[n] = float(np.median(samples))
        threaded = 0 < config.slam.parallel_min_particles <= n
        single = _single_thread(fn, repeats) if threaded else samples
        peers = {}
        peer_fn = _amcl_update(config, n, grid, scan) if not quick or n <= PEER_MAX_QUICK else None
        if peer_fn is not None:
            # one update of the peer takes seconds from 30000 particles (47 s at 100000): timed once
            ps = timings(peer_fn, 1, warmup=0) if n >= 30000 else timings(peer_fn, 3 if quick or n >= 10000 else 7)
            peer_times[n] = float(np.median(ps))
            peers[PEER] = figure(f"{PEER} update, {n} particles", ps, "ms", scale=1e3,
                                 params={"particles": n, "beams": int(scan.ranges.size)})
        fig = figure(f"pf update, {n} particles", samples, "ms", scale=1e3, peers=peers,
                     params={"particles": n, "rays": int(scan.ranges.size), "map": "200x200 @ 0.05 m",
                             "threads": numba.get_num_threads() if threaded else 1},
                     single_thread_median_ms=float(np.median(single)) * 1e3)
        if n in peer_times:
            fig["speedup_vs_peer"] = peer_times[n] / times[n]
            fig["speedup_vs_peer_single_thread"] = peer_times[n] / float(np.median(single))
        figures.append(fig)
    big = max(times)
    n_max, t_max = _most_within(lambda n: _botlab_update(config, n, grid, body, motions), big, times[big], quick)
    peers = {}
    if peer_times:
        pbig = max(peer_times)
        pn, pt = _most_within(lambda n: _amcl_update(config, n, grid, scan), pbig, peer_times[pbig], True)
        peers[PEER] = figure("amcl particles within 100 ms", [pn], "particles",
                             params={"median_ms_at_that_count": pt * 1e3})
    figures.append(figure("pf particles within 100 ms (10 Hz)", [n_max], "particles", peers=peers,
                          params={"median_ms_at_that_count": t_max * 1e3,
                                  "threads": numba.get_num_threads()}))
    return figures + localization_error(config, quick)


# ----- localization error on a recorded drive -------------------------------------------------

def _read_drive(log: Path):
    """The log's odometry and true poses (utime, x, y, theta rows) and its lidar scans."""
    odo, true, scans = [], [], []
    for ev in read_events(log):
        if ev.channel == channels.ODOMETRY:
            m = msgs.odometry_t.decode(ev.data)
            odo.append((m.utime, m.x, m.y, m.theta))
        elif ev.channel == channels.TRUE_POSE:
            m = msgs.pose_xyt_t.decode(ev.data)
            true.append((m.utime, m.x, m.y, m.theta))
        elif ev.channel == channels.LIDAR:
            scans.append(LidarScan.from_msg(msgs.lidar_t.decode(ev.data)))
    return np.array(odo, dtype=float), np.array(true, dtype=float), scans


def _amcl_track(config: Config, odo: np.ndarray, scans: list[LidarScan], grid: OccupancyGrid, n: int, beams: int):
    """The peer on the recorded drive (its odometry rows and scans): each scan's valid rays (longer than slam.min_laser_distance,
    shorter than the lidar's maximum) with the odometry at the scan's last ray, nav2's default
    beam model and motion noise, ``beams`` beams (no more than the fewest any scan has).
    Returns (scan times us, estimated poses, wall seconds, beams used)."""
    import amcl

    lo, hi = config.slam.min_laser_distance, config.lidar.max_range
    rays = [(s.end_time, s.ranges[(s.ranges > lo) & (s.ranges < hi)], s.angles[(s.ranges > lo) & (s.ranges < hi)])
            for s in scans]
    beams = min(beams, *(r.size for _, r, _ in rays))
    # nav2's defaults: z_hit 0.5, z_short 0.05, z_max 0.05, z_rand 0.5, sigma_hit 0.2, lambda_short 0.1,
    # alpha1-5 0.2, recovery alphas 0 (no random particles)
    loc = amcl.AMCL(n, n, 0.0, 0.0, amcl.MotionParameters(0.2, 0.2, 0.2, 0.2, 0.2),
                    amcl.LaserParameters(0.5, 0.05, 0.05, 0.5, 0.2, 0.1, 0.05, beams), "differential")
    loc.set_map(_amcl_grid(amcl, grid))
    loc.set_laser_pose(amcl.Vector3D(config.robot.lidar_offset_x, 0.0, 0.0))
    s = config.slam
    loc.set_initial_pose(amcl.Vector3D(s.start_x, s.start_y, s.start_theta),
                         amcl.create_diagonal_covariance(1e-4, 1e-4, 1e-4))
    at = interpolate_poses([t for t, _, _ in rays], odo[:, 0], odo[:, 1:])
    est = np.empty((len(rays), 3))
    wall0 = time.perf_counter()
    for k, ((_, r, a), o) in enumerate(zip(rays, at)):
        loc.update(amcl.create_laser_scan_from_list(np.column_stack([r, a]).tolist(), hi),
                   amcl.Vector3D(float(o[0]), float(o[1]), float(o[2])))
        p = loc.pose
        est[k] = (p.x, p.y, p.theta)
    return np.array([t for t, _, _ in rays], dtype=np.int64), est, time.perf_counter() - wall0, beams


def localization_error(config: Config, quick: bool) -> list[dict]:
    """RMS localization error of botlab and of the peer on one recorded drive, same particles."""
    from botlab.slam.replay import slam_on_log
    from botlab.missions.drive import record_tour
    from botlab.missions.localize import known_map
    from botlab.sim.worlds import load_world

    n = 100 if quick else 1000
    world = load_world("obstacle_arena")
    grid = known_map(world)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "obstacle_arena.log"
        record_tour(config, world, 1, log, seed=config.sim.seed)
        ours = slam_on_log(config, log, out_map=Path(tmp) / "loc.map", out_log=Path(tmp) / "loc.log",
                           mode="localization-only", grid=grid, num_particles=n)
        odo, true, scans = _read_drive(log)
        peers_xy, peers_th = {}, {}
        peer_beams = [NAV2_BEAMS] if peer("amcl") else []
        for beams in peer_beams:
            t, est, wall, used = _amcl_track(config, odo, scans, grid, n, beams)
            _, e_xy, e_th = pose_errors(t, est, true[:, 0], true[:, 1:])
            name = f"{PEER}, {used} beams (nav2 default)"
            params = {"particles": n, "beams": used, "scans": len(t), "wall_s": round(wall, 2)}
            peers_xy[name] = figure(f"{name}: RMS position error", [rms(e_xy)], "m", params=params)
            peers_th[name] = figure(f"{name}: RMS heading error", [math.degrees(rms(e_th))], "deg", params=params)
    params = {"particles": n, "world": "obstacle_arena", "laps": 1, "scans": ours["scans"],
              "map": "the world's known map, 0.025 m cells", "rays": "every ray (slam.ray_stride 1)",
              "wall_s": round(ours["wall_s"], 2)}
    figs = [figure(f"pf localization on a recorded drive, {n} particles: RMS position error",
                   [ours["slam_rms_position_m"]], "m", params=params, peers=peers_xy,
                   odometry_rms_position_m=ours["odometry_rms_position_m"]),
            figure(f"pf localization on a recorded drive, {n} particles: RMS heading error",
                   [ours["slam_rms_heading_deg"]], "deg", params=params, peers=peers_th,
                   odometry_rms_heading_deg=ours["odometry_rms_heading_deg"])]
    for f in figs:
        f["no_worse_than_peers"] = all(f["median"] <= p["median"] for p in f["peers"].values())
    return figs
