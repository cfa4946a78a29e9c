"""The moving laser scan (the lab's ``MovingLaserScan``): every ray with its own origin and heading.

The RPLidar turns once in about 0.15 s while the robot drives, so the rays of one scan were
measured from different poses. Each ray ``i`` carries its own time ``times[i]``; its origin and
heading are the robot's pose interpolated at that time (linear in x, y; shortest arc in theta),
moved forward by the lidar's offset from the wheel axle.

A scan can be expressed in any frame: the map frame (poses from SLAM or ground truth), or the
robot's frame at the end of the scan (poses from odometry, made relative to the odometry pose at
the last ray), which is what the particle filter scores for every particle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from botlab.geometry import PoseHistory, between, compose, interpolate_poses, inverse, wrap_angle
from botlab.messages import LidarScan


@dataclass(frozen=True)
class MovingLaserScan:
    """Rays with their own origins: ``x``, ``y`` (m) and ``theta`` (rad, the ray's heading, not
    the robot's) in one frame, ``ranges`` (m) and ``times`` (us)."""

    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    ranges: np.ndarray
    times: np.ndarray

    def __len__(self) -> int:
        return int(self.ranges.size)

    def endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Where each ray ends (m, same frame)."""
        return self.x + self.ranges * np.cos(self.theta), self.y + self.ranges * np.sin(self.theta)

    def transformed(self, pose) -> "MovingLaserScan":
        """The same rays seen from a frame in which this scan's frame sits at ``pose`` (x, y, theta):
        body-frame rays made map-frame by the pose of the robot at the scan's end."""
        px, py, pt = (float(v) for v in pose)
        c, s = np.cos(pt), np.sin(pt)
        return MovingLaserScan(px + c * self.x - s * self.y, py + s * self.x + c * self.y,
                               wrap_angle(self.theta + pt), self.ranges, self.times)


def moving_laser_scan(scan: LidarScan, pose_times, poses, lidar_offset_x: float = 0.0,
                      stride: int = 1, frame_pose=None) -> MovingLaserScan:
    """Each ray's origin and heading from the robot's poses interpolated at the ray's own time.

    ``pose_times`` (us) and ``poses`` (n, 3) are a time-sorted history covering the scan. With
    ``frame_pose`` the rays are expressed relative to it (pass the odometry pose at the scan's
    end to get the rays in the robot's frame at the end of the scan). ``stride`` keeps every
    stride-th ray.
    """
    sel = slice(None, None, max(1, int(stride)))
    times = scan.times[sel]
    at = interpolate_poses(times, pose_times, poses)
    if frame_pose is not None:
        at = between(np.asarray(frame_pose, dtype=np.float64), at)
    c, s = np.cos(at[:, 2]), np.sin(at[:, 2])
    return MovingLaserScan(at[:, 0] + lidar_offset_x * c, at[:, 1] + lidar_offset_x * s,
                           np.atleast_1d(wrap_angle(at[:, 2] + scan.angles[sel])),
                           scan.ranges[sel], times)


# An odometry step farther than the wheels can drive (a reset, a firmware restart) is no motion:
# at most this fast (m/s), plus this (m); the nodes' bus check uses the same bounds
# (``botlab.runtime.validation.Limits``).
ODOMETRY_MAX_SPEED = 10.0
ODOMETRY_MAX_JUMP = 0.5


class OdometryHistory(PoseHistory):
    """A :class:`PoseHistory` of odometry that takes its resets out: a step farther than
    ``ODOMETRY_MAX_JUMP`` + ``ODOMETRY_MAX_SPEED`` x its time is the odometry's frame moving, not
    the robot, so it and every later pose are re-anchored to continue from the last one (the
    robot stood still across it). ``resets`` counts them."""

    def __init__(self, horizon_us: int = 10_000_000) -> None:
        super().__init__(horizon_us)
        self.resets = 0
        self._offset: np.ndarray | None = None  # frame of the re-anchored poses from the raw ones
        self._last_raw: tuple[int, np.ndarray] | None = None

    def add(self, utime: int, pose) -> None:
        raw = np.array(pose[:3], dtype=float)
        last = self._last_raw
        if last is not None and int(utime) >= last[0]:  # a jump at the last pose's time too
            reach = ODOMETRY_MAX_JUMP + ODOMETRY_MAX_SPEED * (int(utime) - last[0]) / 1e6
            if np.hypot(*(raw[:2] - last[1][:2])) > reach:
                self.resets += 1
                held = last[1] if self._offset is None else compose(self._offset, last[1])
                self._offset = compose(held, inverse(raw))
        if last is None or int(utime) >= last[0]:
            self._last_raw = (int(utime), raw)
        super().add(utime, raw if self._offset is None else compose(self._offset, raw))
