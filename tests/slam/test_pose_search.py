"""The exhaustive pose search and the check of a global localization's estimate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.config import default_config
from botlab.missions.localize import known_map
from botlab.geometry import wrap_angle
from botlab.sim.lidar import cast_rays
from botlab.sim.worlds import load_world
from botlab.slam.global_localization import judge
from botlab.slam.moving_laser_scan import MovingLaserScan
from botlab.slam.pose_search import Hypothesis, PoseSearch, ScanHistory
from botlab.slam.sensor_model import SensorModel


def body_scan(world, pose, rays: int = 360) -> MovingLaserScan:
    """A noise-free scan from ``pose`` in the robot's frame (one origin)."""
    angles = np.linspace(-math.pi, math.pi, rays, endpoint=False)
    d, _ = cast_rays(world, pose[0], pose[1], angles + pose[2], 5.0)
    ok = d > 0
    n = int(ok.sum())
    return MovingLaserScan(np.zeros(n), np.zeros(n), angles[ok], d[ok], np.zeros(n, np.int64))


def search_for(world_name: str, sensor_model: str = "likelihood-field"):
    world = load_world(world_name)
    grid = known_map(world)
    sensor = SensorModel.from_config(default_config().replace(slam={"sensor_model": sensor_model}).slam)
    return world, PoseSearch(grid, sensor)


@pytest.mark.parametrize("sensor_model", ["likelihood-field", "endpoint"])
@pytest.mark.parametrize("world_name,pose", [("obstacle_arena", (0.3, 0.6, 2.0)),
                                             ("maze:3:4x4", (0.25, 0.25, -0.7))])
def test_search_finds_the_true_pose_among_all_places(world_name, pose, sensor_model):
    world, search = search_for(world_name, sensor_model)
    history = ScanHistory()
    history.add(body_scan(world, pose), (0.0, 0.0, 0.0))
    x, y = history.relative_to((0.0, 0.0, 0.0))
    found = search.hypotheses(x, y)
    best = found[0]
    assert math.hypot(best.x - pose[0], best.y - pose[1]) < 0.04
    assert abs(wrap_angle(best.theta - pose[2])) < math.radians(2)
    assert [h.score for h in found] == sorted((h.score for h in found), reverse=True)
    # a wrong estimate is not unique: the search's best beats it
    wrong = search.score((pose[0] + 0.5, pose[1], pose[2]), x, y)
    assert not judge(found, wrong, 30.0).unique


def test_history_placed_by_odometry_matches_one_scan():
    """Two scans taken 0.3 m apart, joined by odometry, read as one view from the second pose."""
    world, search = search_for("obstacle_arena")
    first, second = (0.0, 0.5, 1.0), (0.3 * math.cos(1.0), 0.5 + 0.3 * math.sin(1.0), 1.0)
    history = ScanHistory()
    odom0, odom1 = (5.0, 5.0, -0.5), (5.0 + 0.3 * math.cos(-0.5), 5.0 + 0.3 * math.sin(-0.5), -0.5)
    history.add(body_scan(world, first), odom0)
    history.add(body_scan(world, second), odom1)
    assert history.driven == pytest.approx(0.3)
    x, y = history.relative_to(odom1)
    best = search.hypotheses(x, y)[0]
    assert math.hypot(best.x - second[0], best.y - second[1]) < 0.04


def test_history_keeps_only_the_window():
    world = load_world("obstacle_arena")
    history = ScanHistory(window=1.0)
    for k in range(30):
        history.add(body_scan(world, (0.0, 0.5, 0.0), 36), (0.1 * k, 0.0, 0.0))
    assert history.driven == pytest.approx(2.9)
    assert history.driven - history.scans[0][0] <= 1.0 and len(history) in (10, 11)


def test_symmetric_arena_is_never_unique():
    """The hexagon looks the same every 60 degrees: wherever the robot is, the search finds
    other places that fit as well, and the verdict keeps them all."""
    world, search = search_for("hexagon")
    pose = (0.4, -0.3, 0.5)
    history = ScanHistory()
    history.add(body_scan(world, pose), (0.0, 0.0, 0.0))
    x, y = history.relative_to((0.0, 0.0, 0.0))
    verdict = judge(search.hypotheses(x, y), search.score(pose, x, y), 30.0)
    assert not verdict.unique and len(verdict.hypotheses) >= 3


def test_judge():
    a, b = Hypothesis(0, 0, 0, 100.0), Hypothesis(2, 0, 0, 60.0)
    near_a = Hypothesis(0.05, 0, 0.02, 99.0)
    assert judge([a, b], near_a, 30.0).unique
    v = judge([a, b], near_a, 50.0)
    assert not v.unique and [h.pose for h in v.hypotheses] == [a.pose, b.pose]
    v = judge([a, b], b, 30.0)   # the estimate is the worse place
    assert not v.unique and v.best == a and v.hypotheses == (a,)


def test_tracking_slam_finds_a_robot_carried_elsewhere():
    """Localization from a known start while the robot turns in place; after 2 s it is
    carried elsewhere: the fit collapses, SLAM says lost, the search finds the place, and
    SLAM is found there."""
    from botlab.messages import LidarScan
    from botlab.slam.slam import LOCALIZATION_ONLY, Slam

    world = load_world("obstacle_arena")
    believed, actual = (0.0, 0.0, 0.0), (-0.08, 1.9, 2.5)
    cfg = default_config().replace(slam={"start_x": believed[0], "start_y": believed[1],
                                         "start_theta": believed[2]})
    slam = Slam(cfg, LOCALIZATION_ONLY, known_map(world))
    angles = np.linspace(-math.pi, math.pi, 360, endpoint=False)
    results = []
    for k in range(80):
        t, turn = 100_000 * (k + 1), 0.05 * k
        slam.add_odometry(t - 50_000, (0.0, 0.0, turn - 0.025))
        at = believed if k < 20 else actual
        d, _ = cast_rays(world, at[0], at[1], angles + at[2] + turn, 5.0)
        scan = LidarScan(t, np.where(d > 0, d, 0.0), angles, np.full(angles.size, t, np.int64))
        slam.add_scan(scan)
        results += slam.add_odometry(t, (0.0, 0.0, turn))
    assert not any(r.lost for r in results[:19])
    assert any(r.lost for r in results[19:])
    last = results[-1]
    assert not last.lost
    assert math.hypot(last.pose[0] - actual[0], last.pose[1] - actual[1]) < 0.05
    assert abs(wrap_angle(last.pose[2] - (actual[2] + 0.05 * 79))) < math.radians(3)
