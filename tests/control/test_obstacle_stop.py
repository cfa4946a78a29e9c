"""The lidar stop: free travel to the returns ahead, the speed bound, the near field the lidar
cannot see, and a robot whose path runs into a wall stopping short of it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from botlab.config import default_config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.control.obstacle_stop import NearField, free_travel, obstacle_speed
from botlab.messages import channels, path_message
from botlab.runtime.lockstep import LockstepRunner
from botlab.sim.sim_node import SimNode

R, HALF = 0.1, 0.085


def test_a_wall_ahead_is_reached_after_its_distance_less_the_radius():
    y = np.arange(-0.3, 0.301, 0.01)
    assert free_travel(np.full_like(y, 0.5), y, R, HALF) == pytest.approx(0.4, abs=1e-3)


def test_a_wall_beside_the_robot_and_one_stray_return_do_not_stop_it():
    x = np.arange(-0.5, 0.5, 0.01)
    beside = (np.concatenate([x, x]), np.concatenate([np.full_like(x, 0.1), np.full_like(x, -0.12)]))
    assert free_travel(*beside, R, HALF) == math.inf
    assert free_travel(np.array([0.15]), np.array([0.0]), R, HALF) == math.inf
    two = free_travel(np.array([0.15, 0.16]), np.array([0.0, 0.01]), R, HALF)
    assert two == pytest.approx(0.16 - math.sqrt(R * R - 0.01 ** 2))  # the second nearest
    behind = free_travel(-np.array([0.15, 0.16]), np.array([0.0, 0.01]), R, HALF)
    assert behind == math.inf


points = st.lists(st.tuples(st.floats(-1, 1), st.floats(-0.3, 0.3)), max_size=40)


@given(points, st.floats(0.0, 1.0))
def test_driving_less_than_the_free_travel_touches_at_most_one_return_in_the_way(pts, fraction):
    x, y = np.array([p[0] for p in pts] or [0.0])[:len(pts)], np.array([p[1] for p in pts] or [0.0])[:len(pts)]
    travel = free_travel(x, y, R, HALF)
    assume(travel > 0)  # else a return is inside the disc already
    t = fraction * min(travel, 2.0)
    in_way = (x > 0) & (np.abs(y) < HALF)
    touched = np.hypot(x - t, y) < R - 1e-9
    assert np.count_nonzero(touched & in_way) <= 1


def test_the_speed_stops_the_robot_short_of_the_gap():
    cfg = default_config().motion_controller
    assert obstacle_speed(math.inf, cfg) == math.inf
    assert obstacle_speed(cfg.stop_gap + 0.3, cfg) == pytest.approx(0.3 / cfg.stop_time)
    assert obstacle_speed(cfg.stop_gap / 2, cfg) == 0.0


def _scan(near, pose, ranges, angles):
    near.add_scan(np.tile(pose, (len(ranges), 1)), pose, np.array(ranges), np.array(angles))


def _wall(near, pose, r, angle):
    """A scan with a short stretch of wall: three returns side by side at ``r``, about ``angle``."""
    d = 0.01 / r
    _scan(near, pose, [r, r, r], [angle - d, angle, angle + d])


def test_the_near_field_keeps_what_the_lidar_cannot_see_until_it_sees_there_again():
    near = NearField(lidar_x=0.0, min_range=0.15)
    _wall(near, (0.0, 0.0, 0.0), 0.3, 0.0)
    # The robot drove 0.2 m ahead: the wall is 0.1 m away, inside the lidar's minimum range,
    # and kept; the returns in view that the new scan no longer has are gone.
    _scan(near, (0.2, 0.0, 0.0), [0.0, 2.0], [0.0, math.pi])
    kept = near.around((0.2, 0.0, 0.0))
    assert len(kept) == 4 and kept[0] == pytest.approx([-2.0, 0.0])
    np.testing.assert_allclose(kept[1:, 0], 0.1, atol=1e-3)
    turned = near.around((0.2, 0.0, math.pi / 2))
    np.testing.assert_allclose(turned[2], [0.0, -0.1], atol=1e-12)
    _scan(near, (0.2, 0.0, 1.0), [2.0], [math.pi])  # turning keeps it unseen
    assert len(near.points) == 4
    _scan(near, (0.0, 0.0, 0.0), [2.0], [math.pi])  # backed off: in view, and not there
    np.testing.assert_allclose(near.around((0.0, 0.0, 0.0)), [[-2.0, 0.0]], atol=1e-12)


def test_a_return_that_stands_alone_is_not_kept_once_out_of_sight():
    # A spurious return 0.25 m ahead, the rays beside it ending far off: once the robot is on
    # it, it is gone, while the wall seen beside it is kept.
    near = NearField(lidar_x=0.0, min_range=0.15)
    _scan(near, (0.0, 0.0, 0.0), [3.0, 0.25, 3.0, 0.2, 0.2, 0.2], [-0.02, 0.0, 0.02, 0.45, 0.5, 0.55])
    _scan(near, (0.15, 0.0, 0.0), [2.0], [math.pi])
    kept = near.around((0.15, 0.0, 0.0))
    assert len(kept) == 4 and not np.any(np.hypot(kept[:, 0] - 0.1, kept[:, 1]) < 1e-9)


def test_each_return_is_placed_from_the_pose_of_its_own_ray():
    near = NearField(lidar_x=0.05, min_range=0.15)
    rays = np.array([(0.0, 0.0, 0.0), (0.03, 0.0, 0.0)])  # 3 cm driven during the scan
    near.add_scan(rays, (0.045, 0.0, 0.0), np.array([0.5, 0.5]), np.array([0.0, 0.0]))
    np.testing.assert_allclose(near.around((0.045, 0.0, 0.0)), [[0.505, 0.0], [0.535, 0.0]], atol=1e-12)


@pytest.mark.parametrize("heading", [0.0, 0.5])
@pytest.mark.parametrize("stop", [True, False])
def test_a_robot_whose_path_runs_into_a_wall_stops_short_of_it(heading, stop):
    # The hexagon's wall ahead of the start is 1.56 m away; the path runs 3 m, through it, and
    # the pose (odometry) cannot tell.
    config = default_config().replace(motion_controller={"pose_source": "ODOMETRY",
                                                         "stop_half_width": HALF if stop else 0.0})
    sim, controller = SimNode(config, "hexagon", seed=0), MotionControllerNode(config)
    runner = LockstepRunner([sim, controller])
    runner.run_for(0.5)
    end = (3.0 * math.cos(heading), 3.0 * math.sin(heading), heading)
    runner.bus.publish(channels.CONTROLLER_PATH, path_message(np.array([(0.0, 0.0, heading), end])))
    runner.run_for(20.0)
    if stop:
        x, y, _ = sim.reading.pose
        wall = 1.8 * math.cos(math.pi / 6) / math.cos(heading)  # the wall along the heading
        assert sim.sim.collisions == 0 and controller.obstacle_slowdowns > 0
        assert wall - 0.1 / math.cos(heading) - 0.08 < math.hypot(x, y) < wall
    else:
        assert sim.sim.collisions >= 1
