"""The action model (the lab's ``ActionModel``): the odometry motion model, sampled per particle.

The odometry change between two filter updates is split into a turn, a straight move and a
second turn (Thrun, Probabilistic Robotics, section 5.4)::

    rot1  = atan2(dy, dx) - theta_prev          (wrapped; a backward move keeps rot1 small
    trans = sqrt(dx^2 + dy^2)                    and drives with trans < 0)
    rot2  = dtheta - rot1

Each particle draws its own rot1, trans, rot2 from normals around these with standard
deviations either in the lab's form::

    sigma_rot1 = sqrt(k1 |rot1|), sigma_trans = sqrt(k2 |trans|), sigma_rot2 = sqrt(k1 |rot2|)

or in Thrun's alpha form (table 5.6)::

    sigma_rot1^2  = alpha1 rot1^2 + alpha2 trans^2
    sigma_trans^2 = alpha3 trans^2 + alpha4 (rot1^2 + rot2^2)
    sigma_rot2^2  = alpha1 rot2^2 + alpha2 trans^2

Below ``min_dist`` of translation and ``min_theta`` of rotation the robot has not moved and the
filter is not updated (the motion keeps accumulating until it is). A translation shorter than
``min_dist`` has no meaningful direction, so it is taken as a pure turn (rot1 = 0).
"""

from __future__ import annotations

import math
from typing import NamedTuple

from numba import njit

from botlab.geometry import wrap, wrap_angle


class Motion(NamedTuple):
    """One odometry step: the means (rot1, trans, rot2) and their standard deviations (the
    particle filter's kernel takes it as it is)."""

    rot1: float
    trans: float
    rot2: float
    std_rot1: float
    std_trans: float
    std_rot2: float


class ActionModel:
    """The odometry motion model with the ``[slam]`` parameters."""

    def __init__(self, form: str = "k1k2", k1: float = 0.005, k2: float = 0.025,
                 alphas: tuple[float, float, float, float] = (0.05, 0.001, 0.05, 0.01),
                 min_dist: float = 0.0025, min_theta: float = 0.02) -> None:
        if form not in ("k1k2", "alpha"):
            raise ValueError(f"unknown action model form {form!r}")
        self.form = form
        self.k1, self.k2 = float(k1), float(k2)
        self.alphas = tuple(float(a) for a in alphas)
        self.min_dist, self.min_theta = float(min_dist), float(min_theta)

    @classmethod
    def from_config(cls, slam) -> "ActionModel":
        return cls(slam.action_model, slam.k1, slam.k2,
                   (slam.alpha1, slam.alpha2, slam.alpha3, slam.alpha4), slam.min_dist, slam.min_theta)

    def moved(self, previous, current) -> bool:
        """Whether the odometry moved enough between two poses (x, y, theta) to update."""
        dx, dy = current[0] - previous[0], current[1] - previous[1]
        return (math.hypot(dx, dy) >= self.min_dist
                or abs(wrap_angle(current[2] - previous[2])) >= self.min_theta)

    def motion(self, previous, current) -> Motion:
        """Decompose the odometry change ``previous`` -> ``current`` and give its noise."""
        dx, dy = current[0] - previous[0], current[1] - previous[1]
        dtheta = wrap_angle(current[2] - previous[2])
        trans = math.hypot(dx, dy)
        if trans < self.min_dist:
            rot1 = 0.0
            trans = dx * math.cos(previous[2]) + dy * math.sin(previous[2])
        else:
            rot1 = wrap_angle(math.atan2(dy, dx) - previous[2])
            if abs(rot1) > math.pi / 2:  # driving backwards
                rot1 = wrap_angle(rot1 - math.pi)
                trans = -trans
        rot2 = wrap_angle(dtheta - rot1)
        if self.form == "k1k2":
            s1 = math.sqrt(self.k1 * abs(rot1))
            st = math.sqrt(self.k2 * abs(trans))
            s2 = math.sqrt(self.k1 * abs(rot2))
        else:
            a1, a2, a3, a4 = self.alphas
            s1 = math.sqrt(a1 * rot1 ** 2 + a2 * trans ** 2)
            st = math.sqrt(a3 * trans ** 2 + a4 * (rot1 ** 2 + rot2 ** 2))
            s2 = math.sqrt(a1 * rot2 ** 2 + a2 * trans ** 2)
        return Motion(rot1, trans, rot2, s1, st, s2)


@njit(cache=True, inline="always")
def sample_motion(x, y, theta, motion, z_rot1, z_trans, z_rot2):
    """Move one particle by ``motion`` (:class:`Motion`), each of its three parts perturbed by
    its standard deviation times the particle's own standard normal ``z_*``. Returns
    (x, y, theta)."""
    heading = theta + motion.rot1 + motion.std_rot1 * z_rot1
    d = motion.trans + motion.std_trans * z_trans
    x = x + d * math.cos(heading)
    y = y + d * math.sin(heading)
    t = heading + motion.rot2 + motion.std_rot2 * z_rot2
    return x, y, wrap(t)
