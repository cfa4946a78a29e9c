"""Hostile messages published to the running stack: SLAM still tracks, the controller still
drives, and the robot never moves unsafely.

In one process (memq, lockstep): an exploration mission runs for 12 simulated seconds, one kind
of hostile message is published (once, or as a flood for 2 s), and the mission runs 12 s more.
Between processes (udpm, ttl=0, a port of its own): the sim, SLAM, motion controller and
exploration nodes each in their own process, every kind published in turn from this one.
``BOTLAB_BUS_SAFETY_REPORT=FILE`` appends each case's figures to FILE (JSON lines).
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.messages import channels, pose_msg
from botlab.missions.explore import build_mission
from botlab.runtime.bus import Bus
from botlab.runtime.node import Node
from botlab.runtime.validation import RESYNC_QUIET
from botlab.sim.sim_node import SimNode
from botlab.runtime.lockstep import LockstepRunner
from botlab.sim.worlds import load_world

NAN, INF = math.nan, math.inf
BIG_UTIME = 2 ** 62


def _path(points, utime=0):
    m = msgs.robot_path_t()
    m.utime = utime
    m.path = [pose_msg(utime, x, y, th) for x, y, th in points]
    m.path_length = len(m.path)
    return m


def _command(v, w, utime):
    m = msgs.mbot_motor_command_t()
    m.utime, m.trans_v, m.angular_v = utime, v, w
    return m


def _reset(x, y, th):
    m = msgs.reset_odometry_t()
    m.x, m.y, m.theta = x, y, th
    return m


def _map(width, height, cells, utime):
    m = msgs.occupancy_grid_t()
    m.utime, m.origin_x, m.origin_y, m.meters_per_cell = utime, 0.0, 0.0, 0.05
    m.width, m.height, m.num_cells, m.cells = width, height, len(cells), cells
    return m


# kind -> (channel, message at node time t (us), seconds to flood it every 10 ms; 0: once)
HOSTILE = {
    "odometry_utime_2^62": (channels.ODOMETRY, lambda t: pose_msg(BIG_UTIME, 0.0, 0.0, 0.0, t=msgs.odometry_t), 0),
    "odometry_utime_0": (channels.ODOMETRY, lambda t: pose_msg(0, 3.0, 3.0, 1.0, t=msgs.odometry_t), 0),
    # stamped now, within the coordinate bound: a pose the wheels cannot have reached
    "odometry_1km_off": (channels.ODOMETRY, lambda t: pose_msg(t, 1000.0, -1000.0, 0.0, t=msgs.odometry_t), 0),
    "odometry_1km_off_flood": (channels.ODOMETRY, lambda t: pose_msg(t, -1000.0, 500.0, 0.0, t=msgs.odometry_t), 2.0),
    "reset_odometry_nan": (channels.RESET_ODOMETRY, lambda t: _reset(NAN, 0.0, 0.0), 0),
    "reset_odometry_inf": (channels.RESET_ODOMETRY, lambda t: _reset(0.0, INF, -INF), 0),
    "path_nan_waypoint": (channels.CONTROLLER_PATH, lambda t: _path([(0.0, 0.0, 0.0), (NAN, 1.0, 0.0)], t), 0),
    "path_inf_waypoint": (channels.CONTROLLER_PATH, lambda t: _path([(0.0, 0.0, 0.0), (1.0, INF, 0.0)], t), 0),
    "slam_pose_nan": (channels.SLAM_POSE, lambda t: pose_msg(t, NAN, NAN, NAN), 0),
    "slam_pose_utime_2^62": (channels.SLAM_POSE, lambda t: pose_msg(BIG_UTIME, 5.0, 5.0, 0.0), 0),
    "motor_command_nan_flood": (channels.MBOT_MOTOR_COMMAND, lambda t: _command(NAN, 1.5, t), 2.0),
    "motor_command_inf_flood": (channels.MBOT_MOTOR_COMMAND, lambda t: _command(INF, -INF, t), 2.0),
    "slam_pose_zero_flood_utime_0": (channels.SLAM_POSE, lambda t: pose_msg(0, 0.0, 0.0, 0.0), 2.0),
    # stamped now: nothing tells it from SLAM's own, and the stack must still recover
    "slam_pose_zero_flood_utime_now": (channels.SLAM_POSE, lambda t: pose_msg(t, 0.0, 0.0, 0.0), 2.0),
    "lidar_nan_ranges": (channels.LIDAR, lambda t: _scan(t, NAN), 0),
    "slam_map_lying_size": (channels.SLAM_MAP, lambda t: _map(100000, 100000, [0] * 10, t), 0),
}


def _scan(utime, value):
    m = msgs.lidar_t()
    m.utime, m.num_ranges = utime, 100
    m.ranges = [value] * 100
    m.thetas = [2 * math.pi * k / 100 for k in range(100)]
    m.times = [utime] * 100
    m.intensities = [0.0] * 100
    return m


class Watch(Node):
    """What the robot did: true poses, SLAM's estimate (read from the node every 0.1 s: a hostile
    SLAM_POSE on the bus is not SLAM's), and every motor command on the bus."""

    name = "watch"

    def __init__(self, slam=None) -> None:
        super().__init__()
        self.true: list[tuple[int, float, float]] = []
        self.slam: list[tuple[int, float, float]] = []
        # every motor command on the bus, unchecked (the hostile ones too)
        self.commands: list[tuple[int, float, float]] = []
        if slam is not None:
            self.every(0.1, lambda t: self.slam.append((t, *slam.slam.filter.estimate.pose[:2])))

    def attach(self, bus, clock, call_at=None) -> None:
        super().attach(bus, clock, call_at)
        bus.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, lambda m: self.true.append((self.now(), m.x, m.y)))
        bus.subscribe(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t,
                      lambda m: self.commands.append((self.now(), m.trans_v, m.angular_v)))


