"""Teleop speeds, the odometry-frame path of a modified click, and where maps may be saved."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from botlab.config import default_config
from botlab.errors import BotlabError
from botlab.gui.commands import map_save_path, odometry_goal_path, teleop_command

ROBOT = default_config().robot


def test_teleop_forward_turn_and_trim():
    assert teleop_command(1, 0, 0.3, 0.0, ROBOT) == pytest.approx((0.3, 0.0))
    assert teleop_command(-1, 0, 0.3, 0.0, ROBOT) == pytest.approx((-0.3, 0.0))
    v, w = teleop_command(0, 1, 0.1, 0.0, ROBOT)  # turn left in place: wheels at -0.1 / +0.1
    assert v == pytest.approx(0.0) and w == pytest.approx(0.2 / ROBOT.wheel_base)
    v, w = teleop_command(1, 0, 0.3, 0.1, ROBOT)  # right wheel 10 % faster: veers left
    assert v == pytest.approx(0.315) and w == pytest.approx(0.03 / ROBOT.wheel_base)
    assert teleop_command(0, 0, 0.5, 0.2, ROBOT) == (0.0, 0.0)


@given(st.floats(-1, 1), st.floats(-1, 1), st.floats(0, 2), st.floats(-0.5, 0.5))
def test_teleop_stays_within_the_robot_limits(f, t, speed, trim):
    v, w = teleop_command(f, t, speed, trim, ROBOT)
    assert abs(v) <= ROBOT.max_forward_speed + 1e-12 and abs(w) <= ROBOT.max_turn_speed + 1e-12


def test_odometry_goal_without_slam_is_the_click():
    path = odometry_goal_path((1.0, 1.0), (0.0, 0.0, 0.3), None)
    assert path.path_length == 2
    a, b = path.path
    assert (a.x, a.y) == (0.0, 0.0) and (b.x, b.y) == pytest.approx((1.0, 1.0))
    assert a.theta == pytest.approx(math.pi / 4) and b.theta == pytest.approx(math.pi / 4)


@given(st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3), st.floats(-3.1, 3.1),
       st.floats(-3, 3), st.floats(-3, 3), st.floats(-3.1, 3.1))
def test_odometry_goal_keeps_the_click_relative_to_the_robot(gx, gy, sx, sy, sth, ox, oy, oth):
    """The click's distance and bearing from the robot are the same in both frames."""
    path = odometry_goal_path((gx, gy), (ox, oy, oth), (sx, sy, sth))
    target = path.path[1]
    d_map = math.hypot(gx - sx, gy - sy)
    assert math.hypot(target.x - ox, target.y - oy) == pytest.approx(d_map, abs=1e-4)
    if d_map > 1e-3:
        bearing_map = math.atan2(gy - sy, gx - sx) - sth
        bearing_odom = math.atan2(target.y - oy, target.x - ox) - oth
        assert math.cos(bearing_map - bearing_odom) == pytest.approx(1.0, abs=1e-5)


def test_map_names_stay_in_the_folder(tmp_path):
    assert map_save_path(tmp_path, "lab") == (tmp_path / "lab.map").resolve()
    assert map_save_path(tmp_path, "lab.png") == (tmp_path / "lab.png").resolve()
    for bad in ("../escape.map", "/etc/passwd", "a/b.map", ".hidden", "", "x" * 101, "a..map",
                "nul\0.map", "é.map", "sp ace.map"):
        with pytest.raises(BotlabError):
            map_save_path(tmp_path, bad)
