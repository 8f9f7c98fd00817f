"""Search space: inflation against a brute-force oracle, exact cell walk against dense sampling, and the
clearance guarantee against a KD-tree of the obstacle cell centres."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from app.navigation.crowd.occupancy import SearchSpace, inflate_reference, segment_valid_reference
from sim.robot.base import Pose2D
from sim.robot.maps import OccupancyGrid


def _random_grid(rng: np.random.Generator, shape=(40, 50), p=0.04, res=0.1, yaw=0.0) -> OccupancyGrid:
    occ = rng.random(shape) < p
    return OccupancyGrid(occ, ~occ, res, Pose2D(1.3, -0.7, yaw))


def test_inflation_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    g = _random_grid(rng)
    s = SearchSpace.from_map(g, 0.23)
    pts = np.array([[2.0, 1.0], [3.1, 2.2]])
    people = np.array([[4.0, 1.5]])
    s2 = s.with_obstacles(pts, people, 0.25)
    gx, gy = s.to_grid_cells(np.concatenate([s2.obstacles_xy_m]))
    ref = inflate_reference(g.occupied, 0.1, 0.23, np.stack([gx, gy], 1) * 0.1, s2.obstacles_radius_m)
    assert np.array_equal(s2.blocked.astype(bool), ref)
    assert np.array_equal(s.blocked.astype(bool), inflate_reference(g.occupied, 0.1, 0.23, np.zeros((0, 2)),
                                                                    np.zeros(0)))


def test_cell_walk_agrees_with_dense_sampling() -> None:
    rng = np.random.default_rng(4)
    g = _random_grid(rng, p=0.01, yaw=0.3)
    s = SearchSpace.from_map(g, 0.05)
    a = rng.uniform([1.0, 0.0], [5.5, 4.0], size=(400, 2))
    b = a + rng.normal(0.0, 1.0, size=(400, 2))
    exact = s.segments_valid(a, b)
    ga = np.stack(s.to_grid_cells(a), 1)
    gb = np.stack(s.to_grid_cells(b), 1)
    sampled = np.array([segment_valid_reference(s.blocked, tuple(p), tuple(q))
                        for p, q in zip(ga, gb, strict=True)])
    # sampling can only miss a clipped corner: never blocked where the exact walk says free
    assert not np.any(exact & ~sampled)
    assert np.mean(exact != sampled) < 0.02
    assert 0.1 < exact.mean() < 0.9  # both outcomes are exercised


def test_valid_points_keep_the_robot_radius() -> None:
    rng = np.random.default_rng(5)
    g = _random_grid(rng)
    r = 0.3
    people = np.array([[3.0, 1.0], [4.2, 2.1]])
    s = SearchSpace.from_map(g, r).with_obstacles(np.zeros((0, 2)), people, 0.25)
    xy = rng.uniform([1.3, -0.7], [6.3, 3.3], size=(20000, 2))
    ok = s.states_valid(xy)
    centres = np.argwhere(g.occupied)
    wc = np.stack(g.cell_to_world(centres[:, 0], centres[:, 1]), 1)
    d_static = cKDTree(wc).query(xy[ok])[0]
    assert d_static.min() > r
    d_people = np.min(np.hypot(*(xy[ok][:, None, :] - people[None]).transpose(2, 0, 1)), axis=1)
    assert d_people.min() > r + 0.25
    # and it is not vacuous: points just beyond the tolerance are accepted
    assert ok.mean() > 0.1
    assert math.isclose(float(s.clearance_at(np.array([[3.0, 1.6]]))[0]),
                        min(0.35, float(s.static_clearance_at(np.array([[3.0, 1.6]]))[0])), abs_tol=1e-9)
