"""Interaction-aware prediction of people (people react to the robot) and the keep-right convention."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agents.ground_robot.control.contract import LocalPlanProblem
from agents.ground_robot.control.convention import keep_right_goal
from agents.ground_robot.control.costmap import INSCRIBED, build_costmap
from agents.ground_robot.control.interaction import nominal_robot_xy, react_people
from agents.ground_robot.control.params import CostmapParams, KeepRight, PeopleReaction, PFMPEPCParams
from agents.ground_robot.control.pfmpepc import (
    draw_prediction_noise,
    obstacle_field_for,
    pfmpepc_plan,
    predict,
)
from agents.ground_robot.control.reference import reference_plan, reference_predict

DT, S = 0.2, 21


def _walker(x0, y0, vx, vy=0.0):
    """Constant-velocity prediction (1, S, 2) of one person."""
    k = np.arange(S)[:, None] * DT
    return (np.array([x0, y0]) + k * np.array([vx, vy]))[None]


def _robot_line(v_mps, y_m=0.0):
    """A robot driving along +x at ``v_mps`` from (0, y_m): (1, S, 2)."""
    k = np.arange(S)[:, None] * DT
    return (np.array([0.0, y_m]) + k * np.array([v_mps, 0.0]))[None]


def _corridor_costmap(half_width_m=0.9):
    """Walls along y = +-half_width_m (scan points), x in [-2, 8]; the bench's costmap inflation."""
    xs = np.arange(-2.0, 8.0, 0.05)
    pts = np.concatenate([np.column_stack([xs, np.full_like(xs, y)]) for y in (-half_width_m, half_width_m)])
    cp = CostmapParams(robot_radius_m=0.25, inflation_radius_m=0.55, decay_per_m=10.0)
    return build_costmap((-2.0, -2.0), (80, 200), cp, obstacle_points_xy_m=pts)


def test_head_on_person_moves_aside_to_its_right_and_slows():
    person = _walker(4.0, 0.0, -1.3)
    out = react_people(person, _robot_line(0.4), DT, PeopleReaction(), 0.25, 0.25)[0, 0]
    lateral = out[:, 1]
    assert lateral.max() >= 0.3  # aside by at least 0.3 m, to its right (walking -x: +y)
    # and it keeps clear of the robot: centre distance at least the two radii at every step
    gap = np.hypot(*(out - _robot_line(0.4)[0]).T)
    assert gap.min() >= 0.5
    # the constant-velocity prediction walks through the robot
    assert np.hypot(*(person[0] - _robot_line(0.4)[0]).T).min() < 0.1


@pytest.mark.parametrize("offset", [0.2, -0.2])
def test_person_steps_away_from_the_robots_side(offset):
    out = react_people(_walker(4.0, offset, -1.3), _robot_line(0.4), DT, PeopleReaction(), 0.25, 0.25)
    assert np.sign(out[0, 0, -1, 1]) == np.sign(offset) and abs(out[0, 0, -1, 1]) > abs(offset) + 0.2


def test_standing_people_and_nobody_are_left_as_given():
    still = np.broadcast_to(np.array([2.0, 0.0]), (1, S, 2)).copy()
    out = react_people(still, _robot_line(0.4), DT, PeopleReaction(), 0.25, 0.25)
    np.testing.assert_array_equal(out[0], still)
    assert react_people(np.zeros((0, S, 2)), _robot_line(0.4), DT, PeopleReaction(), 0.25, 0.25).shape == (
        1, 0, S, 2)


def test_people_do_not_step_into_a_wall():
    cm = _corridor_costmap(0.6)  # a narrow corridor: the person's right wall is 0.6 m off its line
    out = react_people(_walker(4.0, 0.0, -1.3), _robot_line(0.4), DT,
                       replace(PeopleReaction(), max_side_mps=2.0), 0.25, 0.25, (cm,))
    assert (cm.cost_at(out[0, 0]) < INSCRIBED).all()


def test_nominal_loop_drives_towards_the_equilibrium_point():
    xy = nominal_robot_xy([0.0, 0.0, 0.0], [0.0, 0.0], [[2.0, 0.0, 0.0], [2.0, 0.5, -0.5]], PFMPEPCParams())
    assert xy.shape == (2, 21, 2)
    assert xy[0, -1, 0] > 0.8 and abs(xy[0, -1, 1]) < 1e-9
    assert xy[1, -1, 1] > 0.2  # the left candidate goes left


