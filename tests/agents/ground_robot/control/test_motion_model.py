"""The particle motion model (8.23): sampled odometry model [195] against analytic moments."""

from __future__ import annotations

import numpy as np

from agents.ground_robot.control.unicycle import sample_odometry_motion


def test_one_straight_step_matches_exact_moments():
    # large rotation noise so that the exact (non-linear) moments differ from the linearised ones
    # (small enough that theta = rot1 + rot2 practically never wraps around +-pi)
    a1, a2, a3, a4 = 0.1, 0.2, 0.2, 0.1
    v, dt = 0.5, 2.0
    d = v * dt
    n = 400_000
    z = np.random.default_rng(11).standard_normal((n, 3))
    s = sample_odometry_motion(np.zeros(3), v, 0.0, dt, z, a1, a2, a3, a4)
    sr2, st2 = a2 * d * d, a3 * d * d  # variances of rot1/rot2 and trans for straight motion
    e1, e2 = np.exp(-sr2 / 2), np.exp(-2 * sr2)
    mean = np.array([d * e1, 0.0, 0.0])
    cov = np.zeros((3, 3))
    cov[0, 0] = (d * d + st2) * (1 + e2) / 2 - d * d * e1**2
    cov[1, 1] = (d * d + st2) * (1 - e2) / 2
    cov[2, 2] = 2 * sr2
    cov[1, 2] = cov[2, 1] = d * sr2 * e1
    se = np.sqrt(np.diag(cov) / n)
    np.testing.assert_allclose(s.mean(axis=0), mean, atol=5 * se.max())
    emp = np.cov(s.T)
    # sampling error of a covariance entry ~ sqrt((s_ii s_jj + s_ij^2) / n)
    tol = 6 * np.sqrt((np.outer(np.diag(cov), np.diag(cov)) + cov**2) / n)
    assert np.all(np.abs(emp - cov) <= tol), (emp, cov)
    # and the linearised model would be wrong here: it gives E[x] = d and Var(x) = st2
    assert abs(s[:, 0].mean() - d) > 20 * se[0]
    assert abs(emp[0, 0] - st2) > 4 * tol[0, 0]


def test_many_straight_steps_match_linearised_propagation():
    a1, a2, a3, a4 = 0.05, 1e-4, 4e-4, 0.005
    v, dt, steps, n = 0.4, 0.1, 20, 200_000
    d = v * dt
    rng = np.random.default_rng(12)
    x = np.zeros((n, 3))
    for _ in range(steps):
        x = sample_odometry_motion(x, v, 0.0, dt, rng.standard_normal((n, 3)), a1, a2, a3, a4)
    # EKF-style propagation (Thrun et al. Table 5.6 / 7.2, theta stays 0 on average)
    sig = np.zeros((3, 3))
    G = np.array([[1, 0, 0], [0, 1, d], [0, 0, 1.0]])
    V = np.array([[0, 1, 0], [d, 0, 0], [1, 0, 1.0]])
    Mn = np.diag([a2 * d * d, a3 * d * d, a2 * d * d])
    for _ in range(steps):
        sig = G @ sig @ G.T + V @ Mn @ V.T
    se = np.sqrt(sig.diagonal().max() / n)
    np.testing.assert_allclose(x.mean(axis=0), [steps * d, 0.0, 0.0], atol=5 * se)
    emp = np.cov(x.T)
    np.testing.assert_allclose(np.diag(emp), np.diag(sig), rtol=0.03)
    np.testing.assert_allclose(emp[1, 2], sig[1, 2], rtol=0.03)
    assert abs(emp[0, 1]) < 0.05 * np.sqrt(sig[0, 0] * sig[1, 1])


def test_rotation_adds_more_uncertainty_than_translation():
    # Fig. 8.3: the same distance with a turn gives a wider particle cloud
    z = np.random.default_rng(13).standard_normal((50_000, 3))
    straight = sample_odometry_motion(np.zeros(3), 0.4, 0.0, 1.0, z, 0.05, 0.01, 0.01, 0.005)
    turning = sample_odometry_motion(np.zeros(3), 0.4, 0.5, 1.0, z, 0.05, 0.01, 0.01, 0.005)
    assert np.var(turning[:, 2]) > np.var(straight[:, 2])
