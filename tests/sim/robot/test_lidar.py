"""Lidar ray casting against analytic ray-segment / ray-circle intersections and a ray-marching oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.robot.base import Pose2D
from sim.robot.lidar import (
    Lidar,
    LidarConfig,
    cast_rays_circles,
    cast_rays_grid,
    cast_rays_grid_reference,
)
from sim.robot.maps import grid_from_rectangles, load_map


def _ray_segment(o, d, a, b):
    """Smallest t >= 0 with o + t d on segment ab (inf if none): Cramer's rule, independent of any grid."""
    e = b - a
    den = d[0] * (-e[1]) - d[1] * (-e[0])
    if abs(den) < 1e-15:
        return math.inf
    rhs = a - o
    t = (rhs[0] * (-e[1]) - rhs[1] * (-e[0])) / den
    s = (d[0] * rhs[1] - d[1] * rhs[0]) / den
    return t if t >= 0 and 0 <= s <= 1 else math.inf


@pytest.mark.parametrize("yaw", [0.0, 0.37])
def test_box_room_matches_analytic_ray_segment_intersection(yaw):
    res = 0.05
    # 10 x 8 m grid; interior free box [1, 9] x [1, 7] (grid-aligned), everything outside it occupied
    walls = [(0, 0, 1.0, 8), (9.0, 0, 10, 8), (0, 0, 10, 1.0), (0, 7.0, 10, 8)]
    g0 = grid_from_rectangles(10.0, 8.0, res, walls)
    origin = Pose2D(-3.0, 2.0, yaw)
    g = type(g0)(g0.occupied, g0.free, res, origin)
    corners_g = np.array([[1, 1], [9, 1], [9, 7], [1, 7]], float)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    corners = corners_g @ rot.T + np.array([origin.x_m, origin.y_m])
    rng = np.random.default_rng(11)
    lidar = Lidar(LidarConfig(n_beams=541))
    for _ in range(10):
        pg = rng.uniform([1.3, 1.3], [8.7, 6.7])
        p = rot @ pg + np.array([origin.x_m, origin.y_m])
        pose = Pose2D(p[0], p[1], rng.uniform(-math.pi, math.pi))
        scan = lidar.scan(g, pose, rng)
        for a_rel, r in zip(scan.angles_rad, scan.ranges_m, strict=True):
            d = np.array([math.cos(pose.theta_rad + a_rel), math.sin(pose.theta_rad + a_rel)])
            ref = min(_ray_segment(p, d, corners[k], corners[(k + 1) % 4]) for k in range(4))
            assert abs(r - ref) <= res * math.sqrt(2) + 1e-9


def test_grid_traversal_agrees_with_ray_marching_on_a_real_map(datasets):
    g = load_map(datasets / "maps" / "g4s_office" / "g4s_y2.yaml")
    rows, cols = np.nonzero(g.free)
    rng = np.random.default_rng(0)
    n_close = n_total = 0
    for _ in range(15):
        i = rng.integers(rows.size)
        x, y = (float(v) for v in g.cell_to_world(rows[i], cols[i]))
        x += rng.uniform(-0.02, 0.02)
        y += rng.uniform(-0.02, 0.02)
        bearings = rng.uniform(-math.pi, math.pi, 150)
        fast = cast_rays_grid(g, x, y, bearings, 30.0)
        slow = cast_rays_grid_reference(g, x, y, bearings, 30.0)  # step 1 mm
        # exact traversal can only be earlier (marching misses corners clipped by < 1 step), never later
        both = np.isfinite(fast) & np.isfinite(slow)
        assert np.all(fast[both] <= slow[both] + 1e-9)
        assert np.array_equal(np.isfinite(fast), np.isfinite(slow) | np.isfinite(fast))
        n_close += int(np.sum(np.abs(fast[both] - slow[both]) <= 0.001 + 1e-9))
        n_total += int(both.sum())
    assert n_close >= 0.97 * n_total


