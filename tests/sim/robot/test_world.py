"""Localisation model statistics and the RobotWorld loop (collisions, people, observations)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.robot.base import DiffDriveBase, Pose2D, wrap_angle
from sim.robot.lidar import Lidar, LidarConfig
from sim.robot.localisation import LocalisationParams, OdometryCorrectedLocalisation, compose, relative
from sim.robot.maps import grid_from_rectangles, load_map
from sim.robot.people import PedestrianReplay, RigidTransform2D, load_pedestrians
from sim.robot.social_force import SocialForceCrowd
from sim.robot.world import RobotWorld, disc_hits_cells


def test_compose_and_relative_are_inverse():
    rng = np.random.default_rng(0)
    for _ in range(50):
        a = Pose2D(*rng.uniform(-5, 5, 2), rng.uniform(-3, 3))
        b = Pose2D(*rng.uniform(-5, 5, 2), rng.uniform(-3, 3))
        c = compose(a, relative(a, b))
        assert (c.x_m, c.y_m) == pytest.approx((b.x_m, b.y_m))
        assert wrap_angle(c.theta_rad - b.theta_rad) == pytest.approx(0.0, abs=1e-12)


def test_correction_error_variance_matches_the_stationary_value():
    """Perfect odometry: post-fix error e' = (1-g) e + g n has stationary variance g s^2 / (2 - g)."""
    g, sxy, sth = 0.4, 0.1, 0.05
    params = LocalisationParams(period_s=1.0, sigma_xy_m=sxy, sigma_theta_rad=sth, gain=g)
    truth = Pose2D(3.0, -2.0, 0.5)
    loc = OdometryCorrectedLocalisation(truth, truth, params, np.random.default_rng(9))
    errs = []
    for k in range(1, 20001):
        est = loc.update(float(k), truth, truth)
        if k > 50:
            dth = wrap_angle(est.theta_rad - truth.theta_rad)
            errs.append([est.x_m - truth.x_m, est.y_m - truth.y_m, dth])
    e = np.array(errs)
    # AR(1) samples are correlated (rho = 1 - g); 10 % covers the sampling error at n = 2e4
    assert e[:, 0].var() == pytest.approx(g * sxy**2 / (2 - g), rel=0.1)
    assert e[:, 1].var() == pytest.approx(g * sxy**2 / (2 - g), rel=0.1)
    assert e[:, 2].var() == pytest.approx(g * sth**2 / (2 - g), rel=0.1)
    assert abs(e[:, 0].mean()) < 0.01


def test_localisation_follows_odometry_between_fixes_and_bounds_drift():
    noise = (0.02, 0.02, 0.05, 0.02)
    runs = {}
    for period in (math.inf, 0.5):
        base = DiffDriveBase(Pose2D(0, 0, 0), odom_noise=noise, rng=np.random.default_rng(5))
        loc = OdometryCorrectedLocalisation(base.pose, base.odom_pose,
                                            LocalisationParams(period_s=period, gain=0.5),
                                            np.random.default_rng(6))
        worst = 0.0
        for k in range(1, 601):
            base.command(0.4, 0.3 * math.sin(k / 50))
            base.step(0.1)
            est = loc.update(0.1 * k, base.odom_pose, base.pose)
            worst = max(worst, math.hypot(est.x_m - base.pose.x_m, est.y_m - base.pose.y_m))
            if period == math.inf:  # pure odometry: the estimate IS the odometry pose (same start)
                assert (est.x_m, est.y_m) == pytest.approx((base.odom_pose.x_m, base.odom_pose.y_m), abs=1e-9)
        runs[period] = worst
    assert runs[math.inf] > 0.3  # 24 m of noisy odometry drifts
    assert runs[0.5] < 0.25


def test_disc_wall_collision_is_exact_against_an_analytic_wall():
    g = grid_from_rectangles(4.0, 4.0, 0.05, [(2.0, 0.0, 4.0, 4.0)])  # occupied for cell centres x >= 2
    # the first occupied column starts at x = 2.0 exactly
    for x in np.linspace(1.5, 1.8, 31):
        assert disc_hits_cells(g, float(x), 2.0, 0.3) == (2.0 - x < 0.3 - 1e-12)
    assert not disc_hits_cells(g, 1.0, 2.0, 0.3)


