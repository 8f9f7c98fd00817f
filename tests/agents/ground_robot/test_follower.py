"""The navigator turns on the spot towards a local goal behind the robot, with hysteresis, then hands
back to the local planner (the closed loop next to a wall and a person is in test_closed_loop.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.ground_robot.control import PFMPEPCParams
from agents.ground_robot.follower import LocalPlannerKind, NavigationParams, NavState, PathNavigator

FAST = PFMPEPCParams(n_candidates=60, n_particles=10)
PATH = np.stack([np.linspace(0.0, 5.0, 51), np.zeros(51)], 1)


def _nav(**kw) -> PathNavigator:
    nav = PathNavigator(NavigationParams(pfmpepc=FAST, **kw), np.random.default_rng(0))
    nav.set_path(PATH)
    return nav


@pytest.mark.parametrize("planner", [LocalPlannerKind.PFMPEPC, LocalPlannerKind.VFH])
def test_turns_on_the_spot_until_within_the_release_angle_then_the_planner_drives(planner) -> None:
    nav = _nav(planner=planner)
    x, y, th = 0.0, 0.0, math.radians(170.0)  # facing away from the path
    dt, w_prev = 0.2, 0.0
    turned = []
    for _ in range(60):
        step = nav.step((x, y, th), (0.0, w_prev))
        v, w = step.command
        if step.planner_status is not None:
            break
        assert step.state is NavState.FOLLOWING and v == 0.0 and abs(w) <= 0.5 + 1e-12
        turned.append(w)
        th += w * dt
        w_prev = w
    else:
        raise AssertionError("never handed back to the local planner")
    # the local goal (1, 0) is at bearing 0: from 170 deg the short way round is clockwise (w < 0)
    assert turned and all(w < 0.0 for w in turned)
    err = math.degrees(math.atan2(math.sin(-th), math.cos(-th)))
    assert abs(err) <= 30.0  # released at rotate_until_rad...
    assert 170.0 - math.degrees(th) >= 140.0  # ...after turning all the way from 170 deg


def test_hysteresis_and_switch() -> None:
    # a fresh navigator 60 deg off: within rotate_in_place_rad (100 deg), the planner drives
    assert _nav().step((0.0, 0.0, math.radians(60.0)), (0.0, 0.0)).planner_status is not None
    # once turning, 60 deg off is still turning (until 30 deg)
    nav = _nav()
    assert nav.step((0.0, 0.0, math.radians(150.0)), (0.0, 0.0)).planner_status is None
    assert nav.step((0.0, 0.0, math.radians(60.0)), (0.0, 0.0)).planner_status is None
    assert nav.step((0.0, 0.0, math.radians(20.0)), (0.0, 0.0)).planner_status is not None
    # off the path (going round something on it) the planner keeps control
    assert _nav().step((0.5, 0.5, math.pi), (0.0, 0.0)).planner_status is not None
    # after a partial path (its end flips sides as people move) too
    nav = _nav()
    nav.set_path(PATH, final=False)
    assert nav.step((0.0, 0.0, math.pi), (0.0, 0.0)).planner_status is not None
    # switched off: the planner is asked even with the goal behind
    assert _nav(rotate_in_place_rad=None).step((0.0, 0.0, math.pi), (0.0, 0.0)).planner_status is not None


@pytest.mark.parametrize(("inside", "until"), [(0.5, 0.6), (4.0, 0.5), (1.0, 0.0)])
def test_bad_turn_angles_are_refused(inside: float, until: float) -> None:
    with pytest.raises(ValueError, match="rotate_in_place_rad"):
        NavigationParams(rotate_in_place_rad=inside, rotate_until_rad=until)


def test_no_turn_on_the_spot_while_someone_walks_close_by() -> None:
    behind = (0.0, 0.0, math.pi)
    # a person walking past 1.5 m away: PF-MPEPC, which predicts them, keeps control
    assert _nav().step(behind, (0.0, 0.0), [[-1.5, 0.0]], [[0.0, 1.0]]).planner_status is not None
    # the same person standing, or walking 3 m away: the turn on the spot
    assert _nav().step(behind, (0.0, 0.0), [[-1.5, 0.0]], [[0.0, 0.0]]).planner_status is None
    assert _nav().step(behind, (0.0, 0.0), [[-3.0, 0.0]], [[0.0, 1.0]]).planner_status is None
