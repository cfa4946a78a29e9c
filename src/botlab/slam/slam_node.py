"""The SLAM node: LIDAR + ODOMETRY (+ a pose channel in mapping-only mode) in; SLAM_POSE and
SLAM_STATUS (lost, converged, w_fast / w_slow as ``fit``, the best cluster's spread) for every
scan, SLAM_PARTICLES for every filter update and SLAM_MAP out: at most once a
``map_publish_period``, when the map changed (and every MAP_REFRESH_PERIODS periods regardless).

In mapping-only mode with ``slam.mapping_pose_channel = "SLAM_POSE"`` (mapping from a log's own
SLAM poses) the node does not publish SLAM_POSE, which it reads.

With ``slam.checkpoint_file`` set (full mode), the node saves its map there (``.map``) and its pose
with the odometry pose of that moment beside it (``.json``), atomically, every
``slam.checkpoint_period`` s; a node started while a checkpoint exists resumes from it: the saved
map, and the saved pose moved on by the odometry since (the firmware's odometry runs on while
SLAM is down), so a restarted SLAM goes on where it died.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path


import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.fileio import atomic_open
from botlab.messages import channels, encode_particles, fingerprint, pose_msg
from botlab.runtime.node import Node
from botlab.maps.files import load_grid
from botlab.geometry import between, compose
from botlab.messages import LidarScan
from botlab.maps.grid import MapFileError, OccupancyGrid
from botlab.slam.graph_slam import GraphSlam
from botlab.slam.slam import GRAPH, MAPPING_ONLY, Slam, SlamResult

# An unchanged map is sent again after this many map periods.
MAP_REFRESH_PERIODS = 10


def save_checkpoint(path: Path, grid: OccupancyGrid, utime: int, pose, odometry) -> None:
    """The map at ``path`` and, beside it (``.json``), the pose and odometry pose at ``utime``."""
    grid.save_map(path)
    with atomic_open(path.with_suffix(".json"), "w") as fh:
        json.dump({"utime": int(utime), "pose": [float(v) for v in pose],
                   "odometry": [float(v) for v in odometry]}, fh)


def load_checkpoint(path: Path) -> tuple[OccupancyGrid, tuple, tuple] | None:
    """(map, pose, odometry pose) of a checkpoint, or None when there is none."""
    meta = path.with_suffix(".json")
    if not (path.is_file() and meta.is_file()):
        return None
    try:
        data = json.loads(meta.read_text())
        pose, odom = tuple(map(float, data["pose"])), tuple(map(float, data["odometry"]))
    except (ValueError, KeyError, TypeError):
        raise MapFileError(f"{meta}: not a SLAM checkpoint (pose and odometry)") from None
    if len(pose) != 3 or len(odom) != 3 or not all(map(math.isfinite, pose + odom)):
        raise MapFileError(f"{meta}: not a SLAM checkpoint (pose and odometry)")
    return OccupancyGrid.load_map(path), pose, odom


def encode_grid(utime: int, grid: OccupancyGrid) -> bytes:
    """An ``occupancy_grid_t`` encoded straight from the cell array."""
    head = struct.pack(">qfffiii", utime, grid.origin_x, grid.origin_y, grid.meters_per_cell,
                       grid.width, grid.height, grid.cells.size)
    return fingerprint(msgs.occupancy_grid_t) + head + grid.cells.tobytes()


class SlamNode(Node):
    """Runs :class:`~botlab.slam.slam.Slam` on the bus. ``mode`` and ``map`` (a grid or a map
    file) default to ``slam.mode`` and ``slam.map_file``."""

    name = "slam"

    def __init__(self, config: Config, mode: str | None = None,
                 map: OccupancyGrid | str | Path | None = None, num_particles: int | None = None,
                 global_localization: bool | None = None) -> None:
        super().__init__()
        s = config.slam
        mode = mode or s.mode
        if map is None and s.map_file:
            map = s.map_file
        if isinstance(map, (str, Path)):
            map = load_grid(map)
        self.checkpoint = Path(s.checkpoint_file) if s.checkpoint_file and mode == "full" else None
        self._resume = load_checkpoint(self.checkpoint) if self.checkpoint else None
        if self._resume is not None:
            map = self._resume[0]
        self.resumed = self._resume is not None
        self.slam: Slam | GraphSlam
        if mode == GRAPH:
            self.slam = GraphSlam(config)
        else:
            self.slam = Slam(config, mode, map, num_particles,
                             s.global_localization if global_localization is None else global_localization)
        self.publish_pose = not (mode == MAPPING_ONLY and s.mapping_pose_channel == channels.SLAM_POSE)
        self.results: int = 0
        self._last_result: tuple[SlamResult, tuple] | None = None
        self._published_map_version = -1
        self._periods_unsent = 0
        self.subscribe(channels.LIDAR, msgs.lidar_t, self._on_lidar)
        if mode == MAPPING_ONLY:
            self.subscribe(s.mapping_pose_channel, msgs.pose_xyt_t, self._on_pose)
        else:
            self.subscribe(channels.ODOMETRY, msgs.odometry_t, self._on_odometry)
        self.every(s.map_publish_period, self.publish_map, "slam_map")
        if self.checkpoint is not None:
            self.every(s.checkpoint_period, self._save_checkpoint, "slam_checkpoint")

    def _on_lidar(self, msg) -> None:
        self._publish(self.slam.add_scan(LidarScan.from_msg(msg)))

    def _on_odometry(self, msg) -> None:
        odom = (msg.x, msg.y, msg.theta)
        if self._resume is not None:
            # resume where the checkpoint was, moved on by the odometry since
            _, pose, then = self._resume
            self._resume = None
            assert isinstance(self.slam, Slam) and self.slam.filter is not None  # checkpoints: full mode only
            self.slam.filter.initialize(compose(pose, between(then, odom)))
        self._publish(self.slam.add_odometry(msg.utime, odom))

    def _save_checkpoint(self, utime: int) -> None:
        if self.slam.scans == 0 or self._last_result is None or self.checkpoint is None:
            return
        r, odom = self._last_result
        save_checkpoint(self.checkpoint, self.slam.grid, r.utime, r.pose, odom)

    def _on_pose(self, msg) -> None:
        assert isinstance(self.slam, Slam)  # mapping-only mode, a particle-filter mode
        self._publish(self.slam.add_pose(msg.utime, (msg.x, msg.y, msg.theta)))

    def _publish(self, results: list[SlamResult]) -> None:
        for r in results:
            self.results += 1
            if self.checkpoint is not None and not r.lost:
                self._last_result = (r, tuple(self.slam.odometry.at(r.utime)))
            if self.publish_pose:
                self.publish(channels.SLAM_POSE, pose_msg(r.utime, *r.pose))
            pf = self.slam.filter
            if pf is None or r.estimate is None:  # mapping-only and graph SLAM: no particles
                continue
            if r.updated:
                self.publish(channels.SLAM_PARTICLES, encode_particles(
                    r.utime, pf.x, pf.y, pf.theta, pf.parent_x, pf.parent_y, pf.parent_theta, pf.weights))
            status = msgs.slam_status_t()
            status.utime, status.lost, status.converged = r.utime, r.lost, r.converged
            status.fit = pf.w_fast / pf.w_slow if pf.w_slow > 0 else 1.0
            status.spread_xy, status.spread_theta = r.estimate.std_xy, r.estimate.std_theta
            self.publish(channels.SLAM_STATUS, status)
        if results and self._published_map_version < 0:
            self.publish_map(self.now())

    def publish_map(self, utime: int, changed_only: bool = True) -> None:
        """SLAM_MAP (stamped with the runtime clock), called once a period: only once there is
        a map, and (``changed_only``) only when it changed since it was last sent, or
        MAP_REFRESH_PERIODS periods have passed (a viewer that joined late gets one)."""
        if self.slam.scans == 0 and self.slam.mode != "localization-only":
            return
        self._periods_unsent += 1
        if (changed_only and self._published_map_version == self.slam.map_version
                and self._periods_unsent < MAP_REFRESH_PERIODS):
            return
        self.publish(channels.SLAM_MAP, encode_grid(utime, self.slam.grid))
        self._published_map_version = self.slam.map_version
        self._periods_unsent = 0