def test_world_reports_wall_and_person_collisions():
    g = grid_from_rectangles(6.0, 4.0, 0.05, [], wall_thickness_m=0.2)
    base = DiffDriveBase(Pose2D(1.0, 2.0, 0.0))
    w = RobotWorld(g, base, Lidar(LidarConfig(n_beams=181)), np.random.default_rng(0), robot_radius_m=0.3)
    first_hit = None
    for _ in range(200):
        obs = w.step(0.4, 0.0)
        if obs.collided_wall:
            first_hit = obs.true_pose.x_m
            break
    assert first_hit is not None
    # the east wall starts at x = 5.8: the disc (0.3 m) touches it once x > 5.5 (one 0.04 m step of slack)
    assert 5.5 < first_hit <= 5.5 + 0.04 + 1e-9
    # the forward beam saw the wall at its true distance just before
    centre = int(np.argmin(np.abs(obs.scan.angles_rad)))
    assert obs.scan.ranges_m[centre] == pytest.approx(5.8 - first_hit, abs=1e-9)
    # a person standing in the way (a social-force agent whose goal is where it stands)
    w.set_robot_pose(Pose2D(1.0, 2.0, 0.0))
    w.people = SocialForceCrowd(np.array([[3.0, 2.0]]), np.array([[3.0, 2.0]]), sees_robot=False)
    hit = None
    for _ in range(100):
        obs = w.step(0.4, 0.0)
        if obs.collided_people_ids.size:
            hit = obs
            break
    assert hit is not None and hit.collided_people_ids.tolist() == [0]
    assert hit.min_person_distance_m < 0.0
    assert math.hypot(hit.true_pose.x_m - 3.0, hit.true_pose.y_m - 2.0) < 0.25 + 0.3


def test_world_with_replayed_people_on_a_real_map(datasets):
    grid = load_map(datasets / "maps" / "nav2_depot" / "depot.yaml")
    tracks = load_pedestrians(datasets / "pedestrians" / "ucy" / "crowds_zara01.txt")
    place = RigidTransform2D.placing((7.5, 6.0), (15.0, 7.5), 0.0)
    replay = PedestrianReplay(tracks, place, time_offset_s=60.0)
    base = DiffDriveBase(Pose2D(3.0, 7.5, 0.0), odom_noise=(0.01,) * 4, rng=np.random.default_rng(1))
    world = RobotWorld(grid, base, Lidar(), np.random.default_rng(2), people=replay)
    for _ in range(20):
        obs = world.step(0.3, 0.0)
    assert obs.time_s == pytest.approx(2.0)
    expected = replay.state_at(2.0)
    assert np.array_equal(obs.people.ids, expected.ids) and obs.people.ids.size > 0
    assert np.allclose(obs.people.xy_m, expected.xy_m)
    assert obs.scan.ranges_m.shape == (541,)
    assert obs.true_pose.x_m == pytest.approx(3.0 + 0.3 * 2.0 - 0.5 * 0.3 * 0.6, abs=1e-9)  # 0.6 s ramp


def _wander(world, steps):
    """Drive forward, turning in place when the front sector sees something within 1 m; return errors."""
    obs = world.observe()
    errs = []
    for _ in range(steps):
        front = obs.scan.ranges_m[240:300]
        close = np.min(np.where(np.isfinite(front), front, 30.0)) < 1.0
        obs = world.step(0.0 if close else 0.3, 0.5 if close else 0.05)
        e, t = obs.pose_estimate, obs.true_pose
        errs.append(math.hypot(e.x_m - t.x_m, e.y_m - t.y_m))
    return np.array(errs), obs


def test_scan_matching_localisation_keeps_the_error_bounded_on_a_real_map(datasets):
    from sim.robot.localisation import ScanMatchParams

    grid = load_map(datasets / "maps" / "g4s_office" / "g4s_y2.yaml")
    rows, cols = np.nonzero(grid.free & (grid.distance_to_occupied_m > 1.0))
    x, y = (float(v) for v in grid.cell_to_world(rows[rows.size // 2], cols[rows.size // 2]))
    noise = (0.05, 0.02, 0.05, 0.02)
    results = {}
    for name, params in (("odometry", LocalisationParams(period_s=1e9)), ("scan", ScanMatchParams())):
        base = DiffDriveBase(Pose2D(x, y, 0.0), odom_noise=noise, rng=np.random.default_rng(1))
        world = RobotWorld(grid, base, Lidar(LidarConfig(noise_std_m=0.01)), np.random.default_rng(2),
                           localisation=params)
        # start the estimate 0.12 m and 3 deg off: scan matching must pull it in
        world.localisation.reset(Pose2D(x + 0.1, y - 0.07, math.radians(3)), base.odom_pose, 0.0)
        errs, _ = _wander(world, 150)
        results[name] = errs
        assert world.collision_count == 0
    assert results["scan"][5:].max() < 0.1  # within two cells once converged
    assert np.median(results["scan"][5:]) < 0.04
    # dead reckoning keeps the initial 0.12 m offset and adds drift
    assert np.median(results["odometry"]) > 2.5 * np.median(results["scan"][5:])
