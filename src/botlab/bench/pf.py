"""``botlab bench pf``: one full particle-filter update (resampling + action model + sensor model
+ estimate) on a 200 x 200 map with a 290-ray scan, for 100 to 100000 particles, and the most
particles that fit in 100 ms (10 Hz).

Peer, measured in the same run where installed: the ``amcl`` package (Python bindings of nav2's
AMCL core, likelihood-field laser model) on the same map, scan and particle count (its
``min_particles = max_particles``, so KLD sampling keeps the count fixed; ``max_beams`` = the
scan's 290 rays, no more: it loops forever when asked for more beams than the scan has).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from botlab.bench.common import figure, timings
from botlab.config import Config
from botlab.slam.action_model import ActionModel
from botlab.slam.moving_laser_scan import LidarScan, moving_laser_scan
from botlab.slam.particle_filter import PARALLEL_MIN_PARTICLES, ParticleFilter
from botlab.slam.synthetic import arena_grid, scan_msg

COUNTS = (100, 300, 500, 1000, 3000, 10000, 30000, 100000)
PEER_MAX = 3000  # amcl needs ~40 ms per 1000 particles: measured up to here
BUDGET_S = 0.1
POSE = (0.1, 0.2, 0.3)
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


def _amcl_update(config: Config, n: int, grid, scan: LidarScan) -> Callable[[], object] | None:
    try:
        import amcl
    except ImportError:
        return None
    s = config.slam
    ros = np.where(grid.cells > 0, 100, np.where(grid.cells < 0, 0, -1)).astype(int)
    agrid = amcl.create_occupancy_grid_from_list(ros.tolist(), grid.meters_per_cell, grid.origin_x, grid.origin_y)
    loc = amcl.AMCL(n, n, s.alpha_slow, s.alpha_fast, amcl.MotionParameters(0.05, 0.05, 0.05, 0.05, 0.05),
                    amcl.LaserParameters(s.z_hit, 0.0, 0.0, s.z_rand, s.sigma_hit, 0.1, 0.05, int(scan.ranges.size)),
                    "differential")
    loc.set_map(agrid)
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


def run(config: Config, quick: bool = False) -> list[dict]:
    import numba

    grid, scan, body, motions = _setup(config)
    figures = []
    times: dict[int, float] = {}
    peer_times: dict[int, float] = {}
    for n in COUNTS:
        fn = _botlab_update(config, n, grid, body, motions)
        samples = timings(fn, _repeats(fn, quick))
        times[n] = float(np.median(samples))
        peers = {}
        peer_fn = _amcl_update(config, n, grid, scan) if n <= PEER_MAX else None
        if peer_fn is not None:
            ps = timings(peer_fn, 3 if quick else 7)
            peer_times[n] = float(np.median(ps))
            peers[PEER] = figure(f"{PEER} update, {n} particles", ps, "ms", scale=1e3,
                                 params={"particles": n, "beams": int(scan.ranges.size)})
        fig = figure(f"pf update, {n} particles", samples, "ms", scale=1e3, peers=peers,
                     params={"particles": n, "rays": int(scan.ranges.size), "map": "200x200 @ 0.05 m",
                             "threads": numba.get_num_threads() if n >= PARALLEL_MIN_PARTICLES else 1})
        if n in peer_times:
            fig["speedup_vs_peer"] = peer_times[n] / times[n]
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
    return figures
