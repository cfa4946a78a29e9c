"""``botlab bench pf``: one full particle-filter update (resampling + action model + sensor model
+ estimate) on a 200 x 200 map with a 290-ray scan, for 100 to 100000 particles, beside nav2's
AMCL core on the same map, scan, rays and particle count; the most particles that fit in 100 ms
(10 Hz); then the localization error on a recorded drive.

Like with like: botlab's likelihood field (one table read per ray) against nav2's likelihood
field (``nav2_amcl::LikelihoodFieldModel``, nav2's default laser model), and botlab's end-point
model (a few cell reads per ray) against nav2's beam model (a ray traced cell by cell). nav2
is compiled from the ``amcl`` package's sources (:mod:`botlab.bench.nav2`) and given exactly
the rays botlab scores (those within slam.min/max_laser_distance: ``max_beams`` = their count),
botlab's z_hit, z_rand and sigma_hit (z_short = z_max = 0 for the beam model), the likelihood
field saturating at slam.max_likelihood_distance as botlab's does, min = max particles so that
KLD sampling keeps the count fixed. Beside them, the floor: a bare filter in one compiled
function (:mod:`botlab.bench.bare_pf`) on botlab's own table and rays. nav2's update also resamples with a linear search per
particle, quadratic in the count, so its sensor update alone is timed too
(``nav2 ... sensor update only``).

Clocks: every figure's median is process CPU time per update, its ``wall`` the wall time, and
ratios (``speedup_vs``) are on CPU time: botlab on one thread, as nav2 runs. The thread
figures are wall time (latency is what threads buy): one thread, two threads and the
configuration's own choice (``slam.parallel_min_particles`` and its measured choice), their
samples interleaved so that all three see the same load, the configured filter's first updates
(its measurement of both ways, ``PROBE_UPDATES``) run before its samples.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.bench import nav2
from botlab.bench.common import Timings, figure, peer, timings
from botlab.config import Config
from botlab.messages import channels
from botlab.runtime.lcmlog import read_events
from botlab.slam.action_model import ActionModel, Motion
from botlab.geometry import interpolate_poses
from botlab.slam.moving_laser_scan import moving_laser_scan
from botlab.messages import LidarScan
from botlab.maps.grid import OccupancyGrid
from botlab.slam.particle_filter import PROBE_UPDATES, Cloud, Estimate, ParticleFilter
from botlab.slam.sensor_model import Rays
from botlab.slam.pose_error import pose_errors, rms, rms_degrees
from botlab.slam.synthetic import arena_grid, synthetic_scan

COUNTS = (100, 300, 500, 1000, 3000, 10000, 30000, 100000)
PEER_MAX_QUICK = 3000  # nav2 needs 10-40 ms per 1000 particles: a quick run times it up to here
NAV2_BEAMS = 60       # nav2 amcl's default max_beams
BUDGET_S = 0.1
POSE = (-0.2, 0.0, 0.3)
PEER = "amcl (nav2 AMCL core)"
NAV2_LF, NAV2_BEAM = "nav2 likelihood field", "nav2 beam model"
NAV2_LF_SENSOR = "nav2 likelihood field, sensor update only"
BARE = "bare numba filter"


def _setup(config: Config):
    grid = arena_grid()
    scan = synthetic_scan(grid, POSE, num_rays=290, noise=0.005, rng=np.random.default_rng(1))
    body = moving_laser_scan(scan, [scan.end_time], [(0.0, 0.0, 0.0)], frame_pose=(0.0, 0.0, 0.0))
    am = ActionModel.from_config(config.slam)
    motions = (am.motion((0, 0, 0), (0.02, 0.0, 0.02)), am.motion((0, 0, 0), (-0.02, 0.0, -0.02)))
    return grid, scan, body, motions


@dataclasses.dataclass
class _Update:
    """One update of ``filter`` per call, by the two motions in turn."""

    filter: ParticleFilter
    motions: tuple[Motion, Motion]
    rays: Rays
    step: int = 0

    def __call__(self) -> Estimate:
        self.step += 1
        return self.filter.update(self.motions[self.step % 2], self.rays)


def _botlab_update(config: Config, n: int, grid, body, motions, model: str | None = None,
                   parallel_min: int | None = None) -> _Update:
    """One botlab update of ``n`` particles (``model``: the sensor model, else the config's;
    ``parallel_min``: slam.parallel_min_particles, else the config's)."""
    changes: dict[str, Any] = {k: v for k, v in (("sensor_model", model), ("parallel_min_particles", parallel_min))
                               if v is not None}
    s = dataclasses.replace(config.slam, **changes)
    pf = ParticleFilter.from_config(s, num_particles=n, seed=0)
    pf.sensor.set_map(grid)
    pf.initialize(POSE, sigma_xy=0.05, sigma_theta=0.05)
    return _Update(pf, motions, pf.sensor.rays(body))


def _bare_update(config: Config, n: int, grid, body, motions) -> Callable[[], object]:
    """The bare one-function filter (:mod:`botlab.bench.bare_pf`) on botlab's table and rays."""
    from botlab.bench.bare_pf import bare_update

    pf = _botlab_update(config, n, grid, body, motions, model="likelihood-field", parallel_min=0).filter
    f, rays = pf.sensor.field, pf.sensor.rays(body)
    rng = np.random.default_rng(0)
    cloud = Cloud(*(v + 0.05 * rng.standard_normal(n) for v in POSE))
    w = np.full(n, 1.0 / n)
    out = np.zeros(3)
    ms = [np.array([m.rot1, m.trans, m.rot2, m.std_rot1, m.std_trans, m.std_rot2], float) for m in motions]
    step = [0]

    def update():
        step[0] += 1
        bare_update(cloud, w, rng.standard_normal((3, n)), rng.random(), ms[step[0] % 2], rays, f, out)

    return update


def _amcl_grid(amcl, grid: OccupancyGrid):
    """The map as a ROS occupancy grid (100 occupied, 0 free, -1 unknown) for the peer."""
    ros = np.where(grid.cells > 0, 100, np.where(grid.cells < 0, 0, -1)).astype(int)
    return amcl.create_occupancy_grid_from_list(ros.tolist(), grid.meters_per_cell, grid.origin_x, grid.origin_y)


def _scored_rays(config: Config, scan: LidarScan) -> tuple[np.ndarray, np.ndarray]:
    """The ranges and angles of the scan's rays that botlab scores."""
    s = config.slam
    r = scan.ranges[::s.ray_stride]
    keep = (r >= s.min_laser_distance) & (r <= s.max_laser_distance)
    return r[keep], scan.angles[::s.ray_stride][keep]


def _nav2_update(config: Config, model: int, n: int, grid, scan: LidarScan,
                 sensor_only: bool = False) -> Callable[[], object]:
    s = config.slam
    ranges, angles = _scored_rays(config, scan)
    peer = nav2.Nav2Amcl(model, n, grid, z_hit=s.z_hit, z_short=0.0, z_max=0.0, z_rand=s.z_rand,
                         sigma_hit=s.sigma_hit, max_beams=int(ranges.size), pose=POSE, variance=0.0025,
                         alphas=(0.05,) * 5, alpha_slow=s.alpha_slow, alpha_fast=s.alpha_fast,
                         max_occ_dist=s.max_likelihood_distance)
    step = [0]

    def update():
        step[0] += 1
        d = 0.02 * (step[0] % 2)
        peer.update(ranges, angles, config.lidar.max_range, (d, 0.0, d), sensor_only=sensor_only)

    return update


def _repeats(fn: Callable[[], object], quick: bool, budget: float | None = None, most: int = 300,
             least: int = 7) -> int:
    """Samples for a stable median: as many as fit ``budget`` CPU seconds, ``least`` at least
    (5 quick)."""
    t0 = time.process_time()
    fn()
    dt = time.process_time() - t0
    budget = budget or (0.3 if quick else 1.5)
    return int(min(30 if quick else most, max(5 if quick else least, budget / max(dt, 1e-6))))


def _most_within(make: Callable[[int], Callable[[], object]], n_ref: int, t_ref: float,
                 quick: bool) -> tuple[int, float]:
    """The largest particle count whose median update (wall time: a 10 Hz loop waits for the
    wall clock) takes at most ``BUDGET_S``, searched from a linear guess, with more tries while
    none has fitted (on a loaded machine the first guesses can all run over); returns (count,
    its median seconds)."""
    n = max(100, int(n_ref * BUDGET_S / t_ref))
    best = (0, 0.0)
    tries = 3 if quick else 5
    for k in range(4 * tries):
        if k >= tries and best[0]:
            break
        fn = make(n)
        t = timings(fn, 3 if quick else 7).median_wall
        if t <= BUDGET_S and n > best[0]:
            best = (n, t)
        n = max(100, int(n * (BUDGET_S / t) * (0.995 if t > BUDGET_S else 1.0)))
        if best[0] and abs(n - best[0]) / best[0] < 0.01:
            break
    return best


def _interleaved(fns: Mapping[str, Callable[[], object]], repeats: int) -> dict[str, Timings]:
    """``timings`` of each function, one call of each in turn, so that all see the same load."""
    for fn in fns.values():
        fn()
    out: dict[str, list[Timings]] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            out[k].append(timings(fn, 1, warmup=0))
    return {k: Timings(np.concatenate([t.wall for t in v]), np.concatenate([t.cpu for t in v]))
            for k, v in out.items()}


def _threads_figures(config: Config, n: int, grid, body, motions, quick: bool) -> dict:
    """One thread, two threads and the configuration's choice, interleaved (wall time)."""
    import numba

    threads = min(2, numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # set at run time
    fns = {"1 thread": _botlab_update(config, n, grid, body, motions, parallel_min=0),
           f"{threads} threads": _botlab_update(config, n, grid, body, motions, parallel_min=1),
           "as configured": _botlab_update(config, n, grid, body, motions)}
    fns[f"{threads} threads"].filter.thread_choice = True
    numba.set_num_threads(threads)
    for _ in range(PROBE_UPDATES):  # the configured filter's measurement, before its steady state
        fns["as configured"]()
    got = _interleaved(fns, _repeats(fns["1 thread"], quick, budget=1.0 if quick else 2.0, most=60))
    chosen = fns["as configured"].filter
    out = {k: figure(f"pf update, {n} particles, {k} (wall)", Timings(t.cpu, t.wall), "ms", scale=1e3,
                     params={"particles": n, "threads": k}) for k, t in got.items()}
    # the wall time leads in these figures; the CPU time is kept as "wall" is elsewhere
    for f in out.values():
        f["clock"], f["cpu"] = "wall", f.pop("wall")
    best = min(out.values(), key=lambda f: f["median"])
    return {"figures": out, "configured_threads": chosen.threads_in_use,
            "configured_not_slower_than_one_thread": out["as configured"]["median"] <= 1.05 * out["1 thread"]["median"],
            "two_threads_over_one": out[f"{threads} threads"]["median"] / out["1 thread"]["median"],
            "fastest": best["params"]["threads"]}


def run(config: Config, quick: bool = False) -> list[dict]:
    grid, scan, body, motions = _setup(config)
    lib, why = nav2.load()
    if lib is None:
        print(why)
    rays = len(_botlab_update(config, 1, grid, body, motions).filter.sensor.rays(body))
    params = {"rays": rays, "scan_rays": int(scan.ranges.size), "map": "200x200 @ 0.05 m"}
    figures = []
    times: dict[int, float] = {}
    for n in COUNTS:
        peer_ok = lib is not None and (not quick or n <= PEER_MAX_QUICK)
        row = {}
        for model, peer_specs in (("likelihood-field", ((NAV2_LF, nav2.LIKELIHOOD_FIELD, False),
                                                        (NAV2_LF_SENSOR, nav2.LIKELIHOOD_FIELD, True))),
                                  ("endpoint", ((NAV2_BEAM, nav2.BEAM, False),))):
            fn = _botlab_update(config, n, grid, body, motions, model=model, parallel_min=0)
            ours = timings(fn, _repeats(fn, quick))
            peers = {}
            if model == "likelihood-field":
                bare = _bare_update(config, n, grid, body, motions)
                peers[BARE] = figure(f"{BARE} update, {n} particles", timings(bare, _repeats(bare, quick)), "ms",
                                     scale=1e3, params={"particles": n, "rays": rays})
            for name, kind, sensor_only in peer_specs if peer_ok else ():
                pf_ = _nav2_update(config, kind, n, grid, scan, sensor_only)
                # CPU time of a seconds-long call is steady to a few per cent: 3 samples from 30000
                least = 3 if n >= 30000 else 7
                ps = timings(pf_, _repeats(pf_, quick, budget=1.0 if quick else 6.0, least=least), warmup=0)
                peers[name] = figure(f"{name} update, {n} particles", ps, "ms", scale=1e3,
                                     params={"particles": n, "beams": rays, "sensor_only": sensor_only})
            fig = figure(f"pf update, {n} particles, {model} model, 1 thread", ours, "ms", scale=1e3,
                         peers=peers, params={**params, "particles": n, "model": model, "threads": 1})
            fig["speedup_vs"] = {k: p["median"] / fig["median"] for k, p in peers.items()}
            fig["speedup_vs_wall"] = {k: p["wall"]["median"] / fig["wall"]["median"] for k, p in peers.items()}
            row[model] = fig
        times[n] = row["likelihood-field"]["wall"]["median"] * 1e-3
        if n >= 1000:
            row["likelihood-field"]["threads"] = _threads_figures(config, n, grid, body, motions, quick)
        figures += list(row.values())
    big = max(times)
    n_max, t_max = _most_within(lambda n: _botlab_update(config, n, grid, body, motions), big, times[big], quick)
    peers = {}
    if lib is not None:
        ref = max(n for n in COUNTS if not quick or n <= PEER_MAX_QUICK)
        ref_fig = next(f for f in figures if f["params"]["particles"] == ref and NAV2_LF in f["peers"])
        pn, pt = _most_within(lambda n: _nav2_update(config, nav2.LIKELIHOOD_FIELD, n, grid, scan), ref,
                              ref_fig["peers"][NAV2_LF]["wall"]["median"] * 1e-3, True)
        peers[NAV2_LF] = figure(f"{NAV2_LF}: particles within 100 ms", [pn], "particles",
                                params={"median_ms_at_that_count": pt * 1e3})
    figures.append(figure("pf particles within 100 ms (10 Hz, wall time, as configured)", [n_max], "particles",
                          peers=peers, params={"median_ms_at_that_count": t_max * 1e3}))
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
    from botlab.missions.slam_log import slam_on_log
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
            peers_th[name] = figure(f"{name}: RMS heading error", [rms_degrees(e_th)], "deg", params=params)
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
