"""The exploration state machine on hand-made maps: bans and their retries, no progress, the
way home from inside the clearance, waiting out a doubtful map, and pausing while lost."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import mbot_lcm_msgs as msgs
from botlab.config import ConfigError, default_config, load_config
from botlab.maps.grid import OccupancyGrid
from botlab.planning.exploration import Ban, Exploration, State, Status

S = 1_000_000  # us per s
FREE, WALL = -100, 100
HOME = (0.14, 0.75, 0.0)   # 0.09 m from the west wall's face: inside the 0.15 m clearance
OPEN = (0.5, 0.75, 0.0)    # well clear of the walls


def room(unknown_from: int | None = None) -> np.ndarray:
    """A 2 m x 1.5 m walled room of 0.05 m cells; columns from ``unknown_from`` on unknown."""
    cells = np.full((30, 40), FREE, np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = WALL
    if unknown_from is not None:
        cells[1:-1, unknown_from:-1] = 0
    return cells


def grid(cells: np.ndarray) -> OccupancyGrid:
    return OccupancyGrid(0.0, 0.0, 0.05, cells)


def explorer(**exploration) -> Exploration:
    return Exploration(default_config().replace(exploration=exploration) if exploration else default_config())


def poses(path) -> np.ndarray:
    return path[:, :2]


def start_at_home(ex: Exploration, g: OccupancyGrid, version: int = 0, home=HOME):
    d = ex.update(0, g, home, map_version=version)
    assert ex.home == home
    return d


def test_home_inside_the_clearance_is_reached():
    """A start 0.09 m from a wall (the clearance is 0.15 m) is where the path home ends."""
    ex = explorer()
    start_at_home(ex, grid(room(unknown_from=30)))
    g = grid(room())                      # then all known: nothing left to explore
    far = (1.5, 0.75, math.pi)
    d = ex.update(S, g, far, map_version=1)
    assert d.state == State.RETURNING_HOME and d.path is not None and len(d.path) > 2
    xy = poses(d.path)
    # it ends home_backoff short of the start, away from the wall (west of it)
    assert np.allclose(xy[0], far[:2]) and np.allclose(xy[-1], ex.goal[:2])
    assert math.dist(ex.goal[:2], HOME[:2]) == pytest.approx(ex.cfg.home_backoff) and ex.goal[0] > HOME[0]
    # every pose but the last keeps the planning clearance; the last stretch only home_clearance
    dist = ex.planner.distances
    for x, y in xy[1:-1]:
        assert dist(*dist.world_to_cell(x, y)) > ex.cfg.planning_clearance
    t = 2 * S
    for _ in range(20):                   # the robot drove there and stands there
        d = ex.update(t, g, ex.goal, map_version=1)
        t += S // 10
    assert d.state == State.COMPLETED_EXPLORATION, d.reason
    assert f"home, {ex.cfg.home_backoff:.3f} m from the start" in ex.reason


def test_a_robot_stopped_short_beside_the_wall_drives_the_last_stretch_from_where_it_stands():
    ex = explorer()
    start_at_home(ex, grid(room(unknown_from=30)))
    ex.planner.set_map(grid(room()))
    short = (0.2, 0.75, math.pi)          # 6 cm short of home, itself inside the clearance
    plan = ex.plan_home(short)
    assert plan.found and np.allclose(plan.poses[:, :2], [short[:2], ex.goal[:2]])
    assert math.dist(ex.goal[:2], HOME[:2]) == pytest.approx(ex.cfg.home_backoff) and ex.goal[0] > HOME[0]


def test_a_spurious_obstacle_at_home_does_not_end_the_mission():
    ex = explorer(plan_patience=10.0)
    start_at_home(ex, grid(room(unknown_from=30)))
    clean = grid(room())
    doubtful = room()
    doubtful[14:17, 4] = WALL             # a spurious return beside home: the last stretch is blocked
    bad = grid(doubtful)
    far = (1.5, 0.75, math.pi)
    d = ex.update(S, bad, far, map_version=1)
    assert d.state == State.RETURNING_HOME
    assert d.path is not None and len(d.path) == 1      # stopped while the map settles
    assert "waiting for the map to settle" in d.reason
    for k in range(2, 9):                                      # 8 s: still within the patience
        d = ex.update(k * S, bad, far, map_version=k)
        assert d.state == State.RETURNING_HOME, d.reason
    d = ex.update(9 * S, clean, far, map_version=9)          # the map cleared the doubtful cells
    assert d.state == State.RETURNING_HOME and d.path is not None
    assert np.allclose(poses(d.path)[-1], ex.goal[:2])


def test_a_goal_blocked_for_longer_than_the_patience_fails_the_mission_and_says_why():
    ex = explorer(plan_patience=3.0)
    start_at_home(ex, grid(room(unknown_from=30)))
    walled = room()
    walled[1:-1, 20] = WALL               # home cut off from the robot
    g = grid(walled)
    t, d = S, None
    for k in range(1, 8):
        d = ex.update(t, g, (1.5, 0.75, 0.0), map_version=k)
        if d.state == State.FAILED_EXPLORATION:
            break
        t += S
    assert d.state == State.FAILED_EXPLORATION
    assert d.reason.startswith("gave up after") and "cannot plan home" in d.reason
    assert (t - S) / S > 3.0              # not before the patience ran out


def test_a_robot_that_cannot_plan_from_where_it_stands_waits_instead_of_going_home():
    ex = explorer(start_escape_radius=0.05)
    cells = room(unknown_from=30)
    g = grid(cells)
    d = ex.update(0, g, (0.08, 0.08, 0.0), map_version=0)     # in a corner, no escape cell near
    assert d.state == State.EXPLORING_MAP
    assert "cannot plan from here" in d.reason and len(d.path) == 1


def test_frontiers_none_can_reach_yet_are_waited_for_before_going_home():
    """A spurious wall across the room at the start: the frontier behind it is unreachable
    until the map clears it."""
    ex = explorer(frontier_patience=5.0)
    blocked = room(unknown_from=30)
    blocked[1:-1, 15] = WALL
    g = grid(blocked)
    d = ex.update(0, g, HOME, map_version=0)
    assert d.state == State.EXPLORING_MAP and len(d.path) == 1
    assert "1 unreachable" in d.reason and "waiting for the map to settle" in d.reason
    for k in range(1, 5):
        assert ex.update(k * S, g, HOME, map_version=k).state == State.EXPLORING_MAP
    d = ex.update(5 * S, grid(room(unknown_from=30)), HOME, map_version=5)   # cleared
    assert d.state == State.EXPLORING_MAP and len(d.path) > 1
    # never cleared: home once the patience is out, saying what was left
    ex = explorer(frontier_patience=5.0)
    for k in range(8):
        d = ex.update(k * S, g, HOME, map_version=k)
    assert ex.state in (State.RETURNING_HOME, State.COMPLETED_EXPLORATION)
    assert "1 unreachable" in ex.left


def test_no_progress_bans_the_target_and_a_ban_lapses_once_the_map_grows():
    ex = explorer(stuck_timeout=5.0, retry_growth=0.25, ban_retries=1, blacklist_radius=1.0)
    g = grid(room(unknown_from=30))       # one frontier, at x = 1.5 m
    d = start_at_home(ex, g, home=OPEN)
    assert d.state == State.EXPLORING_MAP and d.path is not None
    t = 0
    stand = (0.8, 0.75, 0.0)               # the robot stands here, away from home, not moving
    while not ex.bans:                    # the robot never moves
        t += S // 10
        d = ex.update(t, g, stand, map_version=0)
    assert [b.why for b in ex.bans] == ["no progress"] and 5 * S < t < 6 * S
    while ex.state == State.EXPLORING_MAP and t < 100 * S:  # each spot of the long frontier in turn
        t += S // 10
        d = ex.update(t, g, stand, map_version=0)
    assert {b.why for b in ex.bans} == {"no progress"}
    assert d.state == State.RETURNING_HOME and "1 banned" in ex.left
    # the same map once more at home, at rest: nothing new, done
    done = copy.deepcopy(ex)
    for k in range(10):
        d2 = done.update(t + (k + 1) * S // 10, g, OPEN, map_version=1 + k)
    assert d2.state == State.COMPLETED_EXPLORATION and "1 banned" in done.reason
    # the map grows (another 0.5 m of the room seen): the banned frontier is tried again
    grown = grid(room(unknown_from=35))
    for k in range(10):
        d = ex.update(t + (k + 1) * S // 10, grown, OPEN, map_version=100 + k)
        if d.state == State.EXPLORING_MAP:
            break
    assert d.state == State.EXPLORING_MAP and d.path is not None, d.reason
    # banned again, it stays banned: ban_retries = 1
    ex._ban(ex.target, "no progress")
    again = [b for b in ex.bans if b.times == 2]
    assert len(again) == 1
    ex._known_m2 += 10.0
    assert not ex._lapsed(again[0])


def test_the_blacklist_keeps_targets_away_from_a_ban_while_it_holds():
    ex = explorer(blacklist_radius=0.15, retry_growth=0.25, ban_retries=2)
    ex.bans = [Ban(1.0, 1.0, "no path", known_m2=1.0)]
    ex._known_m2 = 1.1
    xs, ys = np.array([1.0, 1.1, 1.2]), np.array([1.0, 1.0, 1.0])
    assert ex._allowed(xs, ys).tolist() == [False, False, True]
    ex._known_m2 = 1.25                   # 0.25 m^2 learnt since: the ban lapses
    assert ex._allowed(xs, ys).all()


def test_a_reached_target_whose_frontier_stays_is_banned():
    ex = explorer()
    g = grid(room(unknown_from=30))
    start_at_home(ex, g)
    target = ex.target
    spot = (target.x, target.y, 0.0)
    ex.update(S, g, spot, map_version=1)      # arrived
    d = ex.update(2 * S, g, spot, map_version=2)  # a new map, frontier still there
    assert [b.why for b in ex.bans] == ["reached, frontier still there"]
    assert d.path is not None


def test_lost_slam_stops_the_robot_and_the_mission_resumes_once_found():
    ex = explorer()
    g = grid(room(unknown_from=30))
    start_at_home(ex, g)
    d = ex.update(S, g, (0.5, 0.75, 0.0), lost=True, map_version=1)
    assert d.path is not None and len(d.path) == 1 and ex.paused
    assert ex.update(2 * S, g, (0.5, 0.75, 0.0), lost=True, map_version=2).path is None
    d = ex.update(3 * S, g, (0.5, 0.75, 0.0), map_version=2)
    assert not ex.paused and d.state == State.EXPLORING_MAP and len(d.path) > 1


@pytest.mark.parametrize("key,value", [("plan_patience", 0.0), ("frontier_patience", 0.0), ("home_clearance", -0.1),
                                       ("ban_retries", -1), ("retry_growth", 0.0)])
def test_the_patience_and_retry_keys_are_bounded(key, value):
    with pytest.raises(ConfigError, match=f"exploration.{key}"):
        load_config(overrides=[f"exploration.{key}={value}"])


def test_states_and_statuses_carry_exploration_status_t_numbers():
    # the node sends int(state) and int(status) as they are
    t = msgs.exploration_status_t
    assert [int(s) for s in State] == [t.STATE_INITIALIZING, t.STATE_EXPLORING_MAP, t.STATE_RETURNING_HOME,
                                       t.STATE_COMPLETED_EXPLORATION, t.STATE_FAILED_EXPLORATION]
    assert [int(s) for s in Status] == [t.STATUS_IN_PROGRESS, t.STATUS_COMPLETE, t.STATUS_FAILED]
