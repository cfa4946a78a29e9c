"""Every MBot type's fingerprint equals LCM's hash of its `.lcm` text, and messages round-trip."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab import messages

sys.path.insert(0, str(Path(__file__).parent))
import lcm_hash  # noqa: E402

LCM_DIR = Path(messages.__file__).with_name("lcmtypes")
SOURCES = lcm_hash.load_sources(LCM_DIR)


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_fingerprint_matches_independent_hash(name):
    msg_type = getattr(msgs, name)
    encoded = msg_type().encode()
    assert encoded[:8] == lcm_hash.fingerprint(name, SOURCES).to_bytes(8, "big")


def test_legacy_fields_in_order():
    """The architecture's legacy field lists, checked against the .lcm sources."""
    expected = {
        "pose_xyt_t": ["utime", "x", "y", "theta"],
        "odometry_t": ["utime", "x", "y", "theta"],
        "lidar_t": ["utime", "num_ranges", "ranges", "thetas", "times", "intensities"],
        "mbot_motor_command_t": ["utime", "trans_v", "angular_v"],
        "mbot_encoder_t": ["utime", "leftticks", "rightticks", "left_delta", "right_delta"],
        "mbot_imu_t": ["utime", "gyro", "accel", "mag", "tb_angles", "temp"],
        "robot_path_t": ["utime", "path_length", "path"],
        "occupancy_grid_t": ["utime", "origin_x", "origin_y", "meters_per_cell", "width", "height",
                             "num_cells", "cells"],
        "particle_t": ["pose", "parent_pose", "weight"],
        "particles_t": ["utime", "num_particles", "particles"],
        "exploration_status_t": ["utime", "team_number", "state", "status"],
        "timestamp_t": ["utime"],
        "reset_odometry_t": ["x", "y", "theta"],
        "planner_request_t": ["utime", "goal", "require_plan"],
    }
    for name, fields in expected.items():
        assert [m[1] for m in lcm_hash.parse(SOURCES[name])] == fields, name


def test_fingerprints_of_a_real_robot_log():
    """Fingerprints seen in the lab's real log (lidar_t on RPLIDAR_LASER, pose_xyt_t on SLAM_POSE,
    maebot_encoder_t on MAEBOT_ENCODERS)."""
    assert messages.fingerprint(msgs.lidar_t).hex() == "89dc5b879a5056cf"
    assert messages.fingerprint(msgs.pose_xyt_t).hex() == "1f317af1246276ac"
    assert messages.fingerprint(msgs.maebot_encoder_t).hex() == "7d090bfb221d74f9"


def test_lidar_round_trip():
    m = msgs.lidar_t()
    m.utime, m.num_ranges = 123, 3
    m.ranges, m.thetas, m.times, m.intensities = [1.0, 2.0, 0.0], [0.0, 0.5, 6.0], [1, 2, 3], [0.0] * 3
    back = msgs.lidar_t.decode(m.encode())
    assert back.utime == 123 and back.num_ranges == 3
    np.testing.assert_allclose(back.ranges, m.ranges)
    assert list(back.times) == [1, 2, 3]


def test_type_for_prefers_the_channel_type():
    data = messages.pose_msg(1, 0, 0, 0, msgs.odometry_t).encode()
    assert messages.type_for(data, "ODOMETRY") is msgs.odometry_t
    assert messages.type_for(data, "TRUE_POSE") is msgs.pose_xyt_t
    assert messages.type_for(b"\0" * 8) is None
