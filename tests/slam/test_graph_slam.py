"""Graph SLAM: scan matching, loop closure and its verification, the pose graph."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from botlab.config import default_config
from botlab.geometry import between, compose
from botlab.slam.graph_slam import LOOK_ALIKE, GraphSlam, match_loop
from botlab.messages import LidarScan
from botlab.slam.pose_graph import LoopClosure, PoseGraph, Sigmas
from botlab.slam.scan_matcher import Pyramid, Window, _max_levels, refine, solve_spd3
from botlab.slam.submaps import likelihood_field
from botlab.slam.synthetic import arena_grid, cast_rays

from slam_helpers import drive

# A ring corridor 1.5 m wide round a 9 x 5 m block, a few boxes along its walls to tell places
# apart; and a straight corridor whose doors repeat every 2 m (a look-alike along itself).
RING = dict(width=300, height=220, origin=(-7.5, -5.5), walls=(-6.0, -4.0, 6.0, 4.0),
            boxes=((-4.5, -2.5, 4.5, 2.5), (-2.0, -4.0, -1.6, -3.7), (3.0, 3.6, 3.6, 4.0),
                   (-6.0, 1.0, -5.7, 1.8), (5.7, -1.0, 6.0, -0.2)))


def corridor():
    """A corridor (y from -0.6 to 0.6 m) with a door 0.6 m wide and deep every 2 m."""
    wall = tuple((x, 0.6, x + 1.4, 1.2) for x in np.arange(-19.4, 20.0, 2.0))
    return arena_grid(width=900, height=60, origin=(-22.5, -1.5), walls=(-22.0, -0.6, 22.0, 1.2),
                      boxes=wall)


def ring_path(step: float = 0.1) -> np.ndarray:
    """True poses round the ring corridor's centre line, turning in place at the corners."""
    corners = [(-5.25, -3.25), (5.25, -3.25), (5.25, 3.25), (-5.25, 3.25), (-5.25, -3.25)]
    poses = []
    for (x0, y0), (x1, y1) in zip(corners, corners[1:]):
        heading = math.atan2(y1 - y0, x1 - x0)
        if poses:
            last = poses[-1][2]
            for a in np.linspace(last, last + math.remainder(heading - last, 2 * math.pi), 6)[1:]:
                poses.append((x0, y0, a))
        n = int(round(math.hypot(x1 - x0, y1 - y0) / step))
        for f in np.arange(n) / n:
            poses.append((x0 + f * (x1 - x0), y0 + f * (y1 - y0), heading))
    return np.array(poses)


def graph_config(**changes):
    g = dict(submap_scans=16, loop_min_gap=20, max_range=8.0)
    g.update(changes)
    c = default_config()
    return c.replace(graph_slam=g, slam={"start_x": -5.25, "start_y": -3.25, "start_theta": 0.0})


def run(slam: GraphSlam, grid, truth, drift: float, seed: int = 3, bias: float = 0.0):
    """Drive ``truth`` past the SLAM with drifting odometry (each step also turning ``bias``
    rad more than the robot did); returns the per-scan SLAM poses and odometry poses."""
    out, odo = [], []
    odom = np.array(truth[0], float)
    for k, (utime, _, _, msg) in enumerate(drive(grid, truth, seed=seed, drift=drift)):
        if k:
            step = np.array(between(truth[k - 1], truth[k]))
            step[0] *= 1 + drift
            step[2] += bias
            odom = np.array(compose(odom, step))
        slam.add_odometry(utime, odom)
        for r in slam.add_scan(LidarScan.from_msg(msg)):
            out.append(r.pose)
            odo.append(odom)
    return np.array(out), np.array(odo)


@pytest.fixture(scope="module")
def ring():
    return arena_grid(**RING)


@settings(max_examples=40, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 40), depth=st.integers(1, 6), pad=st.integers(0, 40),
       seed=st.integers(0, 2 ** 16))
