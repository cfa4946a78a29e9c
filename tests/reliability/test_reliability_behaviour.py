"""Behaviour under faults: SLAM flags a kidnapping as lost and recovers without mapping from the
wrong pose; exploration stops the robot while SLAM is lost; the motion controller stops when
its pose goes stale or jumps; the firmware stops the wheels when commands stop coming."""

from __future__ import annotations

import math

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.control.motion_controller_node import MotionControllerNode
from botlab.messages import channels, pose_msg
from botlab.missions.explore import build_mission, install_mission_faults, run_mission
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.missions.faults import apply_preset, install_faults
from botlab.sim.sim_node import SimNode
from botlab.sim.worlds import load_world
from botlab.maps.grid import OccupancyGrid


class Tap(Node):
    """Records what the stack said: SLAM's status, the paths, the commands, the true pose."""

    name = "tap"

    def __init__(self) -> None:
        super().__init__()
        self.status: list[tuple[int, bool]] = []
        self.paths: list[tuple[int, int]] = []
        self.commands: list[tuple[int, float, float]] = []
        self.true: list[tuple[int, float, float]] = []
        self.subscribe(channels.SLAM_STATUS, msgs.slam_status_t, lambda m: self.status.append((self.now(), m.lost)))
        self.subscribe(channels.CONTROLLER_PATH, msgs.robot_path_t,
                       lambda m: self.paths.append((self.now(), m.path_length)))
        self.subscribe(channels.MBOT_MOTOR_COMMAND, msgs.mbot_motor_command_t,
                       lambda m: self.commands.append((self.now(), m.trans_v, m.angular_v)))
        self.subscribe(channels.TRUE_POSE, msgs.pose_xyt_t, lambda m: self.true.append((self.now(), m.x, m.y)))


def test_kidnapped_robot_slam_lost_exploration_stops_then_recovers():
    cfg = apply_preset(default_config(), "kidnap").replace(faults={"kidnap_time": 20.0})
    # one seeded kidnapping that SLAM recovers from (the share that recover: botlab evaluate)
    m = build_mission(cfg, load_world("maze:3:4x4"), 0, None, record=False)
    faults = install_faults(m.runner, m.config, 0, m.sim.sim)
    tap = m.runner.add(Tap())
    versions = []  # (lost, map version) as each scan's status goes out: after its mapping
    m.runner.add(_OnStatus(lambda st: versions.append((st.lost, m.slam.slam.map_version))))
    m.runner.run_for(32.0)
    k = faults.report()["kidnap"]
    assert k is not None and k["at_s"] == 20.0
    lost = [t for t, flag in tap.status if flag]
    assert lost and 20e6 <= lost[0] <= 21e6  # flagged within a second of the kidnapping
    assert k["recovered_after_s"] is not None and k["recovered_after_s"] < 10.0
    assert any(not flag for t, flag in tap.status if t > lost[-1])  # found again
    # no scan is mapped while SLAM is lost; as it finds itself lost, the map changes once: the
    # scans of the last slam.lost_undo s are taken back
    assert sum(flag for flag, _ in versions) >= 3
    assert all(v1 - v0 <= (0 if was else 1) for (was, v0), (flag, v1) in zip(versions, versions[1:]) if flag)
    assert m.slam.slam.undone_scans > 0
    # exploration stops the robot (a one-pose path) as soon as it hears SLAM is lost
    stops = [t for t, n in tap.paths if n <= 1 and t >= lost[0]]
    assert stops and stops[0] - lost[0] <= 0.2e6
    assert any(n > 1 for t, n in tap.paths if t > lost[-1])  # and plans again once SLAM is found
    assert m.sim.sim.collisions == 0


def test_a_kidnapped_robot_whose_new_place_partly_fits_stays_lost_until_the_fit_holds():
    # maze:1 seed 0: carried 1.3 m, the new view fits the old place for a scan now and then; SLAM
    # used to clear "lost" after one scan, exploration drove on the wrong pose into a wall
    # (before: 1 collision, and in maze:8 a phantom wall mapped that cut off home)
    cfg = apply_preset(default_config(), "kidnap")
    m = build_mission(cfg, load_world("maze:1"), 0, None, record=False)
    install_faults(m.runner, m.config, 0, m.sim.sim)
    tap = m.runner.add(Tap())
    m.runner.run_for(40.0)
    flags = [(t, flag) for t, flag in tap.status if t >= 30e6]
    lost = [t for t, flag in flags if flag]
    assert lost and lost[0] <= 31e6
    # every run of lost scans lasts at least slam.lost_hold (1 s) after its last collapse
    runs, start = [], None
    for (t, flag), _ in zip(flags, flags[1:] + [(flags[-1][0] + 1, False)]):
        if flag and start is None:
            start = t
        if start is not None and not flag:
            runs.append((start, t))
            start = None
    assert runs and all(b - a >= 0.9e6 for a, b in runs)
    assert m.sim.sim.collisions == 0


class _OnStatus(Node):
    def __init__(self, fn) -> None:
        super().__init__()
        self.subscribe(channels.SLAM_STATUS, msgs.slam_status_t, fn)


class _Every(Node):
    def __init__(self, period: float, fn) -> None:
        super().__init__()
        self.every(period, fn)


class _PosePublisher(Node):
    """SLAM_POSE every 50 ms, from ``pose(utime)`` (None: silent)."""

    def __init__(self, pose) -> None:
        super().__init__()
        self.pose = pose
        self.every(0.05, self.tick)

    def tick(self, utime: int) -> None:
        p = self.pose(utime)
        if p is not None:
            self.publish(channels.SLAM_POSE, pose_msg(utime, *p))


