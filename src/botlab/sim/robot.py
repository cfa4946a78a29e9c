"""The MBot's body: differential drive on the floor, and a disc that walls stop.

Each wheel's rim speed (rad/s times the true wheel radius, ``robot.wheel_diameter`` times
``sim.wheel_diameter_scale_*``) reaches the floor through its traction: ``1 + g`` with ``g`` a
slowly varying noise (``sim.traction_noise``, correlation ``sim.traction_noise_time``), times
``sim.weak_wheel_traction`` on a weak wheel, times ``1 - sim.slip_fraction`` while the wheel
slips (slips start at ``sim.slip_probability`` per second per wheel and last
``sim.slip_duration``). The encoders measure the rim, so traction is what odometry cannot see.

Body speeds (Siegwart, Introduction to Autonomous Mobile Robots, 3.2): ``v = (vR + vL) / 2``,
``w = (vR - vL) / b`` with the true wheel base ``b`` (``sim.wheel_base_true``), integrated along
the arc. The robot is a disc of ``robot.radius``: a step that would overlap a wall is not taken
(touching stops the robot; it can still turn in place, a disc's footprint does not change), and
each new contact counts as one collision (a contact lasts until the robot is clear of the wall).
"""

from __future__ import annotations

import math

from numba import njit

from botlab.sim.world import disc_is_free


@njit(cache=True)
def arc_step(x, y, theta, v, w, h):
    """Pose after driving ``v`` m/s and turning ``w`` rad/s for ``h`` s along a circular arc."""
    dth = w * h
    if abs(dth) < 1e-9:
        mid = theta + 0.5 * dth
        return x + v * h * math.cos(mid), y + v * h * math.sin(mid), theta + dth
    r = v / w
    return (x + r * (math.sin(theta + dth) - math.sin(theta)),
            y - r * (math.cos(theta + dth) - math.cos(theta)), theta + dth)


@njit(cache=True)
def move_disc(world, radius, x, y, nx, ny):
    """Take the step (x, y) -> (nx, ny) if the disc fits there, else stay: (x, y, blocked)."""
    if nx == x and ny == y:
        return x, y, False
    if disc_is_free(world, nx, ny, radius):
        return nx, ny, False
    return x, y, True
