"""SLAM on a log as fast as possible: the log replayed in lockstep (its own clock, no waiting)
into the SLAM node, the node's outputs recorded to a log and the final map written as a lab
``.map`` (``botlab slam LOG``).

When the log holds ``TRUE_POSE`` (after ``remap``), the RMS position and heading errors of
``SLAM_POSE`` and of ``ODOMETRY`` against it are reported, each pose compared with the true pose
interpolated at its own time; the odometry is first put in the true frame at its first pose
(odometry starts wherever its own zero is).

A log without ``ODOMETRY`` but with the 2017 Maebot's ``MAEBOT_ENCODERS`` gets odometry computed
from those encoder totals (the lab's odometry equations, the Maebot's geometry).
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path

import numpy as np

from botlab.config import Config
from botlab.control.maebot_odometry_node import MaebotOdometry
from botlab.errors import BotlabError
from botlab.maps.files import save_grid
from botlab.maps.grid import OccupancyGrid
from botlab import messages
from botlab.messages import CHANNEL_TYPES, channels
from botlab.progress import progress
from botlab.runtime.lcmlog import LogError, LogReader
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.runtime.recorder import LogRecorder, LogReplay
from botlab.slam.pose_error import align_to, pose_errors, rms, rms_degrees
from botlab.fileio import atomic_open
from botlab.slam.graph_slam import GraphSlam
from botlab.slam.slam import GRAPH, MAPPING_ONLY
from botlab.slam.slam_node import SlamNode

OUTPUTS = (channels.SLAM_POSE, channels.SLAM_PARTICLES, channels.SLAM_MAP, channels.SLAM_STATUS)


class _PoseCollector(Node):
    """Keeps every pose seen on a few channels, for the error report."""

    name = "pose_collector"

    def __init__(self, chans: tuple[str, ...]) -> None:
        super().__init__()
        self.poses: dict[str, list[tuple[int, float, float, float]]] = {c: [] for c in chans}
        for c in chans:
            self.subscribe(c, CHANNEL_TYPES[c], partial(self._keep, c))

    def _keep(self, channel: str, m) -> None:
        self.poses[channel].append((m.utime, m.x, m.y, m.theta))

    def arrays(self, channel: str) -> tuple[np.ndarray, np.ndarray]:
        a = np.array(self.poses[channel], dtype=np.float64).reshape(-1, 4)
        return a[:, 0].astype(np.int64), a[:, 1:]


# Longest pause between two events replayed (simulated time runs through a gap timer by timer).
MAX_LOG_GAP_S = 24 * 3600.0


def _scan_log(path: Path, remap: dict[str, str]) -> tuple[dict[str, int], str | None, int]:
    """Events per channel (after remapping), the damage that stopped reading (or None), and
    the offset (us) of the messages' own clock from the log's timestamps (the median over the
    first messages that carry a ``utime``: a robot's log keeps its robot's clock beside the
    logger's). :class:`LogError` for a log that cannot be replayed (nothing readable, a time
    gap beyond :data:`MAX_LOG_GAP_S`)."""
    reader = LogReader(path)
    counts: dict[str, int] = {}
    offsets: list[int] = []
    last = None
    for ev in reader:
        if len(offsets) < 50:
            t = messages.type_for(ev.data, remap.get(ev.channel, ev.channel))
            utime = _utime(t, ev.data) if t is not None else None
            if utime is not None:
                offsets.append(utime - ev.timestamp)
        if last is not None and abs(ev.timestamp - last) > MAX_LOG_GAP_S * 1e6:
            raise LogError(f"{path}: event {ev.eventnum} is {abs(ev.timestamp - last) / 1e6:.3g} s from "
                           f"the one before it (more than {MAX_LOG_GAP_S:g} s): damaged timestamps?")
        last = ev.timestamp
        ch = remap.get(ev.channel, ev.channel)
        counts[ch] = counts.get(ch, 0) + 1
    if not counts and reader.problem():
        raise LogError(reader.problem())
    return counts, reader.problem(), int(np.median(offsets)) if offsets else 0


def _utime(t: type, data: bytes) -> int | None:
    """The ``utime`` of an encoded message of type ``t`` (its first field when it has one)."""
    fields = getattr(t, "__slots__", ())  # lcm-gen lists a type's fields in its __slots__
    if not fields or fields[0] != "utime" or len(data) < 16:
        return None
    return int.from_bytes(data[8:16], "big", signed=True)


# SLAM_MAP messages in the output log take at most this many times the bytes of the input
# replayed so far (the last map always goes in): a long run's log stays a few times its input.
MAP_LOG_SHARE = 2.0


class MapShare:
    """Which SLAM_MAP messages go into the output log (a :class:`LogRecorder` ``select``):
    those whose bytes, with the maps kept before, stay within ``share`` times the bytes
    ``replay`` has published so far; every map once ``final`` is set. Other channels all go in."""

    def __init__(self, replay: LogReplay, share: float = MAP_LOG_SHARE) -> None:
        self.replay, self.share = replay, share
        self.bytes = 0
        self.final = False

    def __call__(self, channel: str, data: bytes) -> bool:
        if channel != channels.SLAM_MAP:
            return True
        if self.final or self.bytes + len(data) <= self.share * self.replay.bytes:
            self.bytes += len(data)
            return True
        return False


def slam_on_log(config: Config, path: Path, out_map: Path, out_log: Path, mode: str | None = None,
                grid: OccupancyGrid | None = None, num_particles: int | None = None,
                global_localization: bool | None = None, remap: dict[str, str] | None = None,
                log_particles: bool = False, out_trajectory: Path | None = None,
                all_maps: bool = False) -> dict:
    """Replay the log at ``path`` into the SLAM node as fast as possible (a progress bar on
    stderr); write the final map to ``out_map`` and the outputs (SLAM_POSE, SLAM_MAP,
    SLAM_STATUS, with ``log_particles`` SLAM_PARTICLES, and ODOMETRY and TRUE_POSE) to
    ``out_log``. Returns the summary ``botlab slam --json`` prints: scans, wall seconds, speed
    against real time and, with TRUE_POSE in the log, the RMS errors of SLAM_POSE and ODOMETRY.
    In graph mode the graph is optimized once more at the end, the map rebuilt, and every
    scan's optimized pose written to ``out_trajectory`` (the poses SLAM_POSE carried were the
    estimates of their moment)."""
    mode = mode or config.slam.mode
    remap = remap or {}
    if out_trajectory is not None and mode != GRAPH:
        raise BotlabError("--out-trajectory is for --mode graph")
    if grid is not None and mode != "localization-only":
        raise BotlabError("--map is for --mode localization-only")
    counts, problem, clock_offset = _scan_log(path, remap)
    if channels.LIDAR not in counts:
        raise BotlabError(f"{path}: no {channels.LIDAR} channel (have {', '.join(sorted(counts)) or 'none'}); "
                          f"rename the lidar's with --remap NAME=LIDAR")
    pose_channel = config.slam.mapping_pose_channel
    nodes: list[Node] = []
    if mode == MAPPING_ONLY:
        if pose_channel not in counts:
            raise BotlabError(f"{path}: mapping-only mode needs poses on {pose_channel} "
                              f"(set slam.mapping_pose_channel, or --remap NAME={pose_channel})")
    elif channels.ODOMETRY not in counts:
        if channels.MAEBOT_ENCODERS not in counts:
            raise BotlabError(f"{path}: mode {mode} needs {channels.ODOMETRY} (or {channels.MAEBOT_ENCODERS})")
        nodes.append(MaebotOdometry())
    if mode == GRAPH:
        # a building's map is large (ACES: 1.6 MB; its log 2 MB): record the final one only
        config = config.replace(slam={"map_publish_period": 1e9})
    keep = [c for c in counts if c not in OUTPUTS
            or (mode == MAPPING_ONLY and c == pose_channel)]
    replay = LogReplay(path, remap=remap, channels=keep)
    slam = SlamNode(config, mode=mode, map=grid, num_particles=num_particles,
                    global_localization=global_localization)
    recorded = [c for c in OUTPUTS if c != channels.SLAM_PARTICLES or log_particles]
    # an output, not a recording: an interrupted run leaves none
    maps = None if all_maps else MapShare(replay)
    recorder = LogRecorder(out_log, recorded + [channels.ODOMETRY, channels.TRUE_POSE], keep=False,
                           select=maps)
    collector = _PoseCollector((channels.SLAM_POSE, channels.ODOMETRY, channels.TRUE_POSE))
    nodes += [slam, collector, recorder]
    # replayed on the messages' own clock, so that each message's utime is near the nodes' now
    start = (replay.first_timestamp() or 0) + clock_offset
    runner = LockstepRunner([replay, *nodes], start_utime=start)
    total = sum(counts[c] for c in keep)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    with progress(total=total, desc="slam", unit="msg") as bar:
        seen = 0
        while not replay.done and runner.step():
            if replay.count - seen >= 200:
                bar.update(replay.count - seen)
                seen = replay.count
        bar.update(replay.count - seen)
    log_span = (runner.utime - start) / 1e6
    if isinstance(slam.slam, GraphSlam):
        slam.slam.finish()
    if maps is not None:
        maps.final = True
    slam.publish_map(runner.utime, changed_only=False)  # the final map, into the output log
    runner.bus.handle_pending()
    runner.stop()
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    save_grid(slam.slam.grid, out_map)
    pf = slam.slam.filter
    result = {
        "log": str(path), "mode": mode, "particles": pf.n if pf else 0,
        "scans": slam.slam.scans, "dropped_scans": slam.slam.dropped_scans,
        "log_duration_s": log_span, "wall_s": wall,
        "speed_x_realtime": log_span / wall if wall > 0 else None,
        # CPU seconds of this process: what the run costs on a machine shared with others
        "cpu_s": cpu, "speed_x_realtime_cpu": log_span / cpu if cpu > 0 else None,
        "map": str(out_map), "out_log": str(out_log),
        "occupied_cells": int(slam.slam.grid.occupied().sum()),
        "log_problem": problem,
    }
    if collector.poses[channels.TRUE_POSE] and collector.poses[channels.SLAM_POSE]:
        tt, tp = collector.arrays(channels.TRUE_POSE)
        st, sp = collector.arrays(channels.SLAM_POSE)
        _, e_xy, e_th = pose_errors(st, sp, tt, tp)
        result["slam_rms_position_m"] = rms(e_xy)
        result["slam_rms_heading_deg"] = rms_degrees(e_th)
        result["slam_max_position_m"] = float(e_xy.max()) if e_xy.size else None
        result["compared_poses"] = int(e_xy.size)
        if collector.poses[channels.ODOMETRY]:
            ot, op = collector.arrays(channels.ODOMETRY)
            _, o_xy, o_th = pose_errors(ot, align_to(ot, op, tt, tp), tt, tp)
            result["odometry_rms_position_m"] = rms(o_xy)
            result["odometry_rms_heading_deg"] = rms_degrees(o_th)
    if isinstance(slam.slam, GraphSlam):
        graph = slam.slam.stats()
        result["graph"] = graph
        ot, op = slam.slam.trajectory()
        if out_trajectory is not None:
            write_trajectory(out_trajectory, ot, op)
            result["out_trajectory"] = str(out_trajectory)
        if collector.poses[channels.TRUE_POSE] and len(ot):
            tt, tp = collector.arrays(channels.TRUE_POSE)
            _, e_xy, e_th = pose_errors(ot, op, tt, tp)
            graph["optimized_rms_position_m"] = rms(e_xy)
            graph["optimized_rms_heading_deg"] = rms_degrees(e_th)
    return result


def write_trajectory(path: Path, utime: np.ndarray, poses: np.ndarray) -> None:
    """``t x y theta`` lines (s, m, rad), as the datasets' reference trajectories, atomically."""
    with atomic_open(path, "w") as fh:
        for t, (x, y, th) in zip(utime, poses):
            fh.write(f"{t / 1e6:.6f} {x:.6f} {y:.6f} {th:.6f}\n")
