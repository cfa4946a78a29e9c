"""The MBot's LCM wire types (generated into ``mbot_lcm_msgs``), channel names and conversions.

Types are looked up by their 8-byte fingerprint. ``pose_xyt_t`` and ``odometry_t`` share one
(same fields), so :func:`type_for` prefers the type the channel is known to carry.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.geometry import wrap_angle
from botlab.messages import channels

TYPES: tuple[type, ...] = tuple(
    getattr(msgs, name) for name in sorted(dir(msgs)) if name.endswith("_t")
)

CHANNEL_TYPES: dict[str, type] = {
    channels.LIDAR: msgs.lidar_t,
    channels.ODOMETRY: msgs.odometry_t,
    channels.RESET_ODOMETRY: msgs.reset_odometry_t,
    channels.MBOT_MOTOR_COMMAND: msgs.mbot_motor_command_t,
    channels.MBOT_MOTOR_PWM: msgs.mbot_motor_pwm_t,
    channels.MBOT_ENCODERS: msgs.mbot_encoder_t,
    channels.MBOT_IMU: msgs.mbot_imu_t,
    channels.MBOT_TIMESYNC: msgs.timestamp_t,
    channels.MBOT_WHEEL_SPEEDS: msgs.mbot_wheel_speeds_t,
    channels.TRUE_POSE: msgs.pose_xyt_t,
    channels.SLAM_MAP: msgs.occupancy_grid_t,
    channels.SLAM_POSE: msgs.pose_xyt_t,
    channels.SLAM_PARTICLES: msgs.particles_t,
    channels.SLAM_STATUS: msgs.slam_status_t,
    channels.CONTROLLER_PATH: msgs.robot_path_t,
    channels.EXPLORATION_STATUS: msgs.exploration_status_t,
    channels.EXPLORATION_COMMAND: msgs.exploration_command_t,
    channels.PATH_REQUEST: msgs.planner_request_t,
    channels.BOTGUI_GOAL: msgs.pose_xyt_t,
    channels.MAEBOT_ENCODERS: msgs.maebot_encoder_t,
}


def fingerprint(t: type) -> bytes:
    """The 8-byte fingerprint that starts every encoded message of type ``t``."""
    return t._get_packed_fingerprint()  # type: ignore[attr-defined]  # lcm-gen classes are unchecked


_BY_FINGERPRINT: dict[bytes, list[type]] = {}
for _t in TYPES:
    _BY_FINGERPRINT.setdefault(fingerprint(_t), []).append(_t)


def type_for(data: bytes, channel: str | None = None) -> type | None:
    """The type whose fingerprint starts ``data`` (None if unknown)."""
    candidates = _BY_FINGERPRINT.get(bytes(data[:8]))
    if not candidates:
        return None
    known = CHANNEL_TYPES.get(channel or "")
    return known if known in candidates else candidates[0]


def lidar_ccw_angles(thetas) -> np.ndarray:
    """Robot-convention (clockwise) lidar angles to counter-clockwise radians in (-pi, pi].

    The lab's SLAM does ``theta -> 2*pi - theta``; this is the one place botlab converts.
    """
    return wrap_angle(-np.asarray(thetas, dtype=float))


def lidar_cw_angles(ccw) -> np.ndarray:
    """Counter-clockwise angles to the robot's clockwise convention in [0, 2*pi)."""
    return np.mod(-np.asarray(ccw, dtype=float), 2.0 * math.pi)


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


def lidar_msg_of(scan):
    """The ``lidar_t`` of a scan in botlab's conventions (``utime``, ``ranges``, counter-clockwise
    ``angles``, per-ray ``times``: a :class:`LidarScan`)."""
    return lidar_msg(scan.utime, scan.ranges, lidar_cw_angles(scan.angles), scan.times)


def pose_msg(utime: int, x: float, y: float, theta: float, t: type = msgs.pose_xyt_t):
    """A pose_xyt_t (or odometry_t) from values."""
    m = t()
    m.utime, m.x, m.y, m.theta = int(utime), float(x), float(y), float(theta)
    return m


def path_message(poses: np.ndarray, utime: int = 0):
    """A ``robot_path_t`` from an (n, 3) array of x, y, theta (a planner's poses), every pose
    stamped ``utime``."""
    out = msgs.robot_path_t()
    out.utime = int(utime)
    out.path_length = len(poses)
    path = []
    for x, y, th in np.asarray(poses, dtype=float).reshape(-1, 3).tolist():
        p = msgs.pose_xyt_t()
        p.utime, p.x, p.y, p.theta = out.utime, x, y, th
        path.append(p)
    out.path = path
    return out


def lidar_msg(utime: int, ranges, thetas_cw, times, intensities=None):
    """A ``lidar_t`` from arrays: ranges (m), the robot's clockwise thetas (rad), per-ray times
    (us) and intensities (1 each when left out)."""
    m = msgs.lidar_t()
    m.utime = int(utime)
    m.num_ranges = len(ranges)
    m.ranges = np.asarray(ranges, dtype=np.float32).tolist()
    m.thetas = np.asarray(thetas_cw, dtype=np.float32).tolist()
    m.times = np.asarray(times, dtype=np.int64).tolist()
    m.intensities = (np.ones(len(ranges), np.float32) if intensities is None
                     else np.asarray(intensities, dtype=np.float32)).tolist()
    return m


# particles_t after its fingerprint: int64 utime, int32 n, then n particle_t (pose, parent, weight).
PARTICLE_DTYPE = np.dtype([("utime", ">i8"), ("x", ">f4"), ("y", ">f4"), ("theta", ">f4"),
                           ("putime", ">i8"), ("px", ">f4"), ("py", ">f4"), ("ptheta", ">f4"),
                           ("weight", ">f8")])


def encode_particles(utime: int, x, y, theta, parent_x, parent_y, parent_theta, weights) -> bytes:
    """A ``particles_t`` encoded straight from arrays (the generated encoder builds one object
    per particle, far too slow for thousands of particles per scan)."""
    n = len(x)
    rec = np.empty(n, dtype=PARTICLE_DTYPE)
    rec["utime"] = rec["putime"] = utime
    rec["x"], rec["y"], rec["theta"] = x, y, theta
    rec["px"], rec["py"], rec["ptheta"] = parent_x, parent_y, parent_theta
    rec["weight"] = weights
    return fingerprint(msgs.particles_t) + struct.pack(">qi", utime, n) + rec.tobytes()


def decode_particles(data: bytes) -> tuple[int, np.ndarray]:
    """A ``particles_t`` as (utime, structured array with fields x, y, theta, px, py, ptheta,
    weight), one array view of the bytes; ValueError when they are not a whole particles_t."""
    head = len(fingerprint(msgs.particles_t))
    n = struct.unpack_from(">i", data, head + 8)[0] if len(data) >= head + 12 else -1
    if bytes(data[:head]) != fingerprint(msgs.particles_t) or n < 0 \
            or len(data) != head + 12 + n * PARTICLE_DTYPE.itemsize:
        raise ValueError("not a whole particles_t")
    utime = struct.unpack_from(">q", data, head)[0]
    return utime, np.frombuffer(data, dtype=PARTICLE_DTYPE, count=n, offset=head + 12)