def _reacting_problem():
    cm = _corridor_costmap()
    person = _walker(3.0, 0.05, -1.2)
    params = PFMPEPCParams(n_candidates=40, n_particles=8, people_react=PeopleReaction(),
                           keep_right=KeepRight(), robot_radius_m=0.25)
    prob = LocalPlanProblem((0.0, 0.0, 0.0), (0.3, 0.0), (1.0, 0.0, 0.0), people_xy_m=person, costmap=cm)
    return params, prob


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_reacting_prediction_equals_reference(backend):
    params, prob = _reacting_problem()
    field = obstacle_field_for(prob, params)
    noise = draw_prediction_noise(np.random.default_rng(3), params)
    cands = np.array([[2.0, 0.0, 0.0], [2.0, -0.3, 0.3], [1.0, 0.4, -0.2], [0.0, 0.0, 0.0]])
    got = predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params, noise,
                  backend=backend)
    ref = reference_predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params, noise)
    np.testing.assert_allclose(got.cost, ref.cost, rtol=1e-9)
    np.testing.assert_allclose(got.collision_prob, ref.collision_prob)
    # people who react make a difference for the candidates that drive at them
    plain = predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field,
                    replace(params, people_react=None), noise, backend=backend)
    assert not np.allclose(plain.cost, got.cost)


def test_full_cycle_with_reaction_and_keep_right_equals_reference():
    params, prob = _reacting_problem()
    got = pfmpepc_plan(prob, params, np.random.default_rng(9))
    ref = reference_plan(prob, params, np.random.default_rng(9))
    assert got.status == ref.status
    np.testing.assert_allclose(got.command, ref.command, atol=1e-12)
    np.testing.assert_allclose(got.equilibrium_point, ref.equilibrium_point, atol=1e-12)
    assert got.extras["keep_right_shift_m"] < 0.0 or got.extras["keep_right_shift_m"] > 0.0


def test_keep_right_picks_the_right_side_in_a_symmetric_corridor():
    cm = _corridor_costmap()
    goal, shift = keep_right_goal((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), _walker(4.0, 0.0, -1.2), DT, KeepRight(),
                                  (cm,))
    assert shift > 0.3 and goal[1] == pytest.approx(-shift) and goal[0] == pytest.approx(1.0)
    assert cm.cost_at(np.array([goal[:2]]))[0] <= KeepRight().max_cost  # off the wall
    # heading -x, the right is +y
    goal, shift = keep_right_goal((0.0, 0.0, np.pi), (-1.0, 0.0, np.pi), _walker(-4.0, 0.0, 1.2), DT,
                                  KeepRight(), (cm,))
    assert shift > 0.3 and goal[1] > 0.3


def test_keep_right_goes_left_when_the_right_is_taken():
    cm = _corridor_costmap()
    # the person walks along the robot's right wall: no room to its right, so the robot keeps left
    goal, shift = keep_right_goal((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), _walker(4.0, -0.5, -1.2), DT, KeepRight(),
                                  (cm,))
    assert shift <= 0.0 and goal[1] >= 0.0


@pytest.mark.parametrize("person", [
    _walker(4.0, 0.0, 1.2),          # walking away (same direction)
    _walker(4.0, 2.0, -1.2),         # head-on but far off the line
    _walker(-2.0, 0.0, 1.2),         # behind the robot
    np.broadcast_to(np.array([3.0, 0.0]), (1, S, 2)),   # standing
])
def test_keep_right_leaves_the_goal_when_nobody_comes_head_on(person):
    goal, shift = keep_right_goal((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), person, DT, KeepRight())
    assert shift == 0.0 and goal == (1.0, 0.0, 0.0)


def test_compiled_reaction_equals_the_numpy_oracle():
    from agents.ground_robot.control.interaction import react_people_fast

    cm = _corridor_costmap(0.7)
    people = np.concatenate([_walker(4.0, 0.1, -1.3), _walker(3.0, -0.4, -0.8, 0.1),
                             np.broadcast_to(np.array([2.0, 0.5]), (1, S, 2))])
    cands = [[2.0, 0.0, 0.0], [2.0, -0.3, 0.3], [0.0, 0.0, 0.0]]
    robots = nominal_robot_xy([0.0, 0.0, 0.0], [0.3, 0.0], cands, PFMPEPCParams())
    for costmaps in ((), (cm,)):
        a = react_people(people, robots, DT, PeopleReaction(), 0.25, 0.25, costmaps)
        b = react_people_fast(people, robots, DT, PeopleReaction(), 0.25, 0.25, costmaps)
        np.testing.assert_allclose(b, a, atol=1e-9)
