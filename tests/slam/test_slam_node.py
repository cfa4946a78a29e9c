"""The SLAM node on a real (memq) LCM bus in the lockstep runner, and its fast encoders."""

from __future__ import annotations

import numpy as np

import mbot_lcm_msgs as msgs
from botlab.config import default_config
from botlab.messages import channels, pose_msg
from botlab.runtime.lockstep import LockstepRunner
from botlab.runtime.node import Node
from botlab.slam.slam_node import SlamNode, encode_grid, encode_particles

from slam_helpers import drive, lap


class Feeder(Node):
    """Publishes a synthetic drive: ODOMETRY and TRUE_POSE at each scan time, then the scan."""

    def __init__(self, items) -> None:
        super().__init__()
        self.items = list(items)

    def start(self, utime: int) -> None:
        for utime, odom, true_pose, msg in self.items:
            self.call_at(utime, lambda t, o=odom, p=true_pose, m=msg: self._send(t, o, p, m))

    def _send(self, t, odom, true_pose, msg) -> None:
        self.publish(channels.TRUE_POSE, pose_msg(t, *true_pose))
        self.publish(channels.ODOMETRY, pose_msg(t, *odom, t=msgs.odometry_t))
        self.publish(channels.LIDAR, msg)


class Sink(Node):
    def __init__(self) -> None:
        super().__init__()
        self.got: dict[str, list] = {c: [] for c in (channels.SLAM_POSE, channels.SLAM_PARTICLES,
                                                     channels.SLAM_MAP, channels.SLAM_STATUS)}
        for c, t in ((channels.SLAM_POSE, msgs.pose_xyt_t), (channels.SLAM_PARTICLES, msgs.particles_t),
                     (channels.SLAM_MAP, msgs.occupancy_grid_t), (channels.SLAM_STATUS, msgs.slam_status_t)):
            self.subscribe(c, t, lambda m, c=c: self.got[c].append(m))


def test_node_publishes_pose_status_particles_for_every_scan_and_the_map(arena):
    truth = lap(30)
    cfg = default_config().replace(slam={"start_x": float(truth[0, 0]), "start_y": float(truth[0, 1]),
                                         "start_theta": float(truth[0, 2]), "num_particles": 300})
    slam, sink = SlamNode(cfg), Sink()
    runner = LockstepRunner([Feeder(drive(arena, truth)), slam, sink], start_utime=0)
    runner.run_until(1_000_000 + 30 * 150_000 + 10)
    got = sink.got
    assert len(got[channels.SLAM_POSE]) == 30 and len(got[channels.SLAM_STATUS]) == 30
    assert len(got[channels.SLAM_PARTICLES]) == 29  # the first scan only starts the filter
    last = got[channels.SLAM_POSE][-1]
    assert np.hypot(last.x - truth[-1, 0], last.y - truth[-1, 1]) < 0.05
    parts = got[channels.SLAM_PARTICLES][-1]
    assert parts.num_particles == 300
    assert abs(sum(p.weight for p in parts.particles) - 1.0) < 1e-6
    # about once a second (4.5 s of scans), and the last one is the node's current map
    assert 4 <= len(got[channels.SLAM_MAP]) <= 6
    m = got[channels.SLAM_MAP][-1]
    assert (m.width, m.height) == (cfg.slam.map_width, cfg.slam.map_height)
    assert sum(1 for c in m.cells if c > 0) > 100
    assert not any(s.lost for s in got[channels.SLAM_STATUS])


def test_mapping_only_from_slam_pose_does_not_publish_slam_pose(arena):
    cfg = default_config().replace(slam={"mapping_pose_channel": "SLAM_POSE"})
    node = SlamNode(cfg, mode="mapping-only")
    assert not node.publish_pose


def test_fast_encoders_match_the_generated_ones():
    rng = np.random.default_rng(0)
    x, y, t, px, py, pt = rng.normal(size=(6, 5)).astype(np.float32)
    w = rng.random(5)
    fast = msgs.particles_t.decode(encode_particles(7, x, y, t, px, py, pt, w))
    slow = msgs.particles_t()
    slow.utime, slow.num_particles = 7, 5
    for i in range(5):
        p = msgs.particle_t()
        p.pose = pose_msg(7, x[i], y[i], t[i])
        p.parent_pose = pose_msg(7, px[i], py[i], pt[i])
        p.weight = float(w[i])
        slow.particles.append(p)
    assert encode_particles(7, x, y, t, px, py, pt, w) == slow.encode()
    assert fast.particles[3].pose.x == np.float32(x[3])
    from botlab.slam.synthetic import arena_grid
    g = arena_grid(30, 20)
    gm = msgs.occupancy_grid_t()
    gm.utime, gm.origin_x, gm.origin_y, gm.meters_per_cell = 5, g.origin_x, g.origin_y, g.meters_per_cell
    gm.width, gm.height, gm.num_cells = g.width, g.height, g.cells.size
    gm.cells = g.cells.ravel().tolist()
    assert encode_grid(5, g) == gm.encode()


def test_the_map_is_sent_only_when_it_changed(arena):
    """4.5 s of scans, then 30 s without any: SLAM_MAP about once a second while mapping, then
    only the refresh every MAP_REFRESH_PERIODS seconds."""
    from botlab.slam.slam_node import MAP_REFRESH_PERIODS

    truth = lap(30)
    cfg = default_config().replace(slam={"start_x": float(truth[0, 0]), "start_y": float(truth[0, 1]),
                                         "start_theta": float(truth[0, 2]), "num_particles": 100})
    slam, sink = SlamNode(cfg), Sink()
    runner = LockstepRunner([Feeder(drive(arena, truth)), slam, sink], start_utime=0)
    runner.run_until(6_000_000)
    while_mapping = len(sink.got[channels.SLAM_MAP])
    runner.run_until(36_000_000)
    assert 4 <= while_mapping <= 7
    assert len(sink.got[channels.SLAM_MAP]) - while_mapping == 30 // MAP_REFRESH_PERIODS
