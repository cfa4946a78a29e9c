"""A CARMEN dataset like the classic ones, made from a drive of the simulated MBot.

The classic 2D SLAM datasets (Intel Research Lab, ACES, MIT CSAIL, Freiburg) were recorded
with a SICK LMS: 181 beams over the front 180 deg at 1 deg, about 5 scans a second, ranges
with about 5 mm of noise, and published as CARMEN logs whose ``FLASER`` lines carry the
corrected laser pose beside the raw odometry. This makes such a file from botlab's simulator:
the MBot (motors, wheel slip, encoders, the firmware's odometry) follows a world's tour
under the motion controller, steering on its true pose as a driver would; the
laser is a noise-added SICK-like scanner cast against the world from the true pose at each
scan (it sweeps in ~13 ms, so a scan is one pose) with the LMS's 5 mm range noise; ``FLASER`` carries the true pose as the
corrected pose, ``ODOM`` lines the firmware's odometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.bridges.carmen import CarmenWriter, flaser_angles
from botlab.config import Config
from botlab.control.motion_controller import Phase
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.errors import BotlabError
from botlab.messages import channels, pose_msg
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.sim.lidar import cast_rays
from botlab.sim.sim_node import SimNode
from botlab.sim.world import World, polygon_world
from botlab.sim.worlds import load_world


@dataclass(frozen=True)
class Sick:
    """A SICK LMS-like front laser."""

    beams: int = 181             # over 180 deg, so 1 deg apart (CARMEN's FLASER convention)
    rate_hz: float = 5.0         # scans per second
    max_range: float = 50.0      # m; farther reads as no return
    range_sigma: float = 0.005   # m, Gaussian range noise (an LMS 200's 1-sigma)
    dropout: float = 0.005       # probability that a beam reads no return


def office() -> World:
    """A 7 m x 5 m room with a thin partition, a table and a cupboard, and a tour round the table
    (waypoints, m), starting in the south-west corner facing east. Every wall face lies inside a cell of the default 5 cm SLAM grid (origin
    -5, -5), not on a cell edge, where range noise would split its hits between two cells."""
    outline = [(-3.5, -2.5), (3.5, -2.5), (3.5, 2.5), (-3.5, 2.5)]  # inner faces at +-3.475, +-2.475
    boxes = ((-0.575, -0.375, 0.575, 0.375),   # a table in the middle
             (-3.5, 0.925, -1.8, 0.95),        # a 2.5 cm partition from the west wall
             (2.425, -2.5, 3.5, -1.625))       # a cupboard in the south-east corner
    tour = ((-2.4, -1.5), (1.6, -1.5), (2.4, -0.6), (2.4, 1.6), (-1.2, 1.6), (-1.3, 0.3), (-2.4, 0.2),
            (-2.4, -1.5))
    return polygon_world(outline, "office", boxes=boxes, start=(-2.4, -1.5, 0.0), tour=tour)


def load_dataset_world(spec: str) -> World:
    """``office`` (above) or any world :func:`botlab.sim.worlds.load_world` reads; it needs a tour."""
    world = office() if spec == "office" else load_world(spec)
    if len(world.tour) < 2:
        raise BotlabError(f"world {spec!r} has no tour to drive (the built-in worlds and 'office' have one)")
    return world


class _Recorder(Node):
    """Keeps the TRUE_POSE and ODOMETRY streams in memory."""

    name = "recorder"

    def __init__(self) -> None:
        super().__init__()
        self.true: list[tuple[int, float, float, float]] = []
        self.odom: list[tuple[int, float, float, float]] = []
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, lambda m: self.true.append((m.utime, m.x, m.y, m.theta)))
        self.subscribe(channels.ODOMETRY, msgs.odometry_t, lambda m: self.odom.append((m.utime, m.x, m.y, m.theta)))


def _path(points, utime: int) -> msgs.robot_path_t:
    m = msgs.robot_path_t()
    m.utime = utime
    m.path_length = len(points)
    m.path = []
    for i, (x, y) in enumerate(points):
        nx, ny = points[min(i + 1, len(points) - 1)]
        theta = math.atan2(ny - y, nx - x) if i + 1 < len(points) else m.path[-1].theta
        m.path.append(pose_msg(utime, x, y, theta))
    return m


def drive(config: Config, world: World, laps: int = 2, seed: int = 0,
          time_limit_s: float = 1800.0) -> tuple[np.ndarray, np.ndarray]:
    """Drive the world's tour ``laps`` times from its first waypoint (facing the second) back to
    it; return the TRUE_POSE and ODOMETRY streams as arrays (N, 4) of ``utime, x, y, theta``."""
    tour = list(world.tour)
    if tour[-1] != tour[0]:
        tour.append(tour[0])
    start = tour[0]
    heading = math.atan2(tour[1][1] - start[1], tour[1][0] - start[0])
    config = config.replace(motion_controller={"pose_source": "TRUE_POSE"})
    sim = SimNode(config, world.with_start(start[0], start[1], heading), seed)
    mc, rec = MotionControllerNode(config), _Recorder()
    runner = LockstepRunner([sim, mc, rec])
    points = tour[1:] * laps
    # Stand still first while the firmware averages the gyro's bias (odometry.gyro_bias_samples).
    settle_s = 2.0 * config.odometry.gyro_bias_samples / config.sim.firmware_rate_hz
    runner.call_at(round(settle_s * 1e6), lambda t: mc.publish(channels.CONTROLLER_PATH, _path(points, t)))
    runner.run_for(settle_s + 0.5)
    runner.run_for(time_limit_s, stop=lambda: mc.phase == Phase.DONE)
    runner.run_for(1.0)  # stand still a moment at the end, as a recording does
    runner.stop()
    if mc.phase != Phase.DONE:
        raise BotlabError(f"the simulated drive did not finish its path in {time_limit_s:g} s")
    if not rec.true:
        raise BotlabError("the simulated drive produced no poses")
    return np.array(rec.true, float), np.array(rec.odom, float)


def _interp(track: np.ndarray, t: np.ndarray) -> np.ndarray:
    x = np.interp(t, track[:, 0], track[:, 1])
    y = np.interp(t, track[:, 0], track[:, 2])
    th = np.interp(t, track[:, 0], np.unwrap(track[:, 3]))
    return np.column_stack([x, y, np.angle(np.exp(1j * th))])


def write_dataset(path: str | Path, world: World, true: np.ndarray, odom: np.ndarray,
                  laser: Sick = Sick(), odom_rate_hz: float = 20.0, seed: int = 0,
                  epoch_s: float = 1_200_000_000.0) -> dict:
    """Write the CARMEN file of a drive: ODOM at ``odom_rate_hz``, FLASER at ``laser.rate_hz``
    with the true pose as the corrected laser pose. Times start at ``epoch_s`` (s)."""
    rng = np.random.default_rng(seed)
    t0, t1 = max(true[0, 0], odom[0, 0]), min(true[-1, 0], odom[-1, 0])
    angles = flaser_angles(laser.beams)
    t_odom = np.arange(t0, t1, 1e6 / odom_rate_hz)
    t_scan = np.arange(t0 + 0.5e6 / laser.rate_hz, t1, 1e6 / laser.rate_hz)
    odo_at_odom = _interp(odom, t_odom)
    true_at_scan, odo_at_scan = _interp(true, t_scan), _interp(odom, t_scan)
    secs = lambda us: epoch_s + (us - t0) / 1e6  # noqa: E731
    events = [(t, 0, i) for i, t in enumerate(t_odom)] + [(t, 1, i) for i, t in enumerate(t_scan)]
    with CarmenWriter(path) as w:
        w.param("robot_frontlaser_offset", "0.0")
        w.param("laser_front_laser_resolution", "1.0")
        w.param("robot_front_laser_max", f"{laser.max_range:g}")
        for t, kind, i in sorted(events):
            if kind == 0:
                w.odom(secs(t), odo_at_odom[i])
                continue
            x, y, th = true_at_scan[i]
            d, _ = cast_rays(world, x, y, th + angles, laser.max_range)
            r = d + laser.range_sigma * rng.standard_normal(len(d))
            r[(d < 0) | (rng.random(len(d)) < laser.dropout)] = laser.max_range + 1.0
            w.flaser(secs(t), np.maximum(r, 0.0), true_at_scan[i], odo_at_scan[i])
    travelled = float(np.sum(np.hypot(*np.diff(true[:, 1:3], axis=0).T)))
    return {"file": str(path), "scans": len(t_scan), "odometry": len(t_odom),
            "duration_s": (t1 - t0) / 1e6, "travelled_m": travelled, "world": world.name}


def make_dataset(path: str | Path, config: Config, world: str = "office", laps: int = 2,
                 seed: int = 0, laser: Sick = Sick()) -> dict:
    """Drive ``world``'s tour ``laps`` times and write the CARMEN file; return a summary."""
    if laps < 1:
        raise BotlabError(f"laps must be 1 or more, got {laps}")
    w = load_dataset_world(world)
    true, odom = drive(config, w, laps, seed)
    return {**write_dataset(path, w, true, odom, laser, seed=seed), "laps": laps, "seed": seed}
