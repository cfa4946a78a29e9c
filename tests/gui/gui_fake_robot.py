"""A small kinematic MBot in a walled room that publishes the channels the GUI draws, with real
LCM messages: TRUE_POSE / ODOMETRY / SLAM_POSE, LIDAR (robot convention: clockwise angles),
SLAM_MAP, SLAM_PARTICLES, MBOT_WHEEL_SPEEDS and EXPLORATION_STATUS (answering
EXPLORATION_COMMAND). It drives by MBOT_MOTOR_COMMAND (trans_v, angular_v). Tests use it where
they need a robot that answers quickly and predictably; the end-to-end tests use botlab.sim.
"""

from __future__ import annotations

import math

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.messages import channels, lidar_cw_angles, pose_msg
from botlab.runtime.node import Node
from botlab.maps.grid import OccupancyGrid


def room_grid(half: float = 2.0, mpc: float = 0.05) -> OccupancyGrid:
    """A square room of side ``2 * half`` m centred on (0, 0), walls one cell thick, a pillar
    at (1, 0.5); free inside, unknown outside."""
    n = int(round(2 * (half + 0.5) / mpc))
    grid = OccupancyGrid.empty(n, n, mpc)
    x, y = grid.cell_to_world(*np.meshgrid(np.arange(n), np.arange(n)))
    inside = (np.abs(x) < half) & (np.abs(y) < half)
    wall = (np.abs(x) < half + mpc) & (np.abs(y) < half + mpc) & ~inside
    pillar = (np.abs(x - 1.0) < 0.2) & (np.abs(y - 0.5) < 0.2)
    grid.cells[inside] = -100
    grid.cells[wall | pillar] = 100
    return grid


class FakeRobot(Node):
    name = "fake_robot"

    def __init__(self, grid: OccupancyGrid | None = None, pose=(-1.0, -1.0, 0.0),
                 num_particles: int = 1000, rays: int = 180, seed: int = 0) -> None:
        super().__init__()
        self.grid = grid or room_grid()
        self.x, self.y, self.theta = pose
        self.v = self.w = 0.0
        self.last_cmd = -10**12
        self.num_particles, self.rays = num_particles, rays
        self.rng = np.random.default_rng(seed)
        self.exploring_state = None
        self.subscribe(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t, self._on_cmd)
        self.subscribe(channels.EXPLORATION_COMMAND, msgs.exploration_command_t, self._on_explore)
        self.every(0.02, self._step)
        self.every(0.1, self._scan)
        self.every(0.1, self._particles)
        self.every(1.0, self._map)

    def _on_cmd(self, m) -> None:
        self.v, self.w, self.last_cmd = float(m.trans_v), float(m.angular_v), self.now()

    def _on_explore(self, m) -> None:
        state, status = {m.START: (1, 0), m.STOP: (4, 2), m.RESET: (0, 0)}.get(m.command, (0, 2))
        s = msgs.exploration_status_t()
        s.utime, s.state, s.status = self.now(), state, status
        self.publish(channels.EXPLORATION_STATUS, s)

    def _free(self, x: float, y: float) -> bool:
        cx, cy = self.grid.world_to_cell(x, y)
        return self.grid.in_grid(cx, cy) and self.grid.cells[cy, cx] < 0

    def _step(self, utime: int) -> None:
        dt = 0.02
        if utime - self.last_cmd > 500_000:  # the firmware's command timeout
            self.v = self.w = 0.0
        th = self.theta + self.w * dt
        nx = self.x + self.v * dt * math.cos(th)
        ny = self.y + self.v * dt * math.sin(th)
        if self._free(nx, ny):
            self.x, self.y = nx, ny
        self.theta = math.atan2(math.sin(th), math.cos(th))
        self.publish(channels.TRUE_POSE, pose_msg(utime, self.x, self.y, self.theta))
        self.publish(channels.ODOMETRY, pose_msg(utime, self.x + 0.02, self.y - 0.01, self.theta,
                                                 msgs.odometry_t))
        self.publish(channels.SLAM_POSE, pose_msg(utime, self.x + 0.005, self.y, self.theta))
        ws = msgs.mbot_wheel_speeds_t()
        ws.utime = utime
        ws.left_speed = ws.left_setpoint = self.v - self.w * 0.0775
        ws.right_speed = ws.right_setpoint = self.v + self.w * 0.0775
        self.publish(channels.MBOT_WHEEL_SPEEDS, ws)

    def _scan(self, utime: int) -> None:
        ccw = np.linspace(0, 2 * math.pi, self.rays, endpoint=False)
        steps = np.arange(0.05, 6.0, 0.02)
        a = self.theta + ccw
        xs = self.x + np.outer(np.cos(a), steps)
        ys = self.y + np.outer(np.sin(a), steps)
        cx, cy = self.grid.world_to_cell(xs, ys)
        inside = self.grid.in_grid(cx, cy)
        hit = np.zeros_like(inside)
        hit[inside] = self.grid.cells[cy[inside], cx[inside]] > 0
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), len(steps) - 1)
        m = msgs.lidar_t()
        m.utime, m.num_ranges = utime, self.rays
        m.ranges = steps[first].tolist()
        m.thetas = lidar_cw_angles(ccw).tolist()
        m.times = [utime] * self.rays
        m.intensities = [1.0] * self.rays
        self.publish(channels.LIDAR, m)

    def _particles(self, utime: int) -> None:
        m = msgs.particles_t()
        m.utime, m.num_particles = utime, self.num_particles
        xy = self.rng.normal([self.x, self.y], 0.05, (self.num_particles, 2))
        th = self.theta + self.rng.normal(0, 0.05, self.num_particles)
        for (x, y), t in zip(xy, th):
            p = msgs.particle_t()
            p.pose = pose_msg(utime, x, y, t)
            p.parent_pose = p.pose
            p.weight = 1.0 / self.num_particles
            m.particles.append(p)
        self.publish(channels.SLAM_PARTICLES, m)

    def _map(self, utime: int) -> None:
        g = self.grid
        m = msgs.occupancy_grid_t()
        m.utime, m.origin_x, m.origin_y, m.meters_per_cell = utime, g.origin_x, g.origin_y, g.meters_per_cell
        m.width, m.height, m.num_cells = g.width, g.height, g.width * g.height
        m.cells = g.cells.ravel().tolist()
        self.publish(channels.SLAM_MAP, m)
