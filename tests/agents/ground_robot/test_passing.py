"""Passing a person head-on in a narrow free space (issue 11): the lane offset and the navigator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.ground_robot.control.passing import Passing, clear_speed, lane_offset
from agents.ground_robot.follower import LocalPlannerKind, NavigationParams, PathNavigator


def corridor(half_width_m: float, x0: float = -2.0, x1: float = 6.0) -> np.ndarray:
    """Scan points of two straight walls at y = +-half_width along x, every 5 cm."""
    xs = np.arange(x0, x1, 0.05)
    return np.concatenate([np.stack([xs, np.full_like(xs, -half_width_m)], 1),
                           np.stack([xs, np.full_like(xs, half_width_m)], 1)])


ONCOMING = ([[3.0, 0.1]], [[-1.2, 0.0]])


@pytest.mark.parametrize(("half", "expected"), [(0.9, 0.45), (0.8, 0.35), (0.7, 0.25), (0.45, 0.0)])
def test_lane_offset_keeps_radius_and_margin_from_the_right_wall(half: float, expected: float) -> None:
    # offset = clearance on the right - robot radius (0.25) - wall margin (0.2), never negative
    off = lane_offset((0.0, 0.0), 0.0, 0.25, corridor(half), *ONCOMING, Passing())
    assert off == pytest.approx(expected, abs=1e-9)


def test_lane_offset_bounded_by_max_offset() -> None:
    off = lane_offset((0.0, 0.0), 0.0, 0.25, corridor(1.25), *ONCOMING, Passing(max_offset_m=0.5))
    assert off == pytest.approx(0.5)


def test_lane_offset_is_the_distance_when_the_path_is_at_an_angle_to_the_walls() -> None:
    # a path bending 0.2 rad across a corridor: the lane still keeps 0.45 m from the wall (0.9 - 0.45)
    off = lane_offset((0.0, 0.0), 0.2, 0.25, corridor(0.9), [[3.0, 0.7]], [[-1.2, -0.2]], Passing())
    assert off == pytest.approx(0.45, abs=1e-9)


def test_lane_offset_measured_at_the_local_goal() -> None:
    # the robot's projection at the middle, the local goal 0.2 m right of it: 0.7 m from the wall there
    off = lane_offset((0.0, 0.0), 0.0, 0.25, corridor(0.9), *ONCOMING, Passing(), at_xy_m=(0.7, -0.2))
    assert off == pytest.approx(0.25, abs=1e-9)


def test_no_pass_in_open_space_or_without_an_oncoming_person() -> None:
    walls = corridor(0.9)
    z = np.zeros((0, 2))
    assert lane_offset((0.0, 0.0), 0.0, 0.25, corridor(1.4), *ONCOMING, Passing()) is None  # 2.8 m > 2.6
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, 0.1]], [[1.2, 0.0]], Passing()) is None  # away
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, 0.1]], [[-0.1, 0.0]], Passing()) is None  # stands
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[7.0, 0.1]], [[-1.2, 0.0]], Passing()) is None  # far
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[-1.0, 0.1]], [[-1.2, 0.0]], Passing()) is None  # past
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, z, z, Passing()) is None


def test_side_of_a_person_already_on_the_right_and_kept_once_passing() -> None:
    walls = corridor(0.9)
    # 0.3 m right of the robot: pass on the left
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, -0.3]], [[-1.2, 0.0]],
                       Passing()) == pytest.approx(-0.45)
    # within tie_m (0.1 m) of the robot's line: the right
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[3.0, -0.05]], [[-1.2, 0.0]],
                       Passing()) == pytest.approx(0.45)
    # passing on the right already: kept, and a person who stopped in front keeps it going
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[1.0, -0.3]], [[0.0, 0.0]], Passing(),
                       side=1.0) == pytest.approx(0.45)
    # ... until the person is past (more than behind_m behind)
    assert lane_offset((0.0, 0.0), 0.0, 0.25, walls, [[-0.6, 0.3]], [[-1.2, 0.0]], Passing(),
                       side=1.0) is None


def test_a_walking_persons_body_and_scan_trail_are_not_a_wall() -> None:
    walls = corridor(0.9)
    # scan points on the person's body (0.3 m from them) and where they were 0.5 s ago, right of the line
    person, vel = np.array([[0.6, 0.25]]), np.array([[-1.2, 0.0]])
    body = np.array([[0.6, -0.05], [1.2, -0.05], [1.0, -0.1]])
    off = lane_offset((0.0, 0.0), 0.0, 0.25, np.concatenate([walls, body]), person, vel, Passing())
    assert off == pytest.approx(0.45)
    # the same point without a walker there is an obstacle: clearance hypot(0.6, 0.05) - 0.45
    off = lane_offset((0.0, 0.0), 0.0, 0.25, np.concatenate([walls, body[:1]]), [[3.0, 0.1]], [[-1.2, 0.0]],
                      Passing())
    assert off == pytest.approx(math.hypot(0.6, 0.05) - 0.45)


def test_passing_params_validated() -> None:
    with pytest.raises(ValueError):
        Passing(speed_mps=0.0)
    with pytest.raises(ValueError):
        Passing(max_offset_m=-0.1)


def _corridor_nav(**kw: object) -> PathNavigator:
    nav = PathNavigator(NavigationParams(**kw), np.random.default_rng(0))  # type: ignore[arg-type]
    nav.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]))
    nav.observe(corridor(0.9), (0.0, 0.0))
    return nav


def test_navigator_drives_the_lane_at_the_passing_speed() -> None:
    nav = _corridor_nav(passing=Passing(step_m=None))
    s = nav.step((0.0, 0.0, 0.0), (0.3, 0.0), *ONCOMING)
    assert nav.passing
    assert s.local_goal is not None
    gx, gy, gth = s.local_goal
    assert (gx, gy, gth) == pytest.approx((0.7, -0.45, 0.0), abs=1e-9)  # 0.7 m ahead, 0.45 m right
    v, w = s.command
    # the follower towards (0.7, -0.45): heading error atan2(-0.45, 0.7), v = 0.4 cos^2(err)
    err = math.atan2(-0.45, 0.7)
    assert w == pytest.approx(max(-0.5, 1.5 * err))
    assert v == pytest.approx(0.4 * math.cos(err) ** 2 * min(1.0, math.hypot(0.7, 0.45) / 0.8))
    # nobody: the local planner (PF-MPEPC) again, its local goal on the path
    s = nav.step((0.0, 0.0, 0.0), (0.3, 0.0), np.zeros((0, 2)), np.zeros((0, 2)))
    assert not nav.passing
    assert s.local_goal == pytest.approx((1.0, 0.0, 0.0))


def test_navigator_without_passing_leaves_the_person_to_the_local_planner() -> None:
    nav = _corridor_nav(planner=LocalPlannerKind.FOLLOWER)
    s = nav.step((0.0, 0.0, 0.0), (0.3, 0.0), *ONCOMING)
    assert not nav.passing and s.local_goal == pytest.approx((1.0, 0.0, 0.0))


def test_partial_path_cut_by_a_walking_person_follows_the_last_complete_path() -> None:
    kw = dict(planner=LocalPlannerKind.FOLLOWER, pass_walking_m=1.0)
    for person_v, moves in (([-1.0, 0.0], True), ([0.0, 0.0], False)):
        nav = PathNavigator(NavigationParams(**kw), np.random.default_rng(0))  # type: ignore[arg-type]
        nav.set_path(np.array([[0.0, 0.0], [10.0, 0.0]]), "p")
        nav.set_path(np.array([[0.0, 0.0], [0.1, 0.0]]), "p", final=False)  # the cloud's cut, 0.1 m ahead
        s = nav.step((0.0, 0.0, 0.0), (0.0, 0.0), [[0.8, 0.0]], [person_v])
        assert nav.passing is moves
        if moves:  # on along the complete path, the person left to the local planner
            assert s.local_goal == pytest.approx((1.0, 0.0, 0.0)) and s.command[0] > 0.0
        else:  # a standing person: the cut is real, wait at the end of the partial path
            assert s.local_goal is None and s.command == (0.0, 0.0)


def test_a_standing_persons_body_is_not_a_wall() -> None:
    # a person standing 0.3 m right of the path 0.6 m ahead, scan points on their body: the lane is still
    # measured from the wall (0.45), not from the person (that would be hypot(0.6, 0.05) - 0.45 = 0.15)
    walls = corridor(0.9)
    body = np.array([[0.6, -0.05], [0.7, -0.1]])
    people, vel = [[3.0, 0.1], [0.6, -0.35]], [[-1.2, 0.0], [0.0, 0.0]]
    off = lane_offset((0.0, 0.0), 0.0, 0.25, np.concatenate([walls, body]), people, vel, Passing())
    assert off == pytest.approx(0.45)


def test_navigator_steps_sideways_first_while_off_its_lane() -> None:
    # in the middle, 0.45 m off the lane: the local goal is step_m (0.35) ahead on the lane, not 0.7 m
    nav = _corridor_nav(passing=Passing())
    s = nav.step((0.0, 0.0, 0.0), (0.3, 0.0), *ONCOMING)
    assert nav.passing and s.local_goal == pytest.approx((0.35, -0.45, 0.0), abs=1e-9)
    # driven at the pass's speed without the follower's slow-down near a goal (0.57 m < 0.8 m away)
    err = math.atan2(-0.45, 0.35)
    assert s.command[0] == pytest.approx(0.4 * math.cos(err) ** 2)
    assert s.command[1] == pytest.approx(-0.5)
    slow = _corridor_nav(passing=Passing(no_slowdown=False)).step((0.0, 0.0, 0.0), (0.3, 0.0), *ONCOMING)
    assert slow.command[0] == pytest.approx(0.4 * math.cos(err) ** 2 * math.hypot(0.35, 0.45) / 0.8)
    # within step_off_m (0.1) of the lane: the pass's look-ahead (0.7 m) again
    nav = _corridor_nav(passing=Passing())
    s = nav.step((0.0, -0.38, 0.0), (0.3, 0.0), *ONCOMING)
    assert nav.passing and s.local_goal == pytest.approx((0.7, -0.45, 0.0), abs=1e-9)


def test_clear_speed_slows_or_stops_for_a_predicted_contact() -> None:
    pose = (0.0, 0.0, 0.0)
    # reach 0.25 + 0.25 + 0.1 = 0.6; a person 1.5 m ahead walking at the robot at 1 m/s: stop
    assert clear_speed(pose, 0.3, 0.0, 0.25, [[1.5, 0.0]], [[-1.0, 0.0]], 0.25, 1.0, 0.1) == 0.0
    # standing 0.95 m ahead: at 0.4 m/s 0.55 m left after 1 s (< 0.6), at 0.2 m/s 0.75 m: half speed
    v = clear_speed(pose, 0.4, 0.0, 0.25, [[0.95, 0.0]], [[0.0, 0.0]], 0.25, 1.0, 0.1)
    assert v == pytest.approx(0.2)
    # 1 m to the side walking past, or alongside 0.55 m away at the robot's speed (not closing): unchanged
    assert clear_speed(pose, 0.3, 0.0, 0.25, [[1.5, 1.0]], [[-1.0, 0.0]], 0.25, 1.0, 0.1) == 0.3
    assert clear_speed(pose, 0.3, 0.0, 0.25, [[0.0, 0.55]], [[0.3, 0.0]], 0.25, 1.0, 0.1) == 0.3
    # nobody, or not moving forward: unchanged
    assert clear_speed(pose, 0.3, 0.2, 0.25, np.zeros((0, 2)), np.zeros((0, 2)), 0.25, 1.0, 0.1) == 0.3
    assert clear_speed(pose, 0.0, 0.5, 0.25, [[0.6, 0.0]], [[-1.0, 0.0]], 0.25, 1.0, 0.1) == 0.0


def test_navigator_guard_stops_the_pass_for_a_person_straight_ahead() -> None:
    # opt-in (guard_s): the person walking at the robot 1.5 m ahead on its lane line stops the pass
    nav = _corridor_nav(passing=Passing(step_m=None, guard_s=1.0))
    s = nav.step((0.0, -0.45, 0.0), (0.3, 0.0), [[1.5, -0.45]], [[-1.0, 0.0]])
    assert nav.passing and s.command[0] == 0.0
    nav = _corridor_nav(passing=Passing(step_m=None))
    s = nav.step((0.0, -0.45, 0.0), (0.3, 0.0), [[1.5, -0.45]], [[-1.0, 0.0]])
    assert nav.passing and s.command[0] > 0.1
