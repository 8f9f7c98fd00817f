"""Differential-drive base and the sampled odometry motion model, against analytic references."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.robot.base import (
    DiffDriveBase,
    DiffDriveLimits,
    Pose2D,
    integrate_unicycle,
    odometry_deltas,
    sample_motion_model_odometry,
    wrap_angle,
)


def _euler_reference(pose, commands, limits, dt_fine):
    """Plain forward-Euler reference: velocity slews at the accel limit, pose integrates x' = v cos th."""
    x, y, th = pose
    v = w = 0.0
    for v_t, w_t, duration in commands:
        v_t = min(max(v_t, -limits.v_max_mps), limits.v_max_mps)
        w_t = min(max(w_t, -limits.w_max_radps), limits.w_max_radps)
        for _ in range(round(duration / dt_fine)):
            dv = min(max(v_t - v, -limits.a_max_mps2 * dt_fine), limits.a_max_mps2 * dt_fine)
            dw = min(max(w_t - w, -limits.alpha_max_radps2 * dt_fine), limits.alpha_max_radps2 * dt_fine)
            v_mid, w_mid = v + 0.5 * dv, w + 0.5 * dw
            x += v_mid * math.cos(th + 0.5 * w_mid * dt_fine) * dt_fine
            y += v_mid * math.sin(th + 0.5 * w_mid * dt_fine) * dt_fine
            th += w_mid * dt_fine
            v += dv
            w += dw
    return x, y, th


def test_constant_velocity_follows_the_analytic_circle():
    limits = DiffDriveLimits(a_max_mps2=math.inf, alpha_max_radps2=math.inf)
    base = DiffDriveBase(Pose2D(1.0, -2.0, 0.3), limits)
    v, w = 0.3, 0.4
    base.command(v, w)
    for _ in range(37):
        base.step(0.27)
    t = 37 * 0.27
    r = v / w
    # circle centre to the left of the initial heading
    cx, cy = 1.0 - r * math.sin(0.3), -2.0 + r * math.cos(0.3)
    th = 0.3 + w * t
    assert base.pose.x_m == pytest.approx(cx + r * math.sin(th), abs=1e-9)
    assert base.pose.y_m == pytest.approx(cy - r * math.cos(th), abs=1e-9)
    assert base.pose.theta_rad == pytest.approx(wrap_angle(th), abs=1e-9)


def test_exact_integration_matches_fine_euler_with_acceleration_limits():
    limits = DiffDriveLimits()
    commands = [(0.4, 0.5, 1.3), (0.1, -0.5, 0.9), (-0.3, 0.2, 1.7), (0.4, 0.0, 0.6), (0.0, 0.0, 1.5)]
    base = DiffDriveBase(Pose2D(0.5, 0.5, -1.0), limits)
    dt = 0.1
    for v_t, w_t, duration in commands:
        base.command(v_t, w_t)
        for _ in range(round(duration / dt)):
            base.step(dt)
    ref = _euler_reference((0.5, 0.5, -1.0), commands, limits, 1e-4)
    assert base.pose.x_m == pytest.approx(ref[0], abs=2e-5)
    assert base.pose.y_m == pytest.approx(ref[1], abs=2e-5)
    assert wrap_angle(base.pose.theta_rad - ref[2]) == pytest.approx(0.0, abs=2e-5)
    # and one big step equals many small ones (the integration is exact for the velocity profile)
    one = integrate_unicycle(Pose2D(0, 0, 0), 0.0, 0.0, 0.4, 0.5, limits, 1.0)[0]
    many = DiffDriveBase(Pose2D(0, 0, 0), limits)
    many.command(0.4, 0.5)
    for _ in range(1000):
        many.step(0.001)
    assert one.x_m == pytest.approx(many.pose.x_m, abs=1e-10)
    assert one.y_m == pytest.approx(many.pose.y_m, abs=1e-10)


def test_acceleration_and_velocity_limits_are_respected():
    limits = DiffDriveLimits(v_max_mps=0.4, w_max_radps=0.5, a_max_mps2=0.5, alpha_max_radps2=1.5)
    base = DiffDriveBase(Pose2D(0, 0, 0), limits)
    rng = np.random.default_rng(3)
    dt = 0.05
    v_prev, w_prev = base.velocity
    for k in range(400):
        if k % 10 == 0:
            base.command(*rng.uniform(-2.0, 2.0, size=2))
        base.step(dt)
        v, w = base.velocity
        assert abs(v - v_prev) <= limits.a_max_mps2 * dt + 1e-12
        assert abs(w - w_prev) <= limits.alpha_max_radps2 * dt + 1e-12
        assert abs(v) <= limits.v_max_mps + 1e-12 and abs(w) <= limits.w_max_radps + 1e-12
        v_prev, w_prev = v, w
    base.command(5.0, -5.0)
    assert base.target_velocity == (0.4, -0.5)
    # from rest, 0.4 m/s is reached after exactly 0.8 s at 0.5 m/s^2
    b2 = DiffDriveBase(Pose2D(0, 0, 0), limits)
    b2.command(0.4, 0.0)
    b2.step(0.79)
    assert b2.velocity[0] == pytest.approx(0.395)
    b2.step(0.02)
    assert b2.velocity[0] == 0.4
    with pytest.raises(ValueError):
        b2.command(float("nan"), 0.0)


