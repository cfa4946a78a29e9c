"""Global localization mission: the robot is put somewhere in a known map without being told
where; SLAM (localization-only, particles over all free space) runs while the robot stands
1.5 s, turns in place and then wanders on its lidar, until SLAM says the estimate can be
trusted (a converged cloud that an exhaustive search of the map finds to be the one place that
fits, :mod:`botlab.slam.global_localization`)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterable

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.messages import channels
from botlab.geometry import wrap_angle
from botlab.missions.explore import TruthMonitor
from botlab.planning.wander_node import WanderNode
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.sim.sim_node import SimNode
from botlab.sim.world import World
from botlab.maps.grid import OccupancyGrid
from botlab.slam.slam import Slam
from botlab.slam.slam_node import SlamNode


def known_map(world: World) -> OccupancyGrid:
    """The map the robot is given: the world as a robot that drove all of it would have mapped
    it (the free space reachable from the start, free -127, and the walls around it, +127)."""
    return world.to_occupancy_grid(visible_only=True)


def random_start(world: World, radius: float, rng: np.random.Generator, margin: float = 0.05) -> tuple[float, float, float]:
    """A uniform random pose among the cells reachable from the world's start at least
    ``radius + margin`` from any wall, with a uniform heading."""
    ok = world.reachable(radius=radius) & (world.distance_grid >= radius + margin)
    ys, xs = np.nonzero(ok)
    i = int(rng.integers(len(xs)))
    x, y = world.cell_to_world(xs[i], ys[i])
    return float(x), float(y), float(rng.uniform(-math.pi, math.pi))


class ClaimWatch(Node):
    """How far off the estimate was when the mission said it was sure, and afterwards."""

    name = "claim_watch"

    def __init__(self, truth: TruthMonitor, driver: WanderNode) -> None:
        super().__init__()
        self.truth, self.driver = truth, driver
        self.claims_while_wrong = 0
        self.worst_claim_error = 0.0
        self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, self.on_pose)

    def on_pose(self, m: msgs.pose_xyt_t) -> None:
        if not self.driver.sure or self.truth.true_pose is None:
            return
        err = math.hypot(m.x - self.truth.true_pose[0], m.y - self.truth.true_pose[1])
        self.worst_claim_error = max(self.worst_claim_error, err)
        self.claims_while_wrong += err > 0.3


def run_localization(config: Config, world: World, seed: int, time_limit_s: float = 60.0,
                     grid: OccupancyGrid | None = None, observers: Iterable[Node] = ()) -> dict:
    """One global localization run from a seeded random pose; the summary as a dict.
    ``observers`` are extra nodes run beside the mission (to record what it publishes)."""
    rng = np.random.default_rng(seed)
    start = random_start(world, config.robot.radius, rng)
    world = world.with_start(*start)
    grid = grid if grid is not None else known_map(world)
    sim = SimNode(config, world, seed=seed)
    slam = SlamNode(config, mode="localization-only", map=grid,
                    num_particles=config.slam.global_particles, global_localization=True)
    driver = WanderNode(config)
    truth = TruthMonitor()
    watch = ClaimWatch(truth, driver)
    runner = LockstepRunner([sim, slam, driver, truth, watch, *observers])
    wall0 = time.perf_counter()
    done_at: list[int] = []

    def finished() -> bool:
        if driver.sure and not done_at:
            done_at.append(runner.utime)
        return bool(done_at) and runner.utime - done_at[0] > 1e6  # a second to come to rest

    runner.run_for(time_limit_s, stop=finished)
    runner.stop()
    wall = time.perf_counter() - wall0
    tp, sp = truth.true_pose, truth.slam_pose
    err = math.hypot(sp[0] - tp[0], sp[1] - tp[1]) if sp and tp else math.inf
    herr = abs(wrap_angle(sp[2] - tp[2])) if sp and tp else math.inf
    converged = driver.sure
    assert isinstance(slam.slam, Slam)  # localization-only runs the particle filter
    checks = slam.slam.checks
    return {
        "world": world.name, "seed": seed, "start": [round(v, 3) for v in start],
        "converged": converged,
        "time_to_converge_s": round(driver.sure_utime / 1e6, 2) if driver.sure_utime is not None else None,
        "final_error_m": round(err, 4), "final_heading_error_deg": round(math.degrees(herr), 2),
        "claims_while_wrong": watch.claims_while_wrong, "pose_searches": checks,
        "worst_claim_error_m": round(watch.worst_claim_error, 4),
        "collisions": int(sim.sim.collisions), "sim_seconds": round(runner.utime / 1e6, 2),
        "wall_seconds": round(wall, 2), "particles": config.slam.global_particles,
        "success": bool(converged and err <= 0.05 and math.degrees(herr) <= 5.0
                        and watch.claims_while_wrong == 0),
    }
