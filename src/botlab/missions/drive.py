"""Drive the simulated MBot along paths with the motion controller, in simulated time.

The stack of ``botlab sim --drive square|tour|path:FILE`` and of the acting tools: the simulator,
the motion controller and a :class:`~botlab.control.path_run_node.PathRunNode` that hands it
each path (built from the odometry pose when the run starts) in one lockstep runner, with an
optional log recorder and any extra nodes (SLAM, observers). Deterministic for a seed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from botlab.config import Config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.control.path_run_node import PathRunNode
from botlab.errors import BotlabError
from botlab.geometry import between, compose
from botlab.messages import channels
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.recorder import LogRecorder
from botlab.sim.sim_node import SimNode
from botlab.sim.world import World

Pose = tuple[float, float, float]


@dataclass
class DriveRun:
    """What a drive left: the sim node (its ``sim`` and ``firmware``), the path runs, and the
    simulated and wall seconds it took."""

    sim: SimNode
    runs: PathRunNode
    sim_s: float
    wall_s: float

    @property
    def finished(self) -> bool:
        """Every path was driven to its end in time."""
        return self.runs.done and all(r.end and not r.timed_out for r in self.runs.runs)


def drive_in_sim(config: Config, world: World, make_paths: list[Callable[[Pose], list[Pose]]],
                 seed: int = 0, limit_s: float = 600.0, log: str | Path | None = None,
                 log_channels: Iterable[str] = channels.LAB_LOG_CHANNELS, nodes: Iterable[Node] = (),
                 on_progress: Callable[[float], None] | None = None, **path_run: float) -> DriveRun:
    """Drive each of ``make_paths`` in turn (``PathRunNode`` keyword arguments in ``path_run``)
    until all are done or ``limit_s`` simulated seconds pass; record ``log_channels`` to
    ``log`` when given. ``on_progress(simulated seconds)`` is called every half second."""
    sim = SimNode(config, world, seed=seed)
    runs = PathRunNode(config, make_paths, **path_run)
    stack: list[Node] = [sim, MotionControllerNode(config), runs, *nodes]
    if log is not None:
        stack.append(LogRecorder(log, log_channels))
    runner = LockstepRunner(stack)
    t0, wall0 = runner.utime, time.perf_counter()
    while not runs.done and runner.utime - t0 < limit_s * 1e6:
        runner.run_until(min(runner.utime + 500_000, t0 + round(limit_s * 1e6)), stop=lambda: runs.done)
        if on_progress:
            on_progress((runner.utime - t0) * 1e-6)
    runner.stop()
    return DriveRun(sim, runs, (runner.utime - t0) * 1e-6, time.perf_counter() - wall0)


def record_tour(config: Config, world: World, laps: int, log: str | Path, seed: int = 0) -> DriveRun:
    """``laps`` of the world's tour (``botlab sim --drive tour --laps N --log LOG``), recording
    the lab's log channels to ``log``; raises RuntimeError if the drive did not finish."""
    if not world.tour:
        raise ValueError(f"world {world.name} has no tour")
    drive = drive_in_sim(config, world, [waypoint_path(world.start, list(world.tour), laps)], seed=seed,
                         limit_s=400.0 * laps, log=log, run_timeout_s=400.0 * laps)
    if not drive.finished:
        raise RuntimeError(f"the {world.name} tour did not finish in {drive.sim_s:.0f} s")
    return drive


def through(start: Pose, points: list[tuple[float, float]]) -> list[Pose]:
    """A path from ``start`` through ``points``; each theta faces the next pose."""
    seq = [start[:2]]
    for p in points:
        if math.dist(p, seq[-1]) > 1e-6:   # a tour repeated starts where it ended
            seq.append(p)
    return [(x, y, math.atan2(seq[i + 1][1] - y, seq[i + 1][0] - x) if i + 1 < len(seq) else start[2])
            for i, (x, y) in enumerate(seq)]


def waypoint_path(world_start: Pose, points: list[tuple[float, float]], laps: int):
    """A path maker for :class:`PathRunNode`: world-frame ``points`` (``laps`` times) carried into
    the odometry frame, which starts where the robot starts."""
    def make(odo_start: Pose) -> list[Pose]:
        local = [between(world_start, (x, y, 0.0)) for x, y in points * laps]
        return through(odo_start, [compose(odo_start, p)[:2] for p in local])
    return make


def path_length(path: list[Pose]) -> float:
    """Length (m) of the polyline through the poses."""
    return sum(math.dist(a[:2], b[:2]) for a, b in zip(path, path[1:]))


def read_waypoints(path: str | Path) -> list[tuple[float, float]]:
    """Waypoints from a text file: one ``x y`` (or ``x,y``, a third value ignored) per line,
    ``#`` comments; a bad file raises :class:`BotlabError` naming it and the line."""
    try:
        lines = Path(path).read_text().splitlines()
    except OSError as exc:
        raise BotlabError(f"{path}: cannot read ({exc.strerror})") from None
    pts = []
    for n, line in enumerate(lines, start=1):
        parts = line.split("#", 1)[0].replace(",", " ").split()
        if not parts:
            continue
        try:
            if len(parts) not in (2, 3):
                raise ValueError
            x, y = float(parts[0]), float(parts[1])
        except ValueError:
            raise BotlabError(f"{path}:{n}: expected 'x y', got {line.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise BotlabError(f"{path}:{n}: coordinates must be finite")
        pts.append((x, y))
    if not pts:
        raise BotlabError(f"{path}: no waypoints")
    return pts
