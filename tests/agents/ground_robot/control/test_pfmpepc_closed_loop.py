"""PF-MPEPC in an open-loop unicycle world: avoids what is between robot and goal, within limits."""

from __future__ import annotations

import numpy as np
import pytest

from agents.ground_robot.control import (
    LocalPlanProblem,
    PFMPEPCParams,
    PlanStatus,
    local_goal_on_path,
    pfmpepc_plan,
)


def _planner(params, rng, path, people=None):
    state = {"warm": None}

    def plan(pose, vel, scan):
        goal = local_goal_on_path(path, pose[:2], 1.5)
        prob = LocalPlanProblem(tuple(pose), vel, goal, obstacle_points_xy_m=scan, people_xy_m=people)
        res = pfmpepc_plan(prob, params, rng, warm_start_pose=state["warm"])
        state["warm"] = res.extras.get("equilibrium_pose_map")
        return res

    return plan


def _assert_limits(commands, params, v0=(0.0, 0.0)):
    c = np.vstack([v0, commands])
    eps = 1e-9
    assert np.all(c[:, 0] <= params.v_max_mps + eps) and np.all(c[:, 0] >= params.v_min_mps - eps)
    assert np.all(np.abs(c[:, 1]) <= params.w_max_radps + eps)
    assert np.all(np.abs(np.diff(c[:, 0])) <= params.a_max_mps2 * params.dt_s + eps)
    assert np.all(np.abs(np.diff(c[:, 1])) <= params.dw_max_radps2 * params.dt_s + eps)


def test_avoids_a_box_between_robot_and_goal(world):
    params = PFMPEPCParams(n_candidates=200, n_particles=30)  # Table 9.1 tuning, lighter budget
    segs = world.box(2.0, 0.0, 0.25, 0.25)
    path = np.array([[0.0, 0.0], [4.0, 0.0]])
    run = world.run_closed_loop(_planner(params, np.random.default_rng(0), path), (0.0, 0.0, 0.0),
                                (4.0, 0.0, 0.0), segs, params.dt_s, t_max_s=45.0)
    clearance = world.dist_to_segments(run.poses[:, :2], segs)
    assert clearance.min() > params.robot_radius_m + 0.1, clearance.min()
    assert np.hypot(*(run.poses[-1, :2] - [4.0, 0.0])) < 0.15, run.poses[-1]
    # it really went around: the straight line would have hit the box
    assert np.abs(run.poses[:, 1]).max() > 0.45
    _assert_limits(run.commands, params)
    assert all(s is PlanStatus.OK for s in run.statuses)


def test_avoids_a_predicted_person_on_the_path(world):
    params = PFMPEPCParams(n_candidates=200, n_particles=30)
    path = np.array([[0.0, 0.0], [4.0, 0.0]])
    person = np.array([[2.0, 0.05]])
    run = world.run_closed_loop(_planner(params, np.random.default_rng(1), path, people=person),
                                (0.0, 0.0, 0.0), (4.0, 0.0, 0.0), [], params.dt_s, t_max_s=45.0)
    d = np.hypot(run.poses[:, 0] - 2.0, run.poses[:, 1] - 0.05)
    assert d.min() > 0.25 + params.robot_radius_m, d.min()  # person radius + robot radius
    assert np.hypot(*(run.poses[-1, :2] - [4.0, 0.0])) < 0.15
    _assert_limits(run.commands, params)


def test_without_obstacle_goes_straight_and_fast():
    params = PFMPEPCParams(n_candidates=100, n_particles=20)
    res = pfmpepc_plan(LocalPlanProblem((0.0, 0.0, 0.0), (0.4, 0.0), (1.5, 0.0, 0.0)), params,
                       np.random.default_rng(2))
    assert res.status is PlanStatus.OK
    assert res.command[0] == pytest.approx(0.4, abs=0.06)
    assert abs(res.command[1]) < 0.1
    assert res.trajectory.shape == (params.horizon_steps + 1, 3)
    assert res.trajectory_cov is not None and res.trajectory_cov.shape == (params.horizon_steps + 1, 2, 2)
    # the uncertainty of the prediction grows along the horizon (Fig. 8.3)
    tr = np.trace(res.trajectory_cov, axis1=1, axis2=2)
    assert tr[0] == 0.0 and tr[-1] > tr[len(tr) // 2] > 0.0


def test_wall_across_the_way_is_blocked_and_brakes():
    params = PFMPEPCParams(n_candidates=100, n_particles=20)
    ys = np.linspace(-3.0, 3.0, 241)
    wall = np.column_stack([np.full_like(ys, 0.3), ys])  # 0.3 m ahead, robot radius 0.2
    res = pfmpepc_plan(LocalPlanProblem((0.0, 0.0, 0.0), (0.4, 0.0), (2.0, 0.0, 0.0),
                                        obstacle_points_xy_m=wall), params, np.random.default_rng(3))
    assert res.status is PlanStatus.BLOCKED
    assert res.command[0] == pytest.approx(0.4 - params.a_max_mps2 * params.dt_s)


def test_time_budget_skips_the_refinement_round():
    params = PFMPEPCParams(n_candidates=100, n_particles=20)
    prob = LocalPlanProblem((0.0, 0.0, 0.0), (0.0, 0.0), (1.5, 0.0, 0.0))
    full = pfmpepc_plan(prob, params, np.random.default_rng(4))
    short = pfmpepc_plan(prob, params, np.random.default_rng(4), time_budget_s=0.0)
    assert full.extras["rounds"] == 2 and full.n_evaluated == 100
    assert short.extras["rounds"] == 1 and short.n_evaluated < 100
    assert full.cost <= short.cost  # round 2 only adds candidates (same draws)
