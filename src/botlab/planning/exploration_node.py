"""The exploration node: wires :class:`botlab.planning.exploration.Exploration` to channels.

Subscribes ``SLAM_MAP``, ``SLAM_POSE``, ``SLAM_STATUS`` (pauses while lost) and
``EXPLORATION_COMMAND`` (start / stop / reset / save map, from the GUI); publishes the path on
``CONTROLLER_PATH`` and ``EXPLORATION_STATUS`` at its rate. On completion (and on a save-map
command) it writes the latest map, atomically, to ``map_path`` when one is given.
"""

from __future__ import annotations

from pathlib import Path

import mbot_lcm_msgs as msgs
from botlab.config import Config
from botlab.messages import channels, path_message
from botlab.planning.exploration import Exploration, State, Status, stop_path
from botlab.runtime.node import Node
from botlab.maps.grid import OccupancyGrid


class ExplorationNode(Node):
    """Frontier exploration that returns home (the lab's ``exploration`` program)."""

    name = "exploration"

    def __init__(self, config: Config, team_number: int = 0, map_path: str | Path | None = None,
                 autostart: bool = True) -> None:
        super().__init__()
        self.core = Exploration(config)
        self.team_number = team_number
        self.map_path = Path(map_path) if map_path else None
        self.running = autostart
        self.grid: OccupancyGrid | None = None
        self.map_utime: int | None = None
        self.pose: tuple[float, float, float] | None = None
        self.lost = False
        self.saved = False
        self.last: tuple[State, Status] = (State.INITIALIZING, Status.IN_PROGRESS)
        self.log: list[tuple[int, str]] = []
        self.subscribe(channels.SLAM_MAP, msgs.occupancy_grid_t, self.on_map)
        self.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, self.on_pose)
        self.subscribe(channels.SLAM_STATUS, msgs.slam_status_t, self.on_status)
        self.subscribe(channels.EXPLORATION_COMMAND, msgs.exploration_command_t, self.on_command)
        self.every(1.0 / config.exploration.rate_hz, self.tick)

    def on_map(self, m: msgs.occupancy_grid_t) -> None:
        # a malformed map never gets here (the node base drops it: botlab.runtime.validation)
        self.grid, self.map_utime = OccupancyGrid.from_message(m), m.utime

    def on_pose(self, m: msgs.pose_xyt_t) -> None:
        self.pose = (m.x, m.y, m.theta)

    def on_status(self, m: msgs.slam_status_t) -> None:
        self.lost = bool(m.lost)

    def on_command(self, m: msgs.exploration_command_t) -> None:
        cmd = msgs.exploration_command_t
        if m.command == cmd.START:
            self.running = True
        elif m.command == cmd.STOP:
            self.running = False
            if self.pose is not None:
                self.publish(channels.CONTROLLER_PATH, path_message(stop_path(self.pose), self.now()))
        elif m.command == cmd.RESET:
            self.core.reset()
            self.saved = False
            self.running = False
            if self.pose is not None:
                self.publish(channels.CONTROLLER_PATH, path_message(stop_path(self.pose), self.now()))
        elif m.command == cmd.SAVE_MAP:
            self.save_map()
        self.publish_status(self.now())

    def save_map(self) -> Path | None:
        if self.map_path is None or self.grid is None:
            return None
        self.grid.save_map(self.map_path)
        return self.map_path

    def publish_status(self, utime: int) -> None:
        s = msgs.exploration_status_t()
        s.utime, s.team_number = utime, self.team_number
        s.state, s.status = int(self.core.state), int(self.core.status())
        self.publish(channels.EXPLORATION_STATUS, s)

    def tick(self, utime: int) -> None:
        if self.running:
            decision = self.core.update(utime, self.grid, self.pose, self.lost, self.map_utime)
            if decision.path is not None:
                self.publish(channels.CONTROLLER_PATH, path_message(decision.path, utime))
            if decision.reason:
                self.log.append((utime, decision.reason))
            if decision.state == State.COMPLETED_EXPLORATION and not self.saved:
                self.saved = True
                self.save_map()
        self.publish_status(utime)
