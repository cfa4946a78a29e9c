"""Global localization: the robot does not know where it starts in a known maze."""

from __future__ import annotations

import json

import numpy as np

from botlab.cli import main
from botlab.planning.wander import WanderParams, wander_command


def test_global_localization_converges_and_is_right(capsys):
    rc = main(["localize", "--world", "maze", "--global", "--seed", "7", "--json"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 0, r
    assert r["converged"] and r["time_to_converge_s"] <= 60
    assert r["final_error_m"] <= 0.05 and r["final_heading_error_deg"] <= 5
    assert r["claims_while_wrong"] == 0 and r["collisions"] == 0


def test_wander_drives_into_open_space_and_turns_away_from_walls():
    p = WanderParams(robot_radius=0.1)
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    open_ahead = np.full(360, 3.0)
    v, w = wander_command(open_ahead, angles, p)
    assert v > 0
    wall_ahead = np.where(np.abs(angles) < 0.8, 0.2, 3.0)
    v, w = wander_command(wall_ahead, angles, p)
    assert v == 0 and w != 0
    assert wander_command(np.zeros(0), np.zeros(0), p) == (0.0, 0.0)