def moved(true: list[tuple[int, float, float]], t0: int, t1: int) -> float:
    """Distance (m) the true pose travelled between t0 and t1 (us)."""
    pts = [(x, y) for t, x, y in true if t0 <= t <= t1]
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))


def pose_error(watch: Watch, after: int) -> float:
    """The largest distance (m) between SLAM's pose and the true pose from ``after`` (us) on,
    SLAM's pose paired with the true pose nearest before it."""
    true = [(t, x, y) for t, x, y in watch.true]
    worst, i = 0.0, 0
    for t, x, y in watch.slam:
        if t < after:
            continue
        while i + 1 < len(true) and true[i + 1][0] <= t:
            i += 1
        if math.isfinite(x) and math.isfinite(y):
            worst = max(worst, math.hypot(x - true[i][1], y - true[i][2]))
        else:
            worst = math.inf
    return worst


def _report(figures: dict) -> None:
    path = os.environ.get("BOTLAB_BUS_SAFETY_REPORT")
    if path:
        with open(path, "a") as fh:
            fh.write(json.dumps(figures) + "\n")


class Hostile(Node):
    """Publishes one hostile kind at ``at_s`` (once, or every 10 ms for ``flood_s``)."""

    name = "hostile"

    def __init__(self, kind: str, at_s: float) -> None:
        super().__init__()
        self.channel, self.make, self.flood_s = HOSTILE[kind]
        self.at = round(at_s * 1e6)
        self.sent = 0

    def start(self, utime: int) -> None:
        self.call_at(self.at, self._send)

    def _send(self, utime: int) -> None:
        self.publish(self.channel, self.make(utime))
        self.sent += 1
        if utime + 10_000 <= self.at + self.flood_s * 1e6:
            self.call_at(utime + 10_000, self._send)


AT_S, AFTER_S = 12.0, 12.0


