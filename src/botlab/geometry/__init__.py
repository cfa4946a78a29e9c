"""The floor of botlab: rigid motions of the plane, SE(2), written once.

Everything above (sim, slam, planning, control, GUI, bridges) wraps, composes and relates poses
with these functions and nothing else. Poses are ``(x, y, theta)`` in metres and radians, theta
counter-clockwise and wrapped to (-pi, pi].
"""

from botlab.geometry.pose_history import PoseHistory
from botlab.geometry.se2 import (
    between,
    compose,
    interpolate_poses,
    inverse,
    pose_tuple,
    transform_points,
    umeyama_2d,
    wrap,
    wrap_angle,
)

__all__ = ["PoseHistory", "between", "compose", "interpolate_poses", "inverse", "pose_tuple", "transform_points", "umeyama_2d", "wrap", "wrap_angle"]