def test_noiseless_odometry_equals_truth_and_noise_only_changes_odometry():
    clean = DiffDriveBase(Pose2D(2, 3, 1), odom_noise=(0, 0, 0, 0))
    noisy = DiffDriveBase(Pose2D(2, 3, 1), odom_noise=(0.05, 0.01, 0.05, 0.01), rng=np.random.default_rng(1))
    for b in (clean, noisy):
        b.command(0.35, 0.3)
        for _ in range(200):
            b.step(0.1)
    assert clean.odom_pose.as_array() == pytest.approx(clean.pose.as_array(), abs=1e-9)
    assert noisy.pose == clean.pose
    drift = math.hypot(noisy.odom_pose.x_m - noisy.pose.x_m, noisy.odom_pose.y_m - noisy.pose.y_m)
    assert drift > 1e-3
    noisy.set_pose(Pose2D(0, 0, 0))
    assert noisy.odom_pose == noisy.pose == Pose2D(0, 0, 0)
    # the default rng is deterministic
    a = DiffDriveBase(Pose2D(0, 0, 0), odom_noise=(0.1, 0.1, 0.1, 0.1))
    b = DiffDriveBase(Pose2D(0, 0, 0), odom_noise=(0.1, 0.1, 0.1, 0.1))
    for x in (a, b):
        x.command(0.4, 0.1)
        x.step(1.0)
    assert a.odom_pose == b.odom_pose


def test_odometry_deltas_round_trip_including_backward_motion():
    rng = np.random.default_rng(5)
    p0 = rng.uniform(-3, 3, size=(500, 3))
    p1 = rng.uniform(-3, 3, size=(500, 3))
    r1, t, r2 = odometry_deltas(p0, p1)
    h = p0[:, 2] + r1
    assert np.allclose(p0[:, 0] + t * np.cos(h), p1[:, 0])
    assert np.allclose(p0[:, 1] + t * np.sin(h), p1[:, 1])
    assert np.allclose(np.cos(h + r2), np.cos(p1[:, 2])) and np.allclose(np.sin(h + r2), np.sin(p1[:, 2]))
    assert np.all(np.abs(r1) <= np.pi / 2 + 1e-12)


def test_sampled_odometry_model_moments_match_analytic_values_for_straight_motion():
    """Straight motion d along x: rot1 = rot2 = 0, trans = d (Thrun et al. Table 5.6).

    Then r1 ~ N(0, s1^2), t ~ N(d, s3^2), r2 ~ N(0, s1^2) independent with s1^2 = a2 d^2, s3^2 = a3 d^2, and
    E[x] = d e^{-s1^2/2}, E[y] = 0, Var th = 2 s1^2,
    Var x = (d^2 + s3^2)(1 + e^{-2 s1^2})/2 - d^2 e^{-s1^2}, Var y = (d^2 + s3^2)(1 - e^{-2 s1^2})/2,
    Cov(y, th) = d s1^2 e^{-s1^2/2} (Stein's lemma), Cov(x, y) = Cov(x, th) = 0.
    """
    d = 0.8
    a1, a2, a3, a4 = 0.3, 0.05, 0.02, 0.7  # a1 and a4 multiply rot1/rot2, which are 0 here
    n = 400_000
    rng = np.random.default_rng(42)
    theta0 = 0.7  # particles start rotated: the motion is along their own heading
    c, s = math.cos(theta0), math.sin(theta0)
    out = sample_motion_model_odometry(np.tile([1.0, 2.0, theta0], (n, 1)), np.array([5.0, 5.0, 0.0]),
                                       np.array([5.0 + d, 5.0, 0.0]), (a1, a2, a3, a4), rng)
    # back into the particles' frame
    dx, dy = out[:, 0] - 1.0, out[:, 1] - 2.0
    x = c * dx + s * dy
    y = -s * dx + c * dy
    th = np.unwrap(out[:, 2]) - theta0
    s1 = a2 * d * d
    s3 = a3 * d * d
    mean_x = d * math.exp(-s1 / 2)
    var_x = (d * d + s3) * (1 + math.exp(-2 * s1)) / 2 - d * d * math.exp(-s1)
    var_y = (d * d + s3) * (1 - math.exp(-2 * s1)) / 2
    cov = np.cov(np.vstack([x, y, th]))
    se = 5.0 / math.sqrt(n)  # five standard errors of a unit-variance mean
    assert x.mean() == pytest.approx(mean_x, abs=se * math.sqrt(var_x))
    assert y.mean() == pytest.approx(0.0, abs=se * math.sqrt(var_y))
    assert th.mean() == pytest.approx(0.0, abs=se * math.sqrt(2 * s1))
    assert cov[0, 0] == pytest.approx(var_x, rel=0.02)
    assert cov[1, 1] == pytest.approx(var_y, rel=0.02)
    assert cov[2, 2] == pytest.approx(2 * s1, rel=0.02)
    assert cov[1, 2] == pytest.approx(d * s1 * math.exp(-s1 / 2), rel=0.02)
    assert abs(cov[0, 1]) < 0.02 * math.sqrt(var_x * var_y)
    assert abs(cov[0, 2]) < 0.02 * math.sqrt(var_x * 2 * s1)


def test_sampled_odometry_model_pure_rotation_uses_rot_noise():
    """Turn in place by phi: rot1 = trans = 0, rot2 = phi -> theta ~ N(phi, a1 phi^2), t ~ N(0, a4 phi^2)."""
    phi = 1.2
    a1, a4 = 0.04, 0.01
    rng = np.random.default_rng(7)
    out = sample_motion_model_odometry(np.zeros((200_000, 3)), np.zeros(3), np.array([0.0, 0.0, phi]),
                                       (a1, 0.3, 0.2, a4), rng)
    assert out[:, 2].mean() == pytest.approx(phi, abs=2e-3)
    assert out[:, 2].var() == pytest.approx(a1 * phi**2, rel=0.02)
    # translation along the initial heading (rot1 noise is 0 here): x = t
    assert out[:, 0].var() == pytest.approx(a4 * phi**2, rel=0.02)
    assert np.allclose(out[:, 1], 0.0)
