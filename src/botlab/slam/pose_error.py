"""Pose errors against ground truth, matched by time (for SLAM and odometry reports).

Each estimated pose is compared with the true pose linearly interpolated at the estimate's own
time; estimates outside the truth's time span are left out. Odometry lives in its own frame
(zero where it started), so :func:`align_to` first moves it rigidly onto the truth at its first
pose; SLAM poses are compared as they are (the map frame is the true frame when the SLAM start
pose is the true start pose).
"""

from __future__ import annotations

import math

import numpy as np

from botlab.geometry import interpolate_poses, wrap_angle


def pose_errors(times, poses, true_times, true_poses) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(times compared, position errors m, absolute heading errors rad)."""
    times = np.asarray(times)
    true_times = np.asarray(true_times)
    inside = (times >= true_times[0]) & (times <= true_times[-1])
    truth = interpolate_poses(times[inside], true_times, true_poses)
    p = np.asarray(poses).reshape(-1, 3)[inside]
    return (times[inside], np.hypot(p[:, 0] - truth[:, 0], p[:, 1] - truth[:, 1]),
            np.abs(wrap_angle(p[:, 2] - truth[:, 2])))


def align_to(times, poses, true_times, true_poses) -> np.ndarray:
    """``poses`` moved rigidly so that the first one inside the truth's span sits on the truth."""
    times = np.asarray(times)
    poses = np.asarray(poses).reshape(-1, 3)
    k = int(np.argmax(times >= true_times[0]))
    t0 = interpolate_poses([times[k]], true_times, true_poses)[0]
    o0 = poses[k]
    rot = t0[2] - o0[2]
    c, s = math.cos(rot), math.sin(rot)
    dx, dy = poses[:, 0] - o0[0], poses[:, 1] - o0[1]
    return np.column_stack([t0[0] + c * dx - s * dy, t0[1] + s * dx + c * dy,
                            wrap_angle(poses[:, 2] + rot)])


def rms(a: np.ndarray) -> float | None:
    """Root mean square, None for no samples."""
    return float(np.sqrt(np.mean(np.asarray(a) ** 2))) if np.size(a) else None


def rms_degrees(angles: np.ndarray) -> float | None:
    """Root mean square of angles (rad) in degrees, None for no samples."""
    r = rms(angles)
    return None if r is None else math.degrees(r)
