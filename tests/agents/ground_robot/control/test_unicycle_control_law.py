"""Polar kinematics (8.2)-(8.5), closed loop (8.10) and the control law (8.8)-(8.9)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.ground_robot.control.unicycle import (
    closed_loop_polar_rates,
    control_law,
    limit_acceleration,
    polar_kinematics,
    polar_to_pose,
    pose_to_polar,
    saturate_velocity,
    unicycle_step,
    wrap_angle,
)

GAMMA, K, H = 0.2, 0.7, 0.5  # Table 9.1


def _poses(rng, n, half_width_m):
    xy = rng.uniform(-half_width_m, half_width_m, (n, 2))
    return np.column_stack([xy, rng.uniform(-np.pi, np.pi, n)])


def test_polar_round_trip_and_geometry():
    rng = np.random.default_rng(3)
    robot = _poses(rng, 200, 5.0)
    target = _poses(rng, 200, 5.0)
    p = pose_to_polar(robot, target)
    back = polar_to_pose(robot, p)
    np.testing.assert_allclose(back[:, :2], target[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap_angle(back[:, 2] - target[:, 2]), 0.0, atol=1e-12)
    # the target in the robot frame is at (rho cos alpha, rho sin alpha): an independent rotation
    c, s = np.cos(robot[:, 2]), np.sin(robot[:, 2])
    d = target[:, :2] - robot[:, :2]
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    np.testing.assert_allclose(local, np.column_stack([p[:, 0] * np.cos(p[:, 1]), p[:, 0] * np.sin(p[:, 1])]),
                               atol=1e-12)
    # robot heading error w.r.t. the goal heading is -(alpha + beta) (8.4)
    np.testing.assert_allclose(wrap_angle(robot[:, 2] - target[:, 2] + p[:, 1] + p[:, 2]), 0.0, atol=1e-12)


def test_polar_kinematics_match_finite_differences_of_the_unicycle():
    rng = np.random.default_rng(4)
    robot = _poses(rng, 100, 3.0)
    goal = np.array([0.5, -0.2, 0.3])
    v = rng.uniform(-0.4, 0.4, 100)
    w = rng.uniform(-0.5, 0.5, 100)
    eps = 1e-6
    p0 = pose_to_polar(robot, goal)
    p1 = pose_to_polar(unicycle_step(robot, v, w, eps), goal)
    fd = (p1 - p0) / eps
    fd[:, 1:] = wrap_angle(p1[:, 1:] - p0[:, 1:]) / eps
    np.testing.assert_allclose(polar_kinematics(p0, v, w), fd, atol=2e-5)


def test_closed_loop_rates_are_the_kinematics_under_the_law():
    rng = np.random.default_rng(5)
    p = np.column_stack([rng.uniform(0.1, 3, 100), rng.uniform(-3, 3, 100), rng.uniform(-3, 3, 100)])
    v, w = control_law(p, GAMMA, K, H)
    np.testing.assert_allclose(closed_loop_polar_rates(p, GAMMA, K, H), polar_kinematics(p, v, w), atol=1e-12)
    # Lyapunov (8.6)-(8.7): dV/dt = -lambda gamma rho^2 cos^2 alpha - k alpha^2 <= 0 (here lambda = 1)
    rates = polar_kinematics(p, v, w)
    vdot = p[:, 0] * rates[:, 0] + p[:, 1] * rates[:, 1] + H * p[:, 2] * rates[:, 2]
    expected = -GAMMA * p[:, 0] ** 2 * np.cos(p[:, 1]) ** 2 - K * p[:, 1] ** 2
    np.testing.assert_allclose(vdot, expected, atol=1e-12)


def test_saturation_keeps_curvature_and_limits():
    rng = np.random.default_rng(6)
    v = rng.uniform(-2, 2, 1000)
    w = rng.uniform(-2, 2, 1000)
    vs, ws = saturate_velocity(v, w, 0.4, 0.5)
    assert np.all(np.abs(vs) <= 0.4 + 1e-12) and np.all(np.abs(ws) <= 0.5 + 1e-12)
    np.testing.assert_allclose(vs * w, ws * v, atol=1e-12)  # same ratio w / v
    scale = vs / v
    assert np.all(scale > 0) and np.all(scale <= 1 + 1e-12)
    vs0, _ = saturate_velocity(v, w, 0.4, 0.5, v_min_mps=0.0)
    assert np.all(vs0 >= 0.0)
    vl, wl = limit_acceleration(v, w, 0.1, -0.1, 0.5, 1.0, 0.1)
    assert np.all(np.abs(vl - 0.1) <= 0.05 + 1e-12) and np.all(np.abs(wl + 0.1) <= 0.1 + 1e-12)


def _simulate_law(starts, goal, t_s, dt_s, v_max=0.4, w_max=0.5):
    pose = starts.copy()
    rho, vs, ws, lyap = [], [], [], []
    for _ in range(int(t_s / dt_s)):
        p = pose_to_polar(pose, goal)
        v, w = control_law(p, GAMMA, K, H)
        v, w = saturate_velocity(v, w, v_max, w_max)
        rho.append(p[:, 0])
        lyap.append(0.5 * p[:, 0] ** 2 + 0.5 * (p[:, 1] ** 2 + H * p[:, 2] ** 2))
        vs.append(v)
        ws.append(w)
        pose = unicycle_step(pose, v, w, dt_s)
    return pose, np.array(rho), np.array(vs), np.array(ws), np.array(lyap)


@pytest.mark.parametrize("goal", [(0.0, 0.0, 0.0), (1.0, -2.0, 2.0)])
def test_law_drives_the_unicycle_to_the_goal_pose_from_many_starts(goal):
    goal = np.array(goal)
    rng = np.random.default_rng(7)
    n = 120
    r = rng.uniform(0.5, 3.0, n)
    phi = rng.uniform(-np.pi, np.pi, n)
    # starts in front of the goal (the law's attraction basin with alpha, beta in (-pi, pi))
    heading = rng.uniform(-np.pi, np.pi, n)
    starts = np.column_stack([goal[0] + r * np.cos(phi), goal[1] + r * np.sin(phi), heading])
    # the slow mode of (8.10) linearised at the goal is about -0.03 /s with Table 9.1: run long
    final, rho, _, ws, lyap = _simulate_law(starts, goal, t_s=160.0, dt_s=0.05)
    err_xy = np.hypot(final[:, 0] - goal[0], final[:, 1] - goal[1])
    err_th = np.abs(wrap_angle(final[:, 2] - goal[2]))
    assert np.all(err_xy < 0.05), np.sort(err_xy)[-5:]
    assert np.all(err_th < 0.1), np.sort(err_th)[-5:]
    # no oscillation: rho never grows (rho_dot = -s gamma rho cos^2 alpha <= 0) beyond integration error
    assert np.all(np.diff(rho, axis=0) <= 1e-6)
    # the Lyapunov function (8.6) never grows either, while the polar coordinates are defined (once
    # rho is down to integration-step size, alpha jumps: the discrete loop steps over the goal)
    away = rho[1:] > 0.02
    assert np.all(np.diff(lyap, axis=0)[away] <= 1e-5)
    # bounded sign changes of w (ignoring the tiny tail near the goal)
    big = np.abs(ws) > 1e-3
    flips = ((np.sign(ws[1:]) != np.sign(ws[:-1])) & big[1:] & big[:-1]).sum(axis=0)
    assert flips.max() <= 3


def test_law_at_the_goal_stops():
    v, w = control_law(pose_to_polar([1.0, 1.0, 0.5], [1.0, 1.0, 0.5]), GAMMA, K, H)
    assert float(v) == 0.0 and float(w) == 0.0
