"""VFH+ [202]: around a wall, through a gap wider than the robot, never through a narrower one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from agents.ground_robot.control import LocalPlanProblem, PlanStatus, VFHParams
from agents.ground_robot.control.vfh import polar_histograms, vfh_plan

GOAL = (3.5, 0.0, 0.0)


def _planner(params):
    st = {"s": None}

    def plan(pose, vel, scan):
        res = vfh_plan(LocalPlanProblem(tuple(pose), vel, GOAL, obstacle_points_xy_m=scan), params, st["s"])
        st["s"] = res.extras["state"]
        return res

    return plan


def _wall_with_gap(x_m, y_centre_m, width_m, half_length_m=4.0):
    return [[(x_m, -half_length_m), (x_m, y_centre_m - width_m / 2)],
            [(x_m, y_centre_m + width_m / 2), (x_m, half_length_m)]]


def _crossings_y(poses, x_m):
    x = poses[:, 0]
    i = np.nonzero((x[:-1] < x_m) & (x[1:] >= x_m))[0]
    t = (x_m - x[i]) / (x[i + 1] - x[i])
    return poses[i, 1] + t * (poses[i + 1, 1] - poses[i, 1])


def _limits_ok(commands, p):
    c = np.vstack([[0.0, 0.0], commands])
    assert np.all(c[:, 0] <= p.v_max_mps + 1e-9) and np.all(c[:, 0] >= -1e-9)
    assert np.all(np.abs(c[:, 1]) <= p.w_max_radps + 1e-9)
    assert np.all(np.abs(np.diff(c[:, 0])) <= p.a_max_mps2 * p.dt_s + 1e-9)
    assert np.all(np.abs(np.diff(c[:, 1])) <= p.dw_max_radps2 * p.dt_s + 1e-9)


def test_steers_around_a_wall(world):
    p = VFHParams()
    segs = [[(1.5, -1.0), (1.5, 1.0)]]
    run = world.run_closed_loop(_planner(p), (0.0, 0.0, 0.0), GOAL, segs, p.dt_s, t_max_s=40.0)
    assert np.hypot(*(run.poses[-1, :2] - GOAL[:2])) < 0.15
    assert world.dist_to_segments(run.poses[:, :2], segs).min() > p.robot_radius_m
    assert np.all(np.abs(_crossings_y(run.poses, 1.5)) > 1.0 + p.robot_radius_m)
    _limits_ok(run.commands, p)


def test_goes_through_a_gap_wider_than_the_robot(world):
    p = VFHParams()
    segs = _wall_with_gap(1.5, 0.3, 0.8)
    run = world.run_closed_loop(_planner(p), (0.0, 0.0, 0.0), GOAL, segs, p.dt_s, t_max_s=40.0)
    assert np.hypot(*(run.poses[-1, :2] - GOAL[:2])) < 0.15
    assert world.dist_to_segments(run.poses[:, :2], segs).min() > p.robot_radius_m
    ys = _crossings_y(run.poses, 1.5)
    assert ys.size == 1 and abs(ys[0] - 0.3) < 0.4 - p.robot_radius_m + 1e-9
    _limits_ok(run.commands, p)


def test_refuses_a_gap_narrower_than_the_robot(world):
    p = VFHParams()
    segs = _wall_with_gap(1.5, 0.3, 0.3)  # robot diameter 0.4 m
    run = world.run_closed_loop(_planner(p), (0.0, 0.0, 0.0), GOAL, segs, p.dt_s, t_max_s=40.0)
    assert world.dist_to_segments(run.poses[:, :2], segs).min() > p.robot_radius_m
    # it may go round the end of the wall (|y| > 4 m), never through the gap
    assert np.all(np.abs(_crossings_y(run.poses, 1.5)) > 4.0)
    _limits_ok(run.commands, p)


@pytest.mark.parametrize(("width_m", "free"), [(0.8, True), (0.3, False)])
def test_direction_of_the_gap_is_free_only_if_the_robot_fits(world, width_m, free):
    p = VFHParams()
    pose = (0.6, 0.3, 0.0)
    scan = world.lidar_scan(np.array(pose), _wall_with_gap(1.5, 0.3, width_m))
    h = polar_histograms(LocalPlanProblem(pose, (0.0, 0.0), GOAL, obstacle_points_xy_m=scan), p)
    k_ahead = math.floor(math.pi / (2 * math.pi / p.n_sectors))  # sector starting at 0 rad
    assert bool(~h.masked[k_ahead]) is free
    assert bool(~h.masked[k_ahead - 1]) is free


def test_blocked_all_around_brakes():
    p = VFHParams()
    ang = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    ring = 0.35 * np.column_stack([np.cos(ang), np.sin(ang)])
    res = vfh_plan(LocalPlanProblem((0.0, 0.0, 0.0), (0.3, 0.0), GOAL, obstacle_points_xy_m=ring), p)
    assert res.status is PlanStatus.BLOCKED
    assert res.command[0] == pytest.approx(0.3 - p.a_max_mps2 * p.dt_s)


def test_hysteresis_keeps_the_previous_binary_value():
    p = VFHParams()
    # one cell at a distance where its magnitude lies between tau_low and tau_high
    b = p.magnitude_b
    a = 1.0 + b * p.window_radius_m**2
    d = math.sqrt((a - 0.5 * (p.tau_low + p.tau_high)) / b)
    prob = LocalPlanProblem((0.0, 0.0, 0.0), (0.0, 0.0), GOAL, obstacle_points_xy_m=[[d + 0.025, 0.025]])
    h0 = polar_histograms(prob, p)
    k = int(np.argmax(h0.primary))
    assert p.tau_low < h0.primary[k] < p.tau_high
    assert not h0.binary[k]
    from agents.ground_robot.control.vfh import VFHState

    was_blocked = VFHState(binary=np.ones(p.n_sectors, dtype=bool))
    assert polar_histograms(prob, p, was_blocked).binary[k]