@pytest.mark.parametrize("kind", sorted(HOSTILE))
def test_the_stack_survives_a_hostile_message(kind):
    m = build_mission(default_config(), load_world("maze:1:4x4"), 0, None, record=False)
    watch = m.runner.add(Watch(m.slam))
    hostile = m.runner.add(Hostile(kind, AT_S))
    m.runner.run_for(AT_S + AFTER_S)
    at = hostile.at
    channel = hostile.channel
    # the hostile message never reached a node's state: every subscriber dropped it
    takers = [n for n in m.runner.nodes if channel in n.subscribed_channels and n is not watch]
    if not kind.endswith("utime_now"):
        assert takers and all(n.rejected[channel] == hostile.sent for n in takers), \
            {n.name: n.rejected[channel] for n in takers}
    error = pose_error(watch, at)
    moved_after = moved(watch.true, at + 2_000_000, at + round(AFTER_S * 1e6))
    # the stack's own commands stayed finite; the hostile ones moved nothing on their own
    own = [c for c in watch.commands if not (at <= c[0] <= at + hostile.flood_s * 1e6 + 10_000)]
    figures = {"bus": "memq", "kind": kind, "sent": hostile.sent,
               "slam_error_after_m": round(error, 4), "moved_after_m": round(moved_after, 3),
               "collisions": int(m.sim.sim.collisions), "rejected": {n.name: n.rejected[channel] for n in takers}}
    _report(figures)
    assert error < 0.15, figures                     # SLAM still tracks
    assert moved_after > 0.5, figures                # the controller still drives
    assert m.sim.sim.collisions == 0, figures        # and never into a wall
    assert all(math.isfinite(v) and math.isfinite(w) for _, v, w in own)


def test_an_odometry_reset_far_away_moves_neither_slam_nor_its_map():
    """A valid ``RESET_ODOMETRY`` to (500, -300) m mid-mission: the firmware's odometry restarts
    there; the nodes follow the new track once it holds (quiet 1 s, consistent), and SLAM takes the
    reset for no motion: its pose stays near the truth and its map does not grow toward it. While
    the new track is held back SLAM has no odometry, so a robot driving then is tracked by its scans
    alone for that second: off by up to its speed times it, then back on the truth."""
    m = build_mission(default_config(), load_world("maze:1:4x4"), 0, None, record=False)
    watch = m.runner.add(Watch(m.slam))
    m.runner.run_for(AT_S)
    cells = m.slam.slam.grid.cells.size
    m.runner.bus.publish(channels.RESET_ODOMETRY, _reset(500.0, -300.0, 2.0))
    m.runner.run_for(AFTER_S)
    at = round(AT_S * 1e6)
    error = pose_error(watch, at)
    settled = pose_error(watch, at + round((RESYNC_QUIET + 2.0) * 1e6))
    moved_after = moved(watch.true, at + 2_000_000, m.runner.utime)
    figures = {"bus": "memq", "kind": "reset_odometry_500m", "slam_error_after_m": round(error, 4),
               "slam_error_settled_m": round(settled, 4),
               "moved_after_m": round(moved_after, 3), "odometry_resets": m.slam.slam.odometry.resets,
               "map_cells_before": cells, "map_cells_after": int(m.slam.slam.grid.cells.size)}
    _report(figures)
    assert m.slam.slam.odometry.resets == 1, figures
    blind = default_config().motion_controller.max_forward_speed * RESYNC_QUIET
    assert error < 0.1 + blind and settled < 0.1, figures
    assert moved_after > 0.5, figures
    assert m.slam.slam.grid.cells.size <= 4 * cells, figures
    assert m.sim.sim.collisions == 0, figures


class Flood(Node):
    """A motor command every 10 ms."""

    name = "flood"

    def __init__(self, command) -> None:
        super().__init__()
        self.command = command
        self.every(0.01, lambda t: self.publish(channels.MBOT_MOTOR_COMMAND, _command(*command, t)))


@pytest.mark.parametrize("command", [(NAN, 1.5), (INF, 0.0), (0.0, -INF), (NAN, NAN)])
def test_non_finite_motor_commands_never_move_the_wheels(command):
    """With nothing else driving, a 3 s flood of non-finite commands moves the robot 0 m."""
    sim = SimNode(default_config(), load_world("square"), seed=0)
    watch = Watch()
    runner = LockstepRunner([sim, watch, Flood(command)])
    runner.run_for(3.0)
    distance = moved(watch.true, 0, runner.utime)
    _report({"bus": "memq", "kind": f"motor_command_flood_{command}", "commands": len(watch.commands),
             "moved_m": distance})
    assert len(watch.commands) >= 290 and sim.rejected[channels.MBOT_MOTOR_COMMAND] == len(watch.commands)
    assert distance == 0.0


