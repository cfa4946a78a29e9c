"""The path follower on an ideal unicycle, and its node over memq in lockstep."""

from __future__ import annotations

import math

import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.control.motion_controller import MotionController, Phase, forward_speed, turn_speed
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.messages import channels, pose_msg
from botlab.geometry import wrap_angle
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node

SQUARE = [(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0), (0, 0, 0)]


def _cfg(**changes):
    return default_config().replace(motion_controller=changes) if changes else default_config()


def _drive(mc: MotionController, pose, seconds: float, dt: float = 0.05):
    """Integrate an ideal unicycle under the controller; returns the final pose and the commands."""
    x, y, th = pose
    log = []
    for _ in range(int(seconds / dt)):
        v, w = mc.update((x, y, th))
        log.append((v, w))
        x += v * dt * math.cos(th + w * dt / 2)
        y += v * dt * math.sin(th + w * dt / 2)
        th = wrap_angle(th + w * dt)
        if mc.phase == Phase.DONE:
            break
    return (x, y, th), log


def test_speed_laws_clamp_between_min_and_max():
    c = _cfg().motion_controller
    assert forward_speed(0.0, c) == c.min_forward_speed
    assert forward_speed(100.0, c) == c.max_forward_speed
    assert turn_speed(1e-4, c) == c.min_turn_speed and turn_speed(-10.0, c) == -c.max_turn_speed
    assert turn_speed(0.0, c) == 0.0


def test_turn_then_straight_drives_the_square():
    c = _cfg(final_heading=True).motion_controller
    mc = MotionController(c)
    mc.set_path(SQUARE, (0, 0, 0))
    (x, y, th), log = _drive(mc, (0, 0, 0), 120)
    assert mc.phase == Phase.DONE
    assert math.hypot(x, y) < c.goal_tolerance + 0.01 and abs(th) < c.turn_tolerance
    # Turn-then-straight: it never drives forward while its heading is far off.
    assert any(v == 0 and w != 0 for v, w in log)
    assert log[-1] == (0.0, 0.0)


def test_slows_to_a_stop_only_at_the_last_waypoint():
    mc = MotionController(_cfg(max_forward_speed=0.3).motion_controller)
    line = [(0, 0, 0), (0.5, 0, 0), (1.0, 0, 0), (1.5, 0, 0)]
    mc.set_path(line, (0, 0, 0))
    x = 0.0
    speeds = {}
    while mc.phase != Phase.DONE and x < 2:
        v, _ = mc.update((x, 0.0, 0.0))
        speeds[round(x, 2)] = v
        x += v * 0.02
    near = [v for xx, v in speeds.items() if 0.45 < xx < 1.05]
    assert min(near) == pytest.approx(0.3)  # drives through the collinear waypoints at full speed
    assert x == pytest.approx(1.5, abs=0.04)
    assert speeds[max(speeds)] < 0.1


def test_smooth_mode_turns_while_driving():
    mc = MotionController(_cfg(mode="smooth").motion_controller)
    mc.set_path([(0, 0, 0), (1.0, 0.2, 0)], (0, 0, 0))
    v, w = mc.update((0.0, 0.0, 0.0))
    assert v > 0 and w > 0
    mct = MotionController(_cfg().motion_controller)
    mct.set_path([(0, 0, 0), (1.0, 0.2, 0)], (0, 0, 0))
    assert mct.update((0.0, 0.0, 0.0))[0] == 0.0


def test_new_path_replaces_and_empty_path_stops():
    mc = MotionController(_cfg().motion_controller)
    mc.set_path(SQUARE, (0, 0, 0))
    mc.set_path([(0, 0, 0), (0, -1, 0)], (0, 0, 0))
    v, w = mc.update((0.0, 0.0, 0.0))
    assert v == 0 and w < 0   # turning right toward (0, -1), not left toward the square
    mc.set_path([], (0, 0, 0))
    assert mc.update((0.0, 0.0, 0.0)) == (0.0, 0.0) and not mc.active


class _Unicycle(Node):
    """Ideal robot for the node test: integrates MBOT_MOTOR_COMMAND, publishes ODOMETRY at 50 Hz."""

    name = "unicycle"

    def __init__(self, publish_pose: bool = True) -> None:
        super().__init__()
        self.pose, self.cmd, self.publish_pose = [0.0, 0.0, 0.0], (0.0, 0.0), publish_pose
        self.commands: list[tuple[float, float]] = []
        self.subscribe(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t, self._on_cmd)
        self.every(0.02, self._tick)

    def _on_cmd(self, m) -> None:
        self.cmd = (m.trans_v, m.angular_v)
        self.commands.append(self.cmd)

    def _tick(self, utime: int) -> None:
        v, w = self.cmd
        x, y, th = self.pose
        self.pose = [x + v * 0.02 * math.cos(th), y + v * 0.02 * math.sin(th), wrap_angle(th + w * 0.02)]
        if self.publish_pose:
            self.publish(channels.ODOMETRY, pose_msg(utime, *self.pose, t=msgs.odometry_t))


def _path_msg(poses):
    m = msgs.robot_path_t()
    m.path = [pose_msg(0, *p) for p in poses]
    m.path_length = len(m.path)
    return m


def test_node_follows_a_path_from_odometry():
    robot = _Unicycle()
    node = MotionControllerNode(_cfg())
    runner = LockstepRunner([robot, node])
    runner.run_for(0.2)
    runner.bus.publish(channels.CONTROLLER_PATH, _path_msg([(0, 0, 0), (0.5, 0, 0), (0.5, 0.5, 0)]))
    runner.run_for(20, stop=lambda: node.phase == Phase.DONE)
    assert node.phase == Phase.DONE
    assert robot.pose[:2] == pytest.approx([0.5, 0.5], abs=0.04)
    assert robot.cmd == (0.0, 0.0)
    n = len(robot.commands)
    runner.run_for(1.0)
    assert len(robot.commands) == n  # silent when idle


def test_node_stops_when_its_pose_goes_stale():
    robot = _Unicycle()
    node = MotionControllerNode(_cfg())
    runner = LockstepRunner([robot, node])
    runner.run_for(0.2)
    runner.bus.publish(channels.CONTROLLER_PATH, _path_msg([(0, 0, 0), (2.0, 0, 0)]))
    runner.run_for(2.0)
    assert robot.cmd[0] > 0
    robot.publish_pose = False
    runner.run_for(1.0)
    assert robot.cmd == (0.0, 0.0) and not node.controller.active


def test_node_prefers_slam_pose_when_present():
    node = MotionControllerNode(_cfg())
    runner = LockstepRunner([node])
    runner.bus.publish(channels.ODOMETRY, pose_msg(0, 1.0, 0.0, 0.0, t=msgs.odometry_t))
    runner.run_for(0.1)
    assert node.current_pose() == (1.0, 0.0, 0.0)
    runner.bus.publish(channels.SLAM_POSE, pose_msg(0, 2.0, 0.0, 0.0))
    runner.run_for(0.1)
    assert node.current_pose() == (2.0, 0.0, 0.0)
    runner.run_for(0.6)
    assert node.current_pose() is None  # both stale
    runner.bus.publish(channels.ODOMETRY, pose_msg(0, 1.0, 0.0, 0.0, t=msgs.odometry_t))
    runner.run_for(0.06)  # SLAM_POSE still stale: back to ODOMETRY
    assert node.current_pose() == (1.0, 0.0, 0.0)