def _follow(pose_fn, seconds: float = 3.0):
    cfg = default_config().replace(motion_controller={"pose_source": "SLAM_POSE"})
    ctl = MotionControllerNode(cfg)
    tap = Tap()
    runner = LockstepRunner([_PosePublisher(pose_fn), ctl, tap])
    path = msgs.robot_path_t()
    path.path = [pose_msg(0, 0.0, 0.0, 0.0), pose_msg(0, 5.0, 0.0, 0.0)]
    path.path_length = 2
    runner.run_for(0.2)
    runner.bus.publish(channels.CONTROLLER_PATH, path)
    runner.run_for(seconds)
    return ctl, tap


def test_motion_controller_stops_when_its_pose_goes_stale():
    ctl, tap = _follow(lambda t: (0.01 * t / 1e6, 0.0, 0.0) if t < 1_500_000 else None)
    moving = [c for c in tap.commands if c[1] > 0]
    assert moving and max(t for t, *_ in moving) <= 1_500_000 + 0.5e6 + 0.05e6  # pose_timeout
    assert tap.commands[-1][1:] == (0.0, 0.0) and not ctl.controller.active


def test_motion_controller_stops_when_its_pose_jumps():
    ctl, tap = _follow(lambda t: (0.01 * t / 1e6 + (1.0 if t >= 1_500_000 else 0.0), 0.0, 0.0))
    assert ctl.jumps == 1 and not ctl.controller.active
    after = [c for c in tap.commands if c[0] >= 1_500_000]
    assert after and after[0][1:] == (0.0, 0.0) and len(after) == 1  # one stop, then silent


def test_firmware_stops_the_wheels_when_commands_stop_coming():
    cfg = default_config()
    sim = SimNode(cfg, load_world("square"), seed=0)
    speeds = []

    class Once(Node):
        def start(self, utime):
            cmd = msgs.mbot_motor_command_t()
            cmd.utime, cmd.trans_v, cmd.angular_v = utime, 0.2, 0.0
            self.publish(channels.MBOT_MOTOR_COMMAND, cmd)

    runner = LockstepRunner([sim, Once(), _Every(0.1, lambda t: speeds.append((t, sum(sim.reading.wheel_speeds) / 2)))])
    runner.run_for(3.0)
    timeout = cfg.velocity_controller.command_timeout
    during = [v for t, v in speeds if 0.5e6 <= t <= timeout * 1e6]
    after = [v for t, v in speeds if t >= (timeout + 0.5) * 1e6]
    assert min(during) > 0.1 and max(abs(v) for v in after) < 0.01
    assert math.isfinite(sim.sim.pose[0])


def test_a_restarted_slam_resumes_from_its_last_checkpoint(tmp_path):
    from botlab.missions.faults import Restartable
    from botlab.slam.slam_node import SlamNode

    ckpt = tmp_path / "slam.map"
    cfg = apply_preset(default_config(), "slam_restart").replace(
        faults={"restart_time": 15.0, "restart_downtime": 1.0},
        slam={"checkpoint_file": str(ckpt), "checkpoint_period": 2.0})
    m = build_mission(cfg, load_world("maze:1:4x4"), 0, None, record=False)
    old = m.slam
    entry = Restartable(m.slam, lambda: SlamNode(m.config, mode="full"), lambda n: setattr(m, "slam", n))
    install_faults(m.runner, m.config, 0, m.sim.sim, {"slam": entry})
    m.runner.run_for(15.5)
    saved = OccupancyGrid.load_map(ckpt)
    assert (saved.cells != 0).sum() > 500  # a map was checkpointed before SLAM died
    m.runner.run_for(5.0)
    new = m.slam
    assert new is not old and new.resumed
    assert (new.slam.grid.cells != 0).sum() >= (saved.cells != 0).sum()
    x, y, _ = m.sim.sim.pose
    px, py, _ = new.slam.filter.estimate.pose
    assert math.hypot(px - x, py - y) < 0.1  # resumed where the robot is, not at the start
    assert m.sim.sim.collisions == 0


def test_the_walls_a_kidnapped_robot_drew_before_it_knew_are_taken_back():
    # maze:8 seed 0: carried 1.8 m, SLAM held on to the old place for 0.86 s and mapped a wall
    # across the corridor from there; exploration then found no frontier past it and "completed"
    # at coverage 0.51. Taking back the scans of the last 2 s when SLAM found itself lost
    # removes that wall.
    cfg = apply_preset(default_config(), "kidnap")
    m = build_mission(cfg, load_world("maze:8"), 0, None, record=False)
    install_mission_faults(m, 0)
    summary = run_mission(m, 600)
    assert m.slam.slam.undone_scans > 0
    assert summary["status"] == "completed" and summary["coverage"] >= 0.95, summary["reason_by_slam"]


def test_a_robot_carried_to_a_look_alike_place_is_found_by_the_walls_its_scans_see_through():
    # maze:9 seed 3: carried 1.6 m in a maze that looks the same from both places, the filter's
    # fit stayed at 0.83-0.96 of its long-term level, SLAM never found itself lost, and it
    # mapped a second maze across the first ("completed" at coverage 0.74). 15-18 % of the
    # first scans' rays pass through walls the map is sure of: that starts the search.
    cfg = apply_preset(default_config(), "kidnap")
    m = build_mission(cfg, load_world("maze:9"), 3, None, record=False)
    faults = install_mission_faults(m, 3)
    summary = run_mission(m, 600)
    k = faults.report()["kidnap"]
    assert k["lost_flagged_after_s"] is not None and k["lost_flagged_after_s"] < 1.0, k
    assert summary["status"] == "completed" and summary["coverage"] >= 0.95, summary["reason_by_slam"]
    assert summary["home_error_true_m"] < 0.05