def test_each_search_level_holds_the_max_of_its_block(h, w, depth, pad, seed):
    """Level d's cell (y, x) is the largest quantized field value over the 2^d x 2^d cells of
    the zero-padded field from (y, x) on: the bound that makes branch and bound exact."""
    cells = np.random.default_rng(seed).random((h, w)).astype(np.float32) ** 3
    quantized = np.minimum(cells * 255.0 + 0.5, 255.0).astype(np.uint8)
    got = _max_levels(cells, depth, pad)
    for d in range(depth):
        b = 1 << d
        padded = np.zeros((h + 2 * pad + b - 1, w + 2 * pad + b - 1), np.uint8)  # zeros past the end too
        padded[pad:pad + h, pad:pad + w] = quantized
        blocks = np.lib.stride_tricks.sliding_window_view(padded, (b, b))
        assert np.array_equal(got[d], blocks.max(axis=(2, 3)))


@settings(deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=9, max_size=9), st.floats(1e-3, 10),
       st.lists(st.floats(-10, 10), min_size=3, max_size=3))
def test_the_3x3_solve_agrees_with_numpy(m, ridge, b):
    j = np.array(m).reshape(3, 3)
    a = j.T @ j + ridge * np.eye(3)  # symmetric positive definite, as Gauss-Newton's H
    b = np.array(b)
    assert np.allclose(solve_spd3(a, b), np.linalg.solve(a, b), rtol=1e-6, atol=1e-9)


def test_the_3x3_solve_gives_no_step_for_a_matrix_that_is_not_positive_definite():
    assert np.array_equal(solve_spd3(np.diag([1.0, 0.0, 1.0]), np.ones(3)), np.zeros(3))
    assert np.array_equal(solve_spd3(-np.eye(3), np.ones(3)), np.zeros(3))


def test_refine_recovers_a_shifted_pose(ring):
    """The search and the refinement find a scan's pose 0.2 m and 5 degrees from the guess."""
    pose = (0.0, -3.25, 0.3)
    angles = np.arange(360) * math.pi / 180
    r = cast_rays(ring, pose, angles, 8.0)
    pts = np.column_stack((r * np.cos(angles), r * np.sin(angles)))[r < 8.0]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    world = np.column_stack((pose[0] + c * pts[:, 0] - s * pts[:, 1], pose[1] + s * pts[:, 0] + c * pts[:, 1]))
    field = likelihood_field(world, 0.05, 0.05)
    guess = (0.2, -3.1, 0.3 + math.radians(5))
    m = Pyramid(field, Pyramid.depth_for(0.5, 0.05)).search(pts, guess, Window(0.5, math.radians(10), 0.1))
    assert m is not None
    fine = refine(field, pts, m.pose)
    assert math.hypot(fine.pose[0] - pose[0], fine.pose[1] - pose[1]) < 0.01
    assert abs(fine.pose[2] - pose[2]) < math.radians(0.3)
    assert fine.score > 0.9


def test_a_loop_closes_and_pulls_the_drift_back(ring):
    """Round the ring with odometry that drifts (2 % noise, 0.2 degrees of heading bias per
    step): a loop closure is found and accepted near the start, and the optimized trajectory
    ends near the truth, much nearer than the odometry."""
    truth = ring_path()
    slam = GraphSlam(graph_config())
    poses, odom = run(slam, ring, truth, drift=0.02, bias=math.radians(0.2))
    stats = slam.stats()
    assert stats["loops_accepted"] >= 1
    t, optimized = slam.trajectory()
    err = np.hypot(*(optimized[:, :2] - truth[:len(optimized), :2]).T)
    odo_err = np.hypot(*(odom[:, :2] - truth[:len(odom), :2]).T)
    assert odo_err.max() > 1.0
    assert err.max() < 0.1


