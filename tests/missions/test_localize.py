"""Global localization: the robot does not know where it starts in a known maze."""

from __future__ import annotations

import json

import numpy as np

from botlab.cli import main
from botlab.planning.wander import WanderParams, WanderState, wander_step


def test_global_localization_converges_and_is_right(capsys):
    rc = main(["localize", "--world", "maze", "--global", "--seed", "7", "--json"])
    r = json.loads(capsys.readouterr().out)
    assert rc == 0, r
    assert r["converged"] and r["time_to_converge_s"] <= 60
    assert r["final_error_m"] <= 0.05 and r["final_heading_error_deg"] <= 5
    assert r["claims_while_wrong"] == 0 and r["collisions"] == 0


def test_a_look_alike_place_is_not_claimed_when_the_coarse_pass_ranks_the_true_place_low(capsys):
    """maze:16:5x6, seed 11: the cloud gathers at a look-alike place 2.9 m off; the exhaustive
    search's coarse pass ranks the true place 84th, so refining only its 12 best peaks missed it
    and the look-alike was claimed as unique. With ``slam.search_peaks`` peaks it finds the true
    place, and the filter converges there."""
    rc = main(["localize", "--world", "maze:16:5x6", "--global", "--seed", "11", "--json"])
    r = json.loads(capsys.readouterr().out)
    assert r["claims_while_wrong"] == 0, r
    assert rc == 0 and r["converged"] and r["final_error_m"] <= 0.05, r
    rc = main(["--set", "slam.search_peaks=12", "localize", "--world", "maze:16:5x6", "--global", "--seed", "11",
               "--json"])
    assert json.loads(capsys.readouterr().out)["claims_while_wrong"] > 0  # what it guards against


def test_wander_drives_into_open_space_and_turns_away_from_walls():
    p = WanderParams(robot_radius=0.1)
    angles = np.linspace(-np.pi, np.pi, 360, endpoint=False)
    state = WanderState()
    open_ahead = np.where(np.abs(angles) < 0.5, 3.0, 0.6)
    wander_step(state, open_ahead, angles, 0.0, p)           # chooses the open heading
    assert abs(state.heading) < 0.5
    v, w = wander_step(state, open_ahead, angles, state.heading, p)
    assert v == p.forward_speed and state.driving
    wall_ahead = np.where(np.abs(angles) < 0.8, 0.2, 3.0)
    v, w = wander_step(state, wall_ahead, angles, 0.0, p)
    assert v == 0 and w != 0 and not state.driving
    assert abs(state.heading) > 0.8  # a new heading, away from the wall
    assert wander_step(WanderState(), np.zeros(0), np.zeros(0), 0.0, p) == (0.0, 0.0)


def test_wander_drives_along_a_wall_it_was_put_down_beside():
    """0.13 m from a wall on its left (inside the widened disc) and open ahead: it drives."""
    p = WanderParams(robot_radius=0.1)
    angles = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    with np.errstate(divide="ignore"):
        side = np.where(np.sin(angles) > 0.05, 0.13 / np.sin(angles), np.inf)
    ranges = np.minimum(side, 3.0)  # a wall along y = 0.13, open 3 m elsewhere
    state = WanderState(heading=0.0)
    v, w = wander_step(state, ranges, angles, 0.0, p)
    assert v == p.forward_speed and state.driving