def test_people_circles_hit_at_the_analytic_range():
    lidar = Lidar(LidarConfig(n_beams=721, fov_rad=2 * math.pi * 720 / 721))
    pose = Pose2D(1.0, 2.0, 0.4)
    people = np.array([[4.0, 2.0], [1.0, -1.5], [-2.0, 5.0]])
    radius = 0.25
    scan = lidar.scan(None, pose, np.random.default_rng(0), people_xy_m=people, people_radius_m=radius)
    hits = 0
    for a_rel, r in zip(scan.angles_rad, scan.ranges_m, strict=True):
        ang = pose.theta_rad + a_rel
        best = math.inf
        for q in people:
            dist = math.hypot(q[0] - pose.x_m, q[1] - pose.y_m)
            phi = math.atan2(q[1] - pose.y_m, q[0] - pose.x_m) - ang
            if math.cos(phi) > 0 and dist * abs(math.sin(phi)) <= radius:
                best = min(best, dist * math.cos(phi) - math.sqrt(radius**2 - (dist * math.sin(phi)) ** 2))
        assert r == pytest.approx(best, abs=1e-9) if math.isfinite(best) else r == math.inf
        hits += math.isfinite(best)
    assert hits >= 3 * 5  # each person subtends several beams
    # the beam pointing at the first person's centre returns distance minus radius
    bearing = math.atan2(0.0, 3.0) - pose.theta_rad
    k = int(np.argmin(np.abs(scan.angles_rad - bearing)))
    assert scan.ranges_m[k] == pytest.approx(3.0 - radius, abs=1e-3)


def test_circles_inside_and_behind():
    b = np.array([0.0, math.pi])
    assert cast_rays_circles(0, 0, b, np.array([[0.1, 0.0]]), 0.25).tolist() == [0.0, 0.0]
    assert cast_rays_circles(0, 0, b, np.array([[-2.0, 0.0]]), 0.25).tolist() == [math.inf, 1.75]


def test_people_occlude_walls_and_walls_occlude_people():
    g = grid_from_rectangles(10, 10, 0.05, [], wall_thickness_m=0.5)
    lidar = Lidar(LidarConfig(n_beams=1))
    rng = np.random.default_rng(0)
    pose = Pose2D(2.0, 5.0, 0.0)
    assert lidar.scan(g, pose, rng).ranges_m[0] == pytest.approx(7.5)
    assert lidar.scan(g, pose, rng, people_xy_m=np.array([[5.0, 5.0]])).ranges_m[0] == pytest.approx(2.75)
    assert lidar.scan(g, pose, rng, people_xy_m=np.array([[12.0, 5.0]])).ranges_m[0] == pytest.approx(7.5)


def test_rep117_invalid_readings_and_noise_statistics():
    g = grid_from_rectangles(10, 10, 0.05, [], wall_thickness_m=0.5)
    cfg = LidarConfig(n_beams=2, fov_rad=math.pi, range_min_m=0.5, range_max_m=5.0)
    s = Lidar(cfg).scan(g, Pose2D(9.2, 5.0, math.pi / 2), np.random.default_rng(0))
    # beam 0 looks along +x (-90 deg from a +y heading) at a wall 0.3 m away: too close;
    # beam 1 looks along -x at a wall 8.7 m away: beyond range
    assert s.ranges_m.tolist() == [-math.inf, math.inf]
    noisy = Lidar(LidarConfig(n_beams=2000, fov_rad=0.01, noise_std_m=0.03))
    r = noisy.scan(g, Pose2D(5, 5, 0), np.random.default_rng(4)).ranges_m
    assert r.mean() == pytest.approx(4.5, abs=4 * 0.03 / math.sqrt(2000))
    assert r.std() == pytest.approx(0.03, rel=0.08)
    pts = Lidar(LidarConfig(n_beams=3, fov_rad=math.pi)).scan(g, Pose2D(5, 5, 0), np.random.default_rng(0))
    assert pts.points_world() == pytest.approx(np.array([[5, 0.5], [9.5, 5], [5, 9.5]]))
