"""Runs of a path follower, and how far dead reckoning drifted (drive-square, UMBmark, waypoints).

For each run: stand still ``pause_s`` (``first_pause_s`` before the first: the firmware
estimates its gyro bias, better the longer it stands), build the run's
path from the current odometry pose, publish it on ``CONTROLLER_PATH``, and wait for the motion
controller to finish: its exact zero ``MBOT_MOTOR_COMMAND`` after moving (a following controller
never commands exactly zero). Then stand still again and record the end poses.

Besides the firmware's ``ODOMETRY`` (and ``SLAM_POSE`` when SLAM runs, ``TRUE_POSE`` in
simulation) it keeps two odometries
of its own from ``MBOT_ENCODERS`` and ``MBOT_IMU``, one plain and one gyrodometry, so one drive
compares them on the same wheel motion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.control.encoder_speed import EncoderSpeed
from botlab.control.odometry import Odometry
from botlab.messages import channels, pose_msg
from botlab.runtime.node import Node

Pose = tuple[float, float, float]
ESTIMATES = ("odometry", "plain", "gyro", "true_pose", "slam_pose")


@dataclass
class Run:
    path: list[Pose]
    start: dict[str, Pose] = field(default_factory=dict)   # estimate -> pose at the start
    end: dict[str, Pose] = field(default_factory=dict)
    start_utime: int = 0
    end_utime: int = 0
    timed_out: bool = False


class PathRunNode(Node):
    name = "path_run"

    def __init__(self, config: Config, make_paths: list[Callable[[Pose], list[Pose]]],
                 pause_s: float = 1.5, first_pause_s: float = 5.0, run_timeout_s: float = 300.0) -> None:
        super().__init__()
        self.config = config
        self.make_paths = list(make_paths)
        self.pause_us, self.timeout_us = round(pause_s * 1e6), round(run_timeout_s * 1e6)
        self.first_pause_us = round(first_pause_s * 1e6)
        self.runs: list[Run] = []
        self.done = False
        self.poses: dict[str, Pose | None] = dict.fromkeys(ESTIMATES)
        self.trace: list[tuple] = []   # (t s since start, odometry pose, true pose or None)
        self._odo = {key: Odometry(config.replace(odometry={"use_gyrodometry": gyro}).odometry,
                                   config.robot.wheel_base)
                     for key, gyro in (("plain", False), ("gyro", True))}
        self._speed = EncoderSpeed(config.robot)
        self._gyro: tuple[int, float] | None = None           # (utime, z rate rad/s)
        self._pending: tuple[int, float, float, float] | None = None  # (utime, dt, dl, dr)
        self._state = "pause"
        self._since = 0
        self._moved = False
        self._t0 = 0
        self.subscribe(channels.ODOMETRY, msgs.odometry_t, lambda m: self._on_pose("odometry", m))
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, lambda m: self._on_pose("true_pose", m))
        self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, lambda m: self._on_pose("slam_pose", m))
        self.subscribe(channels.MBOT_ENCODERS, msgs.mbot_encoder_t, self._on_encoders)
        self.subscribe(channels.MBOT_IMU, msgs.mbot_imu_t, self._on_imu)
        self.subscribe(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t, self._on_command)
        self.every(0.05, self._tick)

    def start(self, utime: int) -> None:
        self._t0 = self._since = utime

    def _on_pose(self, key: str, m) -> None:
        first = self.poses[key] is None
        self.poses[key] = (m.x, m.y, m.theta)
        if key == "odometry" and first:
            # Start our own odometries where the firmware's is, so all are in one frame.
            for odo in self._odo.values():
                odo.reset(m.x, m.y, m.theta)
            self.poses["plain"] = self.poses["gyro"] = self.poses["odometry"]
        if key == "odometry":
            self.trace.append(((self.now() - self._t0) * 1e-6, self.poses["odometry"], self.poses["true_pose"]))

    def _on_imu(self, m) -> None:
        self._gyro = (int(m.utime), float(m.gyro[2]))
        if self._pending is not None and self._pending[0] == self._gyro[0]:
            self._integrate()

    def _on_encoders(self, m) -> None:
        if self._pending is not None:   # no IMU sample with its stamp came: use the latest
            self._integrate()
        got = self._speed.update(m.utime, m.leftticks, m.rightticks)
        if got is None or self.poses["odometry"] is None:
            return
        self._pending = (int(m.utime), *got)
        if self._gyro is not None and self._gyro[0] == m.utime:
            self._integrate()

    def _integrate(self) -> None:
        """Advance both odometries by the pending encoder interval, with the gyro sample of the
        same stamp when there is one (the firmware reads both in one step)."""
        assert self._pending is not None  # both callers check that an interval is pending
        _, dt, dl, dr = self._pending
        self._pending = None
        gyro_z = self._gyro[1] if self._gyro is not None else None
        for key, odo in self._odo.items():
            self.poses[key] = odo.update(dl, dr, gyro_z, dt)

    def _on_command(self, m) -> None:
        if self._state != "run":
            return
        if m.trans_v != 0.0 or m.angular_v != 0.0:
            self._moved = True
        elif self._moved:
            self._finish(self.now(), timed_out=False)

    def _snapshot(self) -> dict[str, Pose]:
        return {k: v for k, v in self.poses.items() if v is not None}

    def _finish(self, utime: int, timed_out: bool) -> None:
        run = self.runs[-1]
        run.timed_out = timed_out
        run.end_utime = utime
        self._state, self._since = "settle", utime
        if timed_out:  # stop the controller: an empty path
            self._publish_path(utime, [])

    def _publish_path(self, utime: int, path: list[Pose]) -> None:
        m = msgs.robot_path_t()
        m.utime = utime
        m.path = [pose_msg(utime, *p) for p in path]
        m.path_length = len(m.path)
        self.publish(channels.CONTROLLER_PATH, m)

    def _tick(self, utime: int) -> None:
        if self.done:
            return
        if self._state == "pause":
            pause = self.first_pause_us if not self.runs else self.pause_us
            if utime - self._since >= pause and self.poses["odometry"] is not None:
                start = self.poses["odometry"]
                path = self.make_paths[len(self.runs)](start)
                self.runs.append(Run(path, start=self._snapshot(), start_utime=utime))
                self._state, self._moved, self._since = "run", False, utime
                self._publish_path(utime, path)
        elif self._state == "run":
            if utime - self._since > self.timeout_us:
                self._finish(utime, timed_out=True)
        elif self._state == "settle" and utime - self._since >= self.pause_us // 2:
            self.runs[-1].end = self._snapshot()
            if len(self.runs) == len(self.make_paths):
                self.done = True
            else:
                self._state, self._since = "pause", utime
