"""The hub: what the bus delivered becomes frames; each client gets only what it has not seen."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.gui.hub import TRACE_MIN_STEP, ClientView, Hub, Trace, decode_poses
from botlab.gui.protocol import decode_frame
from botlab.messages import channels, lidar_cw_angles, pose_msg

CFG = default_config()


def grid_msg(utime=0, w=40, h=30, mpc=0.1):
    m = msgs.occupancy_grid_t()
    m.utime, m.origin_x, m.origin_y, m.meters_per_cell = utime, -2.0, -1.5, mpc
    m.width, m.height, m.num_cells = w, h, w * h
    cells = np.full((h, w), -50, np.int8)
    cells[:, 0] = 100
    m.cells = cells.ravel().tolist()
    return m


def scan_msg(utime, ccw_angles, ranges, times=None):
    m = msgs.lidar_t()
    m.utime, m.num_ranges = utime, len(ranges)
    m.ranges = list(ranges)
    m.thetas = lidar_cw_angles(ccw_angles).tolist()
    m.times = list(times if times is not None else [utime] * len(ranges))
    m.intensities = [0.0] * len(ranges)
    return m


def frame(hub, view):
    data = hub.frame(view)
    return None if data is None else decode_frame(data)


def test_map_layer_and_distances_reach_a_client_once():
    hub = Hub(CFG)
    hub.ingest(channels.SLAM_MAP, grid_msg().encode())
    assert hub.update()
    view = ClientView()
    header, blobs = frame(hub, view)
    meta = header["layers"]["map"]
    assert (meta["width"], meta["height"], meta["origin_x"]) == (40, 30, -2.0)
    cells = blobs["map.cells"].reshape(30, 40)
    assert cells[0, 0] == 100 and cells[5, 5] == -50
    assert "distance" not in header["layers"]      # not drawn by this client: not sent
    assert frame(hub, view) is None
    view.show("distance", True)                    # the page ticks "Show Obstacle Distances"
    header, blobs = frame(hub, view)
    dist = blobs["distance.distance"].reshape(30, 40)
    assert dist[15, 0] == 0 and dist[15, 7] == 7   # cells from the wall column
    assert "map" not in header["layers"]
    assert frame(hub, view) is None               # nothing new: nothing sent
    hub.ingest(channels.SLAM_POSE, pose_msg(1, 0, 0, 0).encode())
    hub.update()
    header, _ = frame(hub, view)
    assert "map" not in header["layers"]          # already seen


def test_laser_is_drawn_from_the_pose_at_each_ray_time():
    hub = Hub(CFG)
    for t in range(0, 11):  # the robot drives along x at 1 m/s, facing +y
        hub.ingest(channels.SLAM_POSE, pose_msg(t * 100_000, t * 0.1, 0.0, math.pi / 2).encode())
    # Two rays, robot-convention clockwise angles; straight ahead and to the left (CCW +90 deg).
    hub.ingest(channels.LIDAR, scan_msg(500_000, [0.0, math.pi / 2], [2.0, 1.0], [200_000, 700_000]).encode())
    hub.update()
    header, blobs = frame(hub, ClientView())
    assert header["layers"]["lidar"]["pose"] == channels.SLAM_POSE
    rays = blobs["lidar.rays"].reshape(-1, 4)
    np.testing.assert_allclose(rays[0], [0.2, 0.0, 0.2, 2.0], atol=1e-5)    # ahead = +y
    np.testing.assert_allclose(rays[1], [0.7, 0.0, -0.3, 0.0], atol=1e-5)   # left of +y = -x


def test_particles_path_and_plots():
    hub = Hub(CFG)
    p = msgs.particles_t()
    p.utime, p.num_particles = 5, 1500
    for i in range(1500):
        q = msgs.particle_t()
        q.pose = pose_msg(5, i * 0.001, -1, 0.5)
        q.weight = 1 / 1500
        p.particles.append(q)
    hub.ingest(channels.SLAM_PARTICLES, p.encode())
    path = msgs.robot_path_t()
    path.path = [pose_msg(0, 0, 0, 0), pose_msg(0, 1, 2, 0)]
    path.path_length = 2
    hub.ingest(channels.CONTROLLER_PATH, path.encode())
    cmd = msgs.mbot_motor_command_t()
    cmd.utime, cmd.trans_v, cmd.angular_v = 9, 0.25, -0.5
    hub.ingest(channels.MBOT_MOTOR_COMMAND, cmd.encode())
    hub.update()
    header, blobs = frame(hub, ClientView())
    parts = blobs["particles.particles"].reshape(-1, 4)
    assert len(parts) == 1500 and parts[1499, 0] == pytest.approx(1.499)
    np.testing.assert_allclose(blobs["path.path"].reshape(-1, 3)[1], [1, 2, 0])
    assert header["command"] == [9, 0.25, -0.5]


def test_traces_are_sent_incrementally_and_resent_after_reset():
    hub = Hub(CFG)
    a, b = ClientView(), ClientView()
    for i in range(10):
        hub.ingest(channels.TRUE_POSE, pose_msg(i, i * 0.1, 0, 0).encode())
    hub.update()
    h, blobs = frame(hub, a)
    assert h["traces"][channels.TRUE_POSE] == {"from": 0, "count": 10, "reset": False}
    for i in range(10, 15):
        hub.ingest(channels.TRUE_POSE, pose_msg(i, i * 0.1, 0, 0).encode())
    hub.update()
    h, blobs = frame(hub, a)
    assert h["traces"][channels.TRUE_POSE]["from"] == 10
    np.testing.assert_allclose(blobs["trace.TRUE_POSE"].reshape(-1, 2)[:, 0], [1.0, 1.1, 1.2, 1.3, 1.4], atol=1e-6)
    h, blobs = frame(hub, b)  # a late client gets the whole trace
    assert len(blobs["trace.TRUE_POSE"]) == 30
    hub.reset()
    h, _ = frame(hub, a)
    assert h["reset"] is True and h["traces"] == {} and h["poses"] == {}


def test_trace_thinning_keeps_every_step_and_turn():
    tr = Trace()
    t = np.arange(1000)
    x = t * TRACE_MIN_STEP / 10          # ten poses per kept step
    tr.add(np.column_stack([t, x, np.zeros_like(x), np.zeros_like(x)]))
    assert 95 <= tr.n <= 101
    spin = np.column_stack([t, np.full(1000, x[-1]), np.zeros(1000), np.linspace(0, 3, 1000)])
    before = tr.n
    tr.add(spin)                          # turning on the spot still draws points
    assert tr.n - before >= 3 / 0.05 - 2


def test_bad_messages_are_counted_not_fatal():
    hub = Hub(CFG)
    hub.ingest(channels.SLAM_MAP, b"\x00" * 30)
    hub.ingest(channels.LIDAR, b"garbage")
    hub.ingest(channels.TRUE_POSE, b"short")
    parts = msgs.particles_t()
    parts.num_particles = 2
    parts.particles = [msgs.particle_t(), msgs.particle_t()]
    hub.ingest(channels.SLAM_PARTICLES, parts.encode()[:-5])  # truncated
    bad = grid_msg()
    bad.num_cells = 10
    bad.cells = [0] * 10
    hub.ingest(channels.SLAM_POSE, pose_msg(1, float("nan"), 0, 0).encode())
    hub.update()
    hub.ingest(channels.SLAM_MAP, bad.encode())
    hub.update()
    assert hub.decode_errors[channels.SLAM_MAP] == 2
    assert hub.decode_errors[channels.LIDAR] == 1 and hub.decode_errors[channels.SLAM_PARTICLES] == 1
    assert hub.decode_errors[channels.TRUE_POSE] == 1 and hub.decode_errors[channels.SLAM_POSE] == 1
    assert hub.grid is None and frame(hub, ClientView()) is not None


def test_pose_decoding_matches_lcm():
    msgs_ = [pose_msg(i, i * 0.5, -i, 0.1 * i) for i in range(5)]
    odo = pose_msg(99, 1, 2, 3, msgs.odometry_t)
    got = decode_poses([m.encode() for m in msgs_] + [odo.encode()])
    want = [[m.utime, m.x, m.y, m.theta] for m in msgs_ + [odo]]
    np.testing.assert_allclose(got, want, rtol=1e-6)


def test_pose_error_against_interpolated_truth():
    hub = Hub(CFG)
    hub.ingest(channels.TRUE_POSE, pose_msg(0, 0, 0, 0).encode())
    hub.ingest(channels.TRUE_POSE, pose_msg(200, 2, 0, 0).encode())
    hub.ingest(channels.SLAM_POSE, pose_msg(100, 1, 0.3, 0.1).encode())
    hub.update()
    assert hub.pose_error[channels.SLAM_POSE] == pytest.approx(0.3, abs=1e-6)
    assert hub.pose_error[channels.SLAM_POSE + "_theta"] == pytest.approx(0.1, abs=1e-6)


def _status(utime, state, status):
    s = msgs.exploration_status_t()
    s.utime, s.state, s.status = utime, state, status
    return s.encode()


@pytest.mark.parametrize("sequence, expected", [
    # A mission that completes: every state it passed through is complete (green), none gold.
    ([(0, 0), (1, 0), (2, 0), (3, 1)], {"0": 1, "1": 1, "2": 1, "3": 1}),
    # One that fails while exploring: that state failed, the failure red.
    ([(0, 0), (1, 0), (4, 2)], {"0": 1, "1": 2, "4": 2}),
    # Still exploring: in progress.
    ([(0, 0), (1, 0), (1, 0)], {"0": 1, "1": 0}),
])
def test_exploration_list_after_each_state(sequence, expected):
    hub = Hub(CFG)
    for i, (state, status) in enumerate(sequence):
        hub.ingest(channels.EXPLORATION_STATUS, _status(i, state, status))
    hub.update()
    header, _ = frame(hub, ClientView())
    assert header["exploration"]["states"] == expected and header["exploration"]["available"]


def test_no_exploration_node_means_no_exploration_buttons():
    hub = Hub(CFG)
    hub.ingest(channels.TRUE_POSE, pose_msg(0, 0, 0, 0).encode())
    hub.update()
    assert frame(hub, ClientView())[0]["exploration"]["available"] is False


def _cmd(utime, v, w):
    m = msgs.mbot_motor_command_t()
    m.utime, m.trans_v, m.angular_v = utime, v, w
    return m.encode()


def test_plot_series_keep_every_sample_and_their_gaps():
    hub = Hub(CFG)
    times = [0, 100_000, 200_000, 3_000_000, 3_100_000]  # a 2.8 s gap
    for u in times:
        hub.ingest(channels.MBOT_MOTOR_COMMAND, _cmd(u, 0.1 * u / 1e6, -0.2))
    hub.update()
    view = ClientView()
    header, blobs = frame(hub, view)
    v = blobs["series.cmd_v"].reshape(-1, 2)
    np.testing.assert_allclose(v[:, 0], np.array(times) / 1e6, atol=1e-6)  # every sample, stamps kept
    np.testing.assert_allclose(blobs["series.cmd_w"].reshape(-1, 2)[:, 1], -0.2, atol=1e-6)
    assert header["clock"] == {"t0": 0, "utime": 3_100_000}
    hub.ingest(channels.MBOT_MOTOR_COMMAND, _cmd(3_200_000, 0.3, 0))
    hub.update()
    header, blobs = frame(hub, view)  # only what is new
    assert header["series"]["cmd_v"] == {"from": 5, "count": 1, "reset": False}


def test_collision_and_stuck_alerts():
    hub = Hub(CFG)
    hub.ingest(channels.SLAM_MAP, grid_msg().encode())  # a wall along x = -2.0 .. -1.9
    hub.ingest(channels.SLAM_POSE, pose_msg(0, -1.5, 0.0, 0.0).encode())
    hub.update()
    assert hub.alerts == []
    for i in range(21):  # 2 s commanded forward, pressed against the wall, not moving
        u = 1_000_000 + i * 100_000
        hub.ingest(channels.MBOT_MOTOR_COMMAND, _cmd(u, -0.2, 0.0))
        hub.ingest(channels.SLAM_POSE, pose_msg(u, -1.88, 0.0, 0.0).encode())
    hub.update()
    kinds = {a["kind"] for a in hub.alerts}
    assert kinds == {"collision", "stuck"}, hub.alerts
    hub.ingest(channels.MBOT_MOTOR_COMMAND, _cmd(3_200_000, 0.0, 0.0))
    hub.ingest(channels.SLAM_POSE, pose_msg(3_200_000, -1.5, 0.0, 0.0).encode())
    hub.update()
    assert hub.alerts == []
