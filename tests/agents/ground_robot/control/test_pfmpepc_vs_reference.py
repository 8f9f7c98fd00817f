"""The vectorised PF-MPEPC (numba and numpy paths) against the plain loop reference."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agents.ground_robot.control.contract import LocalPlanProblem
from agents.ground_robot.control.params import PFMPEPCParams
from agents.ground_robot.control.pfmpepc import (
    draw_prediction_noise,
    obstacle_field_for,
    pfmpepc_plan,
    predict,
)
from agents.ground_robot.control.reference import reference_plan, reference_predict


def _problem():
    wall = np.column_stack([np.full(15, 1.2), np.linspace(-0.35, 0.35, 15)])
    people = np.array([[[1.0, 0.8], [1.0, 0.7], [1.0, 0.6]], [[2.5, -1.0], [2.4, -0.9], [2.3, -0.8]]])
    return LocalPlanProblem((0.1, -0.1, 0.2), (0.15, 0.05), (2.5, 0.3, 0.0),
                            obstacle_points_xy_m=wall, people_xy_m=people)


@pytest.mark.parametrize("sigma", [0.05, 0.01])
@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_costs_equal_reference_on_same_draws(backend, sigma):
    params = PFMPEPCParams(horizon_steps=12, n_particles=16, likelihood_sigma=sigma,
                           ep_noise_std=(0.03, 0.02, 0.02))
    prob = _problem()
    field = obstacle_field_for(prob, params)
    rng = np.random.default_rng(31)
    noise = draw_prediction_noise(rng, params)
    cands = np.array([[2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [1.0, 1.2, -0.5], [1.5, -0.6, 1.0],
                      [0.05, 1.5, 1.5], [1.9, -1.5, -1.5], [0.7, 0.3, 0.2]])
    got = predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params, noise,
                  backend=backend)
    ref = reference_predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params, noise)
    np.testing.assert_allclose(got.cost, ref.cost, rtol=1e-9)
    np.testing.assert_allclose(got.terms, np.array(ref.terms), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.command, np.array(ref.command), atol=1e-12)
    np.testing.assert_allclose(got.collision_prob, ref.collision_prob)
    np.testing.assert_array_equal(got.first_collision_step, ref.first_collision_step)
    np.testing.assert_allclose(got.mean_xyth[..., :2], np.array(ref.mean_xy), atol=1e-12)
    # the comparison exercised the resampling branch (8.27) and the obstacle term
    assert sum(ref.n_resampled) > 0
    assert np.any(got.terms[:, 3] > 0)


def test_different_draws_give_different_costs():
    # guards the test above against a cost that ignores the noise
    params = PFMPEPCParams(horizon_steps=12, n_particles=16)
    prob = _problem()
    field = obstacle_field_for(prob, params)
    cands = np.array([[1.5, -0.6, 1.0]])
    a = predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params,
                draw_prediction_noise(np.random.default_rng(1), params))
    b = predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params,
                draw_prediction_noise(np.random.default_rng(2), params))
    assert a.cost[0] != b.cost[0]


def test_full_cycle_equals_reference_cycle():
    params = PFMPEPCParams(horizon_steps=10, n_particles=8, n_candidates=30)
    prob = _problem()
    warm = (1.0, 0.5, 0.3)
    got = pfmpepc_plan(prob, params, np.random.default_rng(41), warm_start_pose=warm)
    ref = reference_plan(prob, params, np.random.default_rng(41), warm_start_pose=warm)
    assert got.status == ref.status
    assert got.cost == pytest.approx(ref.cost, rel=1e-9)
    np.testing.assert_allclose(got.command, ref.command, atol=1e-12)
    np.testing.assert_allclose(got.equilibrium_point, ref.equilibrium_point, atol=1e-12)
    np.testing.assert_allclose(got.trajectory[:, :2], ref.trajectory[:, :2], atol=1e-12)
    assert got.n_evaluated == ref.n_evaluated == 30


@pytest.mark.parametrize("backend", ["numba", "numpy"])
def test_degenerate_candidates_at_rest_equal_reference(backend):
    # robot at rest and candidates on the robot (rho = 0): the bearing conventions of (8.3) at rho = 0
    params = PFMPEPCParams(horizon_steps=8, n_particles=10)
    prob = LocalPlanProblem((0.3, 0.2, -0.4), (0.0, 0.0), (1.0, 0.0, 0.0))
    field = obstacle_field_for(prob, params)
    noise = draw_prediction_noise(np.random.default_rng(8), params)
    cands = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.3], [0.0, -1.0, 1.2], [0.3, 0.0, 0.0]])
    got = predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params, noise,
                  backend=backend)
    ref = reference_predict(prob.robot_pose, prob.robot_velocity, prob.goal_pose, cands, field, params, noise)
    np.testing.assert_allclose(got.cost, ref.cost, rtol=1e-9)
    np.testing.assert_allclose(got.command, np.array(ref.command), atol=1e-12)


def _head_on():
    """A person walking straight at the robot at 1.2 m/s, 1.6 m ahead: over the 4 s horizon the
    constant-velocity prediction crosses every trajectory, standing still included (people who give
    way are off: this is the rule for people predicted not to)."""
    params = PFMPEPCParams(n_candidates=60, n_particles=12, people_react=None)
    t = np.arange(params.horizon_steps + 1) * params.dt_s
    person = np.stack([1.6 - 1.2 * t, np.zeros_like(t)], axis=1)[None]
    return params, LocalPlanProblem((0.0, 0.0, 0.0), (0.2, 0.0), (3.0, 0.0, 0.0), people_xy_m=person)


def test_everything_collides_later_evades_instead_of_braking():
    params, prob = _head_on()
    got = pfmpepc_plan(prob, params, np.random.default_rng(5))
    assert got.status.value == "ok" and got.extras["choice"] == "evade"
    assert got.extras["collision_prob"] >= 0.5 and got.extras["first_collision_s"] >= params.evade_min_s
    # the old rule (always brake when the best point is likely to collide) stands still in front of the person
    old = pfmpepc_plan(prob, replace(params, evade_min_s=None), np.random.default_rng(5))
    assert old.status.value == "blocked" and old.command[0] <= 0.2
    # and the evading trajectory collides later than the braking one
    assert got.extras["first_collision_s"] > old.extras["first_collision_s"]
    ref = reference_plan(prob, params, np.random.default_rng(5))
    assert ref.status == got.status
    np.testing.assert_allclose(got.command, ref.command, atol=1e-12)
    np.testing.assert_allclose(got.equilibrium_point, ref.equilibrium_point, atol=1e-12)


def test_imminent_collision_everywhere_brakes():
    params, prob = _head_on()
    t = np.arange(params.horizon_steps + 1) * params.dt_s
    person = np.stack([0.7 - 1.2 * t, np.zeros_like(t)], axis=1)[None]  # 0.2 m surface gap, closing fast
    prob = replace(prob, people_xy_m=person)
    got = pfmpepc_plan(prob, params, np.random.default_rng(5))
    assert got.status.value == "blocked" and got.extras["first_collision_s"] < params.evade_min_s
    ref = reference_plan(prob, params, np.random.default_rng(5))
    assert ref.status == got.status
    np.testing.assert_allclose(got.command, ref.command, atol=1e-12)