def test_aligning_every_node_with_the_whole_map_takes_out_its_jitter(ring):
    """The offline end's alignment (finish): round the ring, then each node's pose jittered by
    3 cm and 1 degree; aligned with the map of all of them (three times, each with the map of
    the last), consecutive nodes' relative poses (the relative error of Kuemmerle et al. 2009)
    come at least 3x nearer the truth's."""
    truth = ring_path()
    slam = GraphSlam(graph_config(final_rounds=0))
    run(slam, ring, truth, drift=0.02, bias=math.radians(0.2))
    first = {}
    for k, (_, node, since) in enumerate(slam._reports):
        if since == (0.0, 0.0, 0.0):
            first.setdefault(node, k)
    node_truth = truth[[first[i] for i in range(len(slam.nodes))]]
    rng = np.random.default_rng(0)
    jittered = slam._poses[:len(slam.nodes)] + rng.normal(0.0, [0.03, 0.03, math.radians(1.0)], (len(slam.nodes), 3))

    def relative_error(poses):
        e = [between(between(node_truth[i], node_truth[i + 1]), between(poses[i], poses[i + 1]))
             for i in range(len(poses) - 1)]
        return float(np.mean([math.hypot(x, y) for x, y, _ in e]))

    aligned = jittered
    for _ in range(3):
        aligned = slam._aligned_to_map(aligned)
    assert relative_error(jittered) > 0.03
    assert relative_error(aligned) < relative_error(jittered) / 3


def test_finish_aligns_the_nodes_and_keeps_a_closed_loop_closed(ring):
    """finish() with the configured alignment rounds: the optimized trajectory stays within
    the loop-closed one's tolerance of the truth, and its consecutive relative error is no
    worse than without the alignment."""
    truth = ring_path()
    results = {}
    for rounds in (0, 10):
        slam = GraphSlam(graph_config(final_rounds=rounds))
        run(slam, ring, truth, drift=0.02, bias=math.radians(0.2))
        slam.finish()
        _, poses = slam.trajectory()
        t = truth[:len(poses)]
        rel = [between(between(t[i], t[i + 1]), between(poses[i], poses[i + 1])) for i in range(len(poses) - 1)]
        results[rounds] = (np.hypot(*(poses[:, :2] - t[:, :2]).T).max(), np.mean([math.hypot(x, y) for x, y, _ in rel]))
    assert results[10][0] < 0.1
    assert results[10][1] <= results[0][1] * 1.05


def _seen(grid, poses, max_range):
    """End points (world frame) of 360-ray scans from ``poses``, and the last scan's in the
    robot frame."""
    angles = np.arange(360) * math.pi / 180
    world = []
    for p in poses:
        r = cast_rays(grid, p, angles, max_range)
        keep = r < max_range
        body = np.column_stack((r * np.cos(angles), r * np.sin(angles)))[keep]
        c, s = math.cos(p[2]), math.sin(p[2])
        world.append(np.column_stack((p[0] + c * body[:, 0] - s * body[:, 1], p[1] + s * body[:, 0] + c * body[:, 1])))
    return np.concatenate(world), body


@pytest.mark.parametrize("place", ["corridor", "ring"])
def test_a_look_alike_corridor_is_rejected_and_a_distinct_place_accepted(place, ring):
    """A loop-closure search 1.3 m off: in a corridor whose doors repeat every 2 m the scan
    fits as well at the wrong door, so the match is rejected as a look-alike; at a corner of
    the ring corridor the same search is accepted, at the right place."""
    g = default_config().graph_slam
    if place == "corridor":
        grid, track = corridor(), [(x, 0.0, 0.0) for x in np.arange(-8.0, 8.01, 0.25)]
        here = (0.3, 0.0, 0.0)
    else:
        grid, track = ring, [(x, -3.25, 0.0) for x in np.arange(2.0, 5.26, 0.25)]
        here = (4.5, -3.25, 0.0)
    world, _ = _seen(grid, track, 3.0)
    _, body = _seen(grid, [here], 3.0)
    field = likelihood_field(world, g.resolution, g.sigma)
    pyramid = Pyramid(field, Pyramid.depth_for(g.loop_window, g.resolution))
    window = Window(g.loop_window, math.radians(g.loop_angle), g.loop_min_score)
    guess = (here[0] + 1.3, here[1] + 0.1, 0.05)
    match, why = match_loop(pyramid, body, guess, window, g)
    if place == "corridor":
        assert match is None and why == LOOK_ALIKE
    else:
        assert match is not None
        assert math.hypot(match.pose[0] - here[0], match.pose[1] - here[1]) < 0.03


