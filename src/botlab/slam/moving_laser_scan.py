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

from botlab.messages import lidar_ccw_angles
from botlab.geometry import between, compose, interpolate_poses, inverse, wrap_angle


@dataclass(frozen=True)
class LidarScan:
    """One lidar turn in botlab's conventions: ranges (m), angles counter-clockwise in the
    robot frame (rad), and the time of each ray (us, the robot's clock)."""

    utime: int
    ranges: np.ndarray
    angles: np.ndarray
    times: np.ndarray

    @classmethod
    def from_msg(cls, msg) -> "LidarScan":
        """Decode a ``lidar_t`` (clockwise thetas, the robot's convention).

        A driver that fills no per-ray times (all equal, or missing) gets ``utime`` for every
        ray, so such a scan is treated as taken from one pose.
        """
        n = int(msg.num_ranges)
        ranges = np.asarray(msg.ranges[:n], dtype=np.float64)
        angles = lidar_ccw_angles(np.asarray(msg.thetas[:n], dtype=np.float64))
        times = np.asarray(msg.times[:n], dtype=np.int64)
        if times.size != n or n == 0 or times[0] == times[-1] or np.any(np.diff(times) < 0):
            times = np.full(n, int(msg.utime), dtype=np.int64)
        return cls(int(msg.utime), ranges, np.atleast_1d(angles), times)

    @property
    def end_time(self) -> int:
        """Time of the last ray (us): the time a pose estimated from this scan refers to."""
        return int(self.times[-1]) if self.times.size else self.utime

    @property
    def start_time(self) -> int:
        return int(self.times[0]) if self.times.size else self.utime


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


class PoseHistory:
    """Time-stamped poses (us; x, y, theta) kept for ``horizon_us``, to interpolate rays at.
    Stored in growing NumPy buffers, so that a scan's interpolation reads views, not copies."""

    def __init__(self, horizon_us: int = 10_000_000) -> None:
        self.horizon_us = int(horizon_us)
        self._t = np.empty(256, dtype=np.int64)
        self._p = np.empty((256, 3))
        self._start = 0
        self._end = 0

    def __len__(self) -> int:
        return self._end - self._start

    def add(self, utime: int, pose) -> None:
        """Append a pose; one older than the newest is ignored (out of order), one at the
        newest's time replaces it."""
        utime = int(utime)
        if self._end > self._start and utime <= self._t[self._end - 1]:
            if utime == self._t[self._end - 1]:
                self._p[self._end - 1] = pose[:3]
            return
        if self._end == self._t.size:
            self._make_room()
        self._t[self._end] = utime
        self._p[self._end] = pose[:3]
        self._end += 1
        cut = utime - self.horizon_us
        while self._t[self._start] < cut:
            self._start += 1

    def _make_room(self) -> None:
        n = self._end - self._start
        if n > self._t.size // 2:  # mostly live: grow
            t, p = np.empty(self._t.size * 2, dtype=np.int64), np.empty((self._t.size * 2, 3))
        else:
            t, p = self._t, self._p
        t[:n] = self._t[self._start:self._end]
        p[:n] = self._p[self._start:self._end]
        self._t, self._p, self._start, self._end = t, p, 0, n

    def covers(self, utime: int) -> bool:
        """Whether a pose at or after ``utime`` is known (so interpolation there is not a guess)."""
        return self._end > self._start and self._t[self._end - 1] >= utime

    @property
    def latest_time(self) -> int | None:
        return int(self._t[self._end - 1]) if self._end > self._start else None

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Views of the times (n,) and poses (n, 3), valid until the next :meth:`add`."""
        return self._t[self._start:self._end], self._p[self._start:self._end]

    def at(self, utime) -> np.ndarray:
        """The pose (3,) interpolated at ``utime``."""
        t, p = self.arrays()
        return interpolate_poses([utime], t, p)[0]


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
