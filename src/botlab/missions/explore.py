"""The main job: the simulated MBot explores a world and returns home, in simulated time.

Simulator, SLAM (full), motion controller and exploration run as nodes in one lockstep runner,
exactly the nodes that run as separate processes on a robot. The run is recorded to an LCM log;
the final map is scored against the world's ground truth (:mod:`botlab.missions.scoring`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.fileio import atomic_open
from botlab.messages import channels, lidar_msg
from botlab.missions.scoring import score_map
from botlab.planning.exploration import State
from botlab.maps.picture import map_picture
from botlab.planning.astar import Planner, warm_up as warm_up_planner
from botlab.planning.exploration_node import ExplorationNode
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.recorder import LogRecorder
from botlab.missions.faults import InstalledFaults, Restartable, install_faults
from botlab.sim.sim import Sim
from botlab.sim.sim_node import SimNode
from botlab.sim.world import World
from botlab.messages import LidarScan
from botlab.slam.sensor_model import Rays
from botlab.slam.slam import FULL, GRAPH, Slam
from botlab.slam.slam_node import SlamNode

# What the run's log carries: the lab's channels plus SLAM's and exploration's outputs.
LOG_CHANNELS = (
    *channels.LAB_LOG_CHANNELS, channels.SLAM_POSE, channels.SLAM_MAP, channels.SLAM_STATUS,
    channels.EXPLORATION_STATUS, channels.MBOT_WHEEL_SPEEDS,
)


class TruthMonitor(Node):
    """Distance driven (from ``TRUE_POSE``), the latest true and SLAM poses, and both paths
    (a point every ``PATH_STEP_M``), for the summary and the map picture."""

    name = "truth_monitor"
    PATH_STEP_M = 0.02

    def __init__(self) -> None:
        super().__init__()
        self.distance = 0.0
        self.true_pose: tuple[float, float, float] | None = None
        self.slam_pose: tuple[float, float, float] | None = None
        self.paths: dict[str, list[tuple[float, float]]] = {channels.TRUE_POSE: [], channels.SLAM_POSE: []}
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, self.on_true)
        self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, self.on_slam)

    def _extend(self, channel: str, m: msgs.pose_xyt_t) -> None:
        path = self.paths[channel]
        if not path or math.hypot(m.x - path[-1][0], m.y - path[-1][1]) >= self.PATH_STEP_M:
            path.append((m.x, m.y))

    def on_true(self, m: msgs.pose_xyt_t) -> None:
        if self.true_pose is not None:
            self.distance += math.hypot(m.x - self.true_pose[0], m.y - self.true_pose[1])
        self.true_pose = (m.x, m.y, m.theta)
        self._extend(channels.TRUE_POSE, m)

    def on_slam(self, m: msgs.pose_xyt_t) -> None:
        self.slam_pose = (m.x, m.y, m.theta)
        self._extend(channels.SLAM_POSE, m)


@dataclass
class Mission:
    """The assembled stack of one exploration run."""

    config: Config
    world: World
    runner: LockstepRunner
    sim: SimNode
    slam: SlamNode
    exploration: ExplorationNode
    monitor: TruthMonitor
    out_dir: Path | None
    recorder: LogRecorder | None = None
    history: list[dict] = field(default_factory=list)


def mission_config(config: Config, world: World) -> Config:
    """SLAM starts at the world's start pose, so its map frame is the world's frame."""
    x, y, th = world.start
    return config.replace(slam={"start_x": x, "start_y": y, "start_theta": th})


def exploring_slam_mode(config: Config) -> str:
    """The SLAM that explores: graph SLAM when ``slam.mode = "graph"``, else the lab's particle
    filter in full mode (the other modes need a map or poses given)."""
    return GRAPH if config.slam.mode == GRAPH else FULL


def build_mission(config: Config, world: World, seed: int, out_dir: Path | None = None,
                  record: bool = True) -> Mission:
    """Assemble simulator, SLAM, motion controller and exploration in one lockstep runner."""
    config = mission_config(config, world)
    sim = SimNode(config, world, seed=seed)
    slam = SlamNode(config, mode=exploring_slam_mode(config))
    controller = MotionControllerNode(config)
    exploration = ExplorationNode(config, map_path=out_dir / "map.map" if out_dir else None)
    monitor = TruthMonitor()
    nodes: list[Node] = [sim, slam, controller, exploration, monitor]
    recorder = None
    if out_dir is not None and record:
        recorder = LogRecorder(out_dir / "run.log", LOG_CHANNELS)
        nodes.append(recorder)
    runner = LockstepRunner(nodes)
    return Mission(config, world, runner, sim, slam, exploration, monitor, out_dir, recorder)


def kernel_warm_ups(config: Config, world: World, seed: int) -> dict[str, Callable[[], None]]:
    """Three independent calls that compile (or load) every kernel the mission runs, with the
    types it runs them with (for :func:`botlab.runtime.kernel_cache.precompile`): the simulator
    steps until a lidar turn ends; SLAM maps and localizes in a synthetic room (and scores
    poses alone, as augmented MCL does); exploration's planner plans
    (:func:`botlab.planning.astar.warm_up`)."""
    config = mission_config(config, world)

    def sim() -> None:
        world.disc_is_free(world.start[0], world.start[1], config.robot.radius)
        s = Sim(config, world, seed)
        for _ in range(1000):
            if s.step(0.2, 0.2).scan is not None:
                break

    def slam() -> None:
        core = Slam(config, FULL)
        x, y, theta = world.start
        n, period = 290, 150_000
        angles = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
        ranges = 1.0 + 0.5 * np.abs(np.cos(2 * angles))   # a room of about 2 by 2 m
        core.add_odometry(0, (x, y, theta))
        for k in range(8):
            u = k * period
            core.add_scan(LidarScan.from_msg(lidar_msg(u, ranges, angles, u + np.arange(n) * (period // n))))
            core.add_odometry(u + period, (x + 0.05 * (k + 1), y, theta))
        pf = core.filter
        assert pf is not None  # full mode
        pf.sensor.log_likelihood(pf.x, pf.y, pf.theta, Rays(*(np.zeros(1, np.float32) for _ in range(4))))

    def planning() -> None:
        warm_up_planner(Planner.from_config(config, robot_radius=config.exploration.planning_clearance))

    return {"sim": sim, "slam": slam, "planning": planning}


def install_mission_faults(m: Mission, seed: int) -> InstalledFaults:
    """The faults of ``m.config.faults`` (:func:`botlab.missions.faults.install_faults`), with SLAM,
    the motion controller and exploration restartable."""
    cfg = m.config
    controller = next(n for n in m.runner.nodes if n.name == MotionControllerNode.name)
    restartable = {
        "slam": Restartable(m.slam, lambda: SlamNode(cfg, mode=exploring_slam_mode(cfg)),
                            lambda n: setattr(m, "slam", n)),
        "motion_controller": Restartable(controller, lambda: MotionControllerNode(cfg)),
        "exploration": Restartable(m.exploration, lambda: ExplorationNode(cfg),
                                   lambda n: setattr(m, "exploration", n)),
    }
    return install_faults(m.runner, cfg, seed, m.sim.sim, restartable)


def _finished(m: Mission) -> bool:
    return m.exploration.core.state in (State.COMPLETED_EXPLORATION, State.FAILED_EXPLORATION)


def run_mission(m: Mission, time_limit_s: float, on_progress: Callable[[float], None] | None = None,
                stepper: Callable[[Mission, float], None] | None = None) -> dict:
    """Run until exploration completes or fails, or ``time_limit_s`` simulated seconds pass;
    return the summary. ``stepper(mission, seconds)`` advances the runner (default: as fast as
    possible; the GUI passes a paced one)."""
    wall0 = time.perf_counter()
    step = stepper or (lambda mission, s: mission.runner.run_for(s, stop=lambda: _finished(mission)))
    sim_s = 0.0
    chunk = 1.0
    while sim_s < time_limit_s and not _finished(m):
        step(m, min(chunk, time_limit_s - sim_s))
        sim_s = m.runner.utime / 1e6
        if on_progress:
            on_progress(sim_s)
        grid = m.slam.slam.grid
        if int(sim_s) % 10 == 0 and grid is not None:
            cov = score_map(grid, m.world, m.config.robot.radius).coverage
            m.history.append({"sim_s": round(sim_s, 1), "coverage": round(cov, 4)})
    if _finished(m):
        step(m, 1.0)  # let the robot come to rest before judging where it stopped
    m.runner.stop()
    return summarize(m, time.perf_counter() - wall0)


def summarize(m: Mission, wall_s: float) -> dict:
    """The run's summary (``summary.json``; its fields are described in the README): every
    distance says what it measures against what, ``*_true_*`` by the simulator's true pose,
    ``*_slam_*`` by the SLAM pose."""
    core = m.exploration.core
    grid = m.slam.slam.grid
    score = score_map(grid, m.world, m.config.robot.radius)
    home = m.world.start
    true = m.monitor.true_pose or home
    slam = m.monitor.slam_pose
    status = {State.COMPLETED_EXPLORATION: "completed", State.FAILED_EXPLORATION: "failed"}.get(
        core.state, "timed out")
    reason = core.reason
    if status == "completed" and score.coverage == 0:
        # "completed" with nothing mapped (a lidar that sees nothing): no exploration took place
        status, reason = "failed", "no map was made (coverage 0)"
    summary = {
        "world": m.world.name,
        "slam_mode": exploring_slam_mode(m.config),
        "status": status,
        "state": core.state.name.lower(),
        "reason_by_slam": reason,
        "sim_seconds": round(m.runner.utime / 1e6, 2),
        "wall_seconds": round(wall_s, 2),
        "distance_driven_true_m": round(m.monitor.distance, 3),
        "collisions": int(m.sim.sim.collisions),
        "slips_detected": next((n.slip.detections for n in m.runner.nodes if isinstance(n, MotionControllerNode)),
                                None),
        "home_error_true_m": round(math.hypot(true[0] - home[0], true[1] - home[1]), 4),
        "home_error_slam_m": round(math.hypot(slam[0] - home[0], slam[1] - home[1]), 4) if slam else None,
        "slam_error_vs_true_m": round(math.hypot(slam[0] - true[0], slam[1] - true[1]), 4) if slam else None,
        **score.as_dict(),
        **_call_times(core.call_seconds, core.calls),
        "coverage_over_time": m.history,
    }
    if m.out_dir is not None:
        grid.save_map(m.out_dir / "map.map")
        map_picture(grid, m.out_dir / "map.png",
                    f"{m.out_dir.name}/map.map: {m.world.name}, {status} in {summary['sim_seconds']:.0f} s simulated",
                    paths={c: np.array(p) for c, p in m.monitor.paths.items()}, start=home)
        summary["files"] = {"map": str(m.out_dir / "map.map"), "png": str(m.out_dir / "map.png"),
                            "log": str(m.out_dir / "run.log") if m.recorder else None,
                            "summary": str(m.out_dir / "summary.json")}
        with atomic_open(m.out_dir / "summary.json", "w") as fh:
            json.dump(summary, fh, indent=2)
    return summary


def _call_times(calls: Sequence[tuple[float, float]], count: int) -> dict:
    """The exploration core's calls (map update, frontiers, planning): how many (``count``), and
    the largest and 99th-percentile wall and thread CPU times of ``calls`` (the last ones), ms."""
    if not calls:
        return {"planning_calls": count}
    a = np.asarray(calls) * 1e3
    return {"planning_calls": count,
            "planning_call_max_wall_ms": round(float(a[:, 0].max()), 2),
            "planning_call_max_cpu_ms": round(float(a[:, 1].max()), 2),
            "planning_call_p99_wall_ms": round(float(np.percentile(a[:, 0], 99)), 2),
            "planning_call_p99_cpu_ms": round(float(np.percentile(a[:, 1], 99)), 2)}


def mission_succeeded(summary: dict, home_tolerance: float = 0.05) -> bool:
    """The mission's own goal: completed with a map made, no collision, home within the
    tolerance by the true pose."""
    return (summary["status"] == "completed" and summary["coverage"] > 0 and summary["collisions"] == 0
            and summary["home_error_true_m"] <= home_tolerance)