def test_the_pose_graph_pulls_a_drifted_loop_back_and_takes_out_a_wrong_closure():
    """A square of 40 nodes whose odometry turns 0.5 degrees too much at each step (the last
    node 1 m off): one loop closure (the last node seen from the first) brings the last node
    back within 2 cm and every node within 15 cm; a second, 2 m wrong, is taken out by the
    graph and moves nothing."""
    truth = []
    for side in range(4):
        for k in range(10):
            a = side * math.pi / 2
            x0, y0 = [(0, 0), (5, 0), (5, 5), (0, 5)][side]
            truth.append((x0 + 0.5 * k * math.cos(a), y0 + 0.5 * k * math.sin(a), a))
    truth = np.array(truth)
    graph = PoseGraph(Sigmas(0.02, math.radians(0.5)), Sigmas(0.05, math.radians(1.0)), huber=3.0,
                      max_residual=(0.3, math.radians(5)))
    guess = truth[0]
    for i, p in enumerate(truth):
        if i == 0:
            graph.add_node(p)
            continue
        rel = np.array(between(truth[i - 1], p))
        rel[2] += math.radians(0.5)  # the drift
        guess = compose(guess, rel)
        graph.add_node(guess, rel)
    before = math.hypot(*(np.array(graph.pose(39)[:2]) - truth[39, :2]))
    assert before > 1.0
    assert graph.add_loop(LoopClosure(0, 39, between(truth[0], truth[39]), 0.9))
    graph.optimize()
    after = math.hypot(*(np.array(graph.pose(39)[:2]) - truth[39, :2]))
    assert after < 0.02
    assert np.hypot(*(graph.poses()[:, :2] - truth[:, :2]).T).max() < 0.15
    kept = graph.poses()
    wrong = np.array(between(truth[0], truth[20])) + [2.0, 0.0, 0.0]
    assert not graph.add_loop(LoopClosure(0, 20, tuple(wrong), 0.9))
    assert np.abs(graph.poses() - kept).max() < 0.01


def test_graph_slam_rejects_no_config_key():
    """The graph section's keys are bounded (a window of 0 m is refused, naming the key)."""
    from botlab.config import ConfigError, load_config
    with pytest.raises(ConfigError, match="graph_slam.loop_window"):
        load_config(overrides=["graph_slam.loop_window=0"])


def test_the_slam_node_in_graph_mode_publishes_a_pose_for_every_scan_and_the_map(arena):
    """slam.mode = "graph" on a memq bus: SLAM_POSE for every scan, near the truth; SLAM_MAP
    about once a second, with the arena's walls."""
    from test_slam_node import Feeder, Sink
    from botlab.messages import channels
    from botlab.runtime.lockstep import LockstepRunner
    from botlab.slam.slam_node import SlamNode
    from slam_helpers import lap

    truth = lap(30)
    cfg = default_config().replace(slam={"mode": "graph", "start_x": float(truth[0, 0]),
                                         "start_y": float(truth[0, 1]), "start_theta": float(truth[0, 2])})
    slam, sink = SlamNode(cfg), Sink()
    runner = LockstepRunner([Feeder(drive(arena, truth)), slam, sink], start_utime=0)
    runner.run_until(1_000_000 + 30 * 150_000 + 10)
    got = sink.got
    assert len(got[channels.SLAM_POSE]) == 30
    last = got[channels.SLAM_POSE][-1]
    assert np.hypot(last.x - truth[-1, 0], last.y - truth[-1, 1]) < 0.03
    assert 4 <= len(got[channels.SLAM_MAP]) <= 6
    assert sum(1 for c in got[channels.SLAM_MAP][-1].cells if c > 0) > 100