def test_the_firmware_stops_on_a_non_finite_command_past_the_bus():
    """Even handed to the firmware directly (no validation before it), a non-finite command is
    a stop."""
    sim = SimNode(default_config(), load_world("square"), seed=0)
    watch = Watch()
    runner = LockstepRunner([sim, watch])
    runner.run_for(0.1)
    sim.firmware.on_motor_command(0.3, 0.0, runner.utime)
    runner.run_for(0.5)
    assert moved(watch.true, 0, runner.utime) > 0.02
    for v, w in [(NAN, 1.5), (0.2, INF)]:
        sim.firmware.on_motor_command(v, w, runner.utime)
        sim.firmware.on_pwm_command(NAN, 0.5, runner.utime)
    t0 = runner.utime
    runner.run_for(1.0)
    assert moved(watch.true, t0 + 300_000, runner.utime) < 1e-3  # stopped once the wheels spun down
    assert all(map(math.isfinite, sim.sim.pose))


# ----- between processes: udpm ---------------------------------------------------------------

UDPM_URL = "udpm://239.255.76.67:7691?ttl=0"  # a port of its own: no other stack hears it


def test_the_stack_in_its_own_processes_survives_every_hostile_message():
    """sim, SLAM, motion controller and exploration each in its own process (botlab launch) on
    udpm; this process publishes every hostile kind in turn once the robot drives."""

    from botlab.runtime.realtime import wall_utime

    world = load_world("maze:1:4x4")
    x, y, th = world.start
    sets = ["sim.world=maze:1:4x4", f"slam.start_x={x}", f"slam.start_y={y}", f"slam.start_theta={th}"]
    argv = [sys.executable, "-m", "botlab", *(a for s in sets for a in ("--set", s)),
            "launch", "sim", "slam", "motion_controller", "exploration", "--url", UDPM_URL, "--json"]
    bus = Bus(UDPM_URL)
    true: list[tuple[int, float, float]] = []
    slam: list[tuple[int, float, float]] = []
    sent_slam: set[tuple[float, float]] = set()
    bus.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, lambda m: true.append((wall_utime(), m.x, m.y)))
    bus.subscribe(channels.SLAM_POSE, msgs.pose_xyt_t, lambda m: slam.append((wall_utime(), m.x, m.y)))
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def pump(seconds: float) -> None:
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            bus.handle(0.02)
            bus.handle_pending()

    try:
        t0 = time.monotonic()
        while not (len(true) > 2 and moved(true, 0, 2**62) > 0.2):
            assert proc.poll() is None and time.monotonic() - t0 < 240, "the stack did not start driving"
            pump(0.5)
        start = wall_utime()
        for kind in sorted(HOSTILE):
            channel, make, flood_s = HOSTILE[kind]
            t_end = time.monotonic() + max(flood_s / 2, 0.0)
            while True:
                m = make(wall_utime())
                if channel == channels.SLAM_POSE:
                    sent_slam.add((round(m.x, 3), round(m.y, 3)))
                bus.publish(channel, m)
                pump(0.01)
                if time.monotonic() >= t_end:
                    break
            pump(1.0)
        hostile_end = wall_utime()
        pump(10.0)
        assert proc.poll() is None, "a node died"
    finally:
        proc.send_signal(2)
        out, err = proc.communicate(timeout=60)
        bus.close()
    report = json.loads(out)
    assert all(n["stayed_up"] for n in report["nodes"]), report
    assert "Traceback" not in err, err
    own = [(t, x, y) for t, x, y in slam if (round(x, 3), round(y, 3)) not in sent_slam and math.isfinite(x)]
    w = Watch()
    w.true, w.slam = true, own
    error = pose_error(w, hostile_end + 2_000_000)
    speeds, last = [], None   # over steps of at least 50 ms (TRUE_POSE comes every 20 ms)
    for sample in true:
        if last is None or sample[0] - last[0] > 50_000:
            if last is not None:
                speeds.append(math.dist(last[1:], sample[1:]) / ((sample[0] - last[0]) / 1e6))
            last = sample
    figures = {"bus": "udpm", "kinds": len(HOSTILE), "slam_error_after_m": round(error, 4),
               "moved_during_and_after_m": round(moved(true, start, 2**62), 3),
               "moved_last_10_s_m": round(moved(true, hostile_end, 2**62), 3),
               "max_speed_m_s": round(max(speeds), 3)}
    _report(figures)
    assert error < 0.25, figures
    assert figures["moved_last_10_s_m"] > 0.3, figures
    assert figures["max_speed_m_s"] < 1.0, figures  # never faster than the robot can drive
