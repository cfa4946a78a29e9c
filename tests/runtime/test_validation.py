"""The odometry track of :mod:`botlab.runtime.validation`: a position the wheels could have
reached passes, one they could not is dropped, and a new track (an odometry reset) is followed."""

from __future__ import annotations

import math

from hypothesis import given, strategies as st

import mbot_lcm_msgs as msgs
from botlab.messages import pose_msg
from botlab.runtime.validation import RESYNC_COUNT, RESYNC_QUIET, OdometryTrack

STEP_US = 20_000  # odometry at 50 Hz


def _feed(track: OdometryTrack, poses, t0: int = 0) -> list[bool]:
    """Offer each (x, y) at 50 Hz from node time t0; accept what passes; which passed."""
    passed = []
    for k, (x, y) in enumerate(poses):
        now = t0 + k * STEP_US
        msg = pose_msg(now, x, y, 0.0, t=msgs.odometry_t)
        ok = track.problem("ODOMETRY", msg, now) is None
        if ok:
            track.accept("ODOMETRY", msg, now)
        passed.append(ok)
    return passed


@given(st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)), min_size=2, max_size=60),
       st.floats(-1e5, 1e5), st.floats(-1e5, 1e5))
def test_a_robot_driving_at_up_to_its_top_speed_is_never_dropped(velocities, x0, y0):
    """Any drive below ``max_odometry_speed`` (here up to 1.4 m/s, from anywhere) passes."""
    x, y, poses = x0, y0, []
    for vx, vy in velocities:
        x, y = x + vx * STEP_US / 1e6, y + vy * STEP_US / 1e6
        poses.append((x, y))
    assert all(_feed(OdometryTrack(), poses))


def test_a_far_pose_is_dropped_and_the_next_good_one_used():
    track = OdometryTrack()
    passed = _feed(track, [(0.0, 0.0), (0.01, 0.0), (1000.0, -1000.0), (0.03, 0.0), (0.04, 0.0)])
    assert passed == [True, True, False, True, True]
    found = track.problem("ODOMETRY", pose_msg(5 * STEP_US, 50.0, 0.0, 0.0, t=msgs.odometry_t), 5 * STEP_US)
    assert found is not None and found[0] == "x" and "m/s" in found[1]


def test_a_far_flood_beside_a_live_odometry_never_moves_the_track():
    track = OdometryTrack()
    poses = [(0.001 * k, 0.0) if k % 2 == 0 else (500.0, 500.0) for k in range(400)]
    passed = _feed(track, poses)
    assert all(passed[0::2]) and not any(passed[1::2])


def test_a_reset_odometry_is_followed_once_it_holds():
    """The robot drove to (300, 0), then its odometry restarted at (0, 0) (farther than it could
    drive in the wait): after RESYNC_QUIET s of continuous new poses (RESYNC_COUNT of them at
    least) the channel follows them."""
    track = OdometryTrack()
    _feed(track, [(300.0 - 0.001 * k, 0.0) for k in range(5, 0, -1)])
    quiet = math.ceil(RESYNC_QUIET * 1e6 / STEP_US) + RESYNC_COUNT
    passed = _feed(track, [(0.001 * k, 0.0) for k in range(quiet + 3)], t0=5 * STEP_US)
    first = passed.index(True)
    assert not any(passed[:first]) and all(passed[first:])
    assert RESYNC_QUIET * 1e6 / STEP_US <= first <= quiet
