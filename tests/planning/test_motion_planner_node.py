"""The motion planner node over real LCM (memq, lockstep): goals in, paths out, re-planning when
the map blocks the path, the one-pose stop path, and ``botlab node`` registration."""

from __future__ import annotations

import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.messages import channels, pose_msg
from botlab.planning.astar import world_to_cell32
from botlab.planning.motion_planner_node import MotionPlannerNode
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.registry import create
from botlab.maps.grid import OccupancyGrid


def _room(door_open: bool = True, second_door: bool = False) -> OccupancyGrid:
    """4 m x 2 m room, a wall at x = 2 m with a door at y 0.7-1.3 m (and one at 1.5-1.9 m)."""
    grid = OccupancyGrid.empty(80, 40, 0.05, 0.0, 0.0)
    grid.cells[:] = -100
    grid.cells[0, :] = grid.cells[-1, :] = grid.cells[:, 0] = grid.cells[:, -1] = 100
    grid.cells[:, 40] = 100
    if door_open:
        grid.cells[14:26, 40] = -100
    if second_door:
        grid.cells[29:39, 40] = -100
    return grid


def _map_msg(grid: OccupancyGrid, utime: int) -> msgs.occupancy_grid_t:
    m = msgs.occupancy_grid_t()
    m.utime, m.origin_x, m.origin_y, m.meters_per_cell = utime, grid.origin_x, grid.origin_y, grid.meters_per_cell
    m.width, m.height, m.num_cells = grid.width, grid.height, grid.width * grid.height
    m.cells = grid.cells.ravel().tolist()
    return m


def _request(x: float, y: float, require: bool = True) -> msgs.planner_request_t:
    r = msgs.planner_request_t()
    r.utime, r.goal, r.require_plan = 0, pose_msg(0, x, y, 0.0), require
    return r


@pytest.fixture
def rig():
    node = MotionPlannerNode(default_config())
    runner = LockstepRunner([node])
    paths: list[msgs.robot_path_t] = []
    runner.bus.subscribe(channels.CONTROLLER_PATH, msgs.robot_path_t, paths.append)
    return node, runner, paths


def _send(runner, channel, msg, seconds: float = 0.05):
    """Publish, deliver (the runner delivers only around its own events), run ``seconds``."""
    runner.bus.publish(channel, msg)
    runner.bus.handle_pending()
    runner.run_for(seconds)


def test_a_request_is_planned_from_the_slam_pose_on_the_slam_map(rig):
    node, runner, paths = rig
    _send(runner, channels.PATH_REQUEST, _request(3.5, 1.0))   # before map and pose: waits
    assert paths == [] and node.pending
    _send(runner, channels.SLAM_MAP, _map_msg(_room(), 1))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 0.5, 0.5, 0.0))
    assert len(paths) == 1
    path = paths[0]
    assert (path.path[0].x, path.path[0].y) == pytest.approx((0.5, 0.5))
    assert (path.path[-1].x, path.path[-1].y) == pytest.approx((3.5, 1.0))
    assert path.path_length == len(path.path) >= 2


def test_a_gui_goal_in_a_wall_gives_the_stop_path(rig):
    node, runner, paths = rig
    _send(runner, channels.SLAM_MAP, _map_msg(_room(), 1))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 0.5, 0.5, 0.0))
    _send(runner, channels.BOTGUI_GOAL, pose_msg(0, 2.0, 0.3, 0.0))
    assert len(paths) == 1 and paths[0].path_length == 1
    assert (paths[0].path[0].x, paths[0].path[0].y) == pytest.approx((0.5, 0.5))
    assert "is in a wall" in node.log[-1][1]


def test_a_failed_optional_request_keeps_the_current_path(rig):
    node, runner, paths = rig
    _send(runner, channels.SLAM_MAP, _map_msg(_room(), 1))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 0.5, 0.5, 0.0))
    _send(runner, channels.PATH_REQUEST, _request(3.5, 1.0))
    _send(runner, channels.PATH_REQUEST, _request(9.0, 1.0, require=False))
    assert len(paths) == 1 and node.goal == (3.5, 1.0, 0.0)


def test_re_plans_through_the_other_door_when_the_map_closes_the_first(rig):
    node, runner, paths = rig
    _send(runner, channels.SLAM_MAP, _map_msg(_room(second_door=True), 1))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 0.5, 1.0, 0.0))
    _send(runner, channels.PATH_REQUEST, _request(3.5, 1.0))
    assert len(paths) == 1
    closed = _room(door_open=False, second_door=True)
    _send(runner, channels.SLAM_MAP, _map_msg(closed, 2), seconds=1.5)  # a re-plan period
    assert len(paths) == 2
    new = paths[1]
    assert (new.path[0].x, new.path[0].y) == pytest.approx((0.5, 1.0))
    cells = [world_to_cell32(p.x, p.y, 0.0, 0.0, 0.05) for p in new.path]
    assert max(c[1] for c in cells) >= 29  # through the second door (y > 1.45 m)
    assert "the map blocks the path" in node.log[-1][1]
    # the map changing elsewhere does not re-plan
    again = closed.copy()
    again.cells[2, 70] = 100
    _send(runner, channels.SLAM_MAP, _map_msg(again, 3), seconds=1.5)
    assert len(paths) == 2


def test_a_blocked_path_with_no_way_round_stops_the_robot(rig):
    node, runner, paths = rig
    _send(runner, channels.SLAM_MAP, _map_msg(_room(), 1))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 0.5, 1.0, 0.0))
    _send(runner, channels.PATH_REQUEST, _request(3.5, 1.0))
    _send(runner, channels.SLAM_MAP, _map_msg(_room(door_open=False), 2), seconds=1.5)
    assert [p.path_length for p in paths][-1] == 1 and node.goal is None


def test_the_goal_is_done_when_the_robot_is_there(rig):
    node, runner, paths = rig
    _send(runner, channels.SLAM_MAP, _map_msg(_room(), 1))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 0.5, 1.0, 0.0))
    _send(runner, channels.PATH_REQUEST, _request(1.5, 1.0))
    _send(runner, channels.SLAM_POSE, pose_msg(0, 1.49, 1.0, 0.0), seconds=1.5)
    assert node.goal is None and node.log[-1][1] == "goal reached"


def test_registered_for_botlab_node():
    assert isinstance(create("motion_planner", default_config()), MotionPlannerNode)


def test_a_malformed_map_is_ignored(rig):
    node, runner, paths = rig
    bad = _map_msg(_room(), 1)
    bad.width = 79
    _send(runner, channels.SLAM_MAP, bad)
    assert node.grid is None and node.rejected[channels.SLAM_MAP] == 1
