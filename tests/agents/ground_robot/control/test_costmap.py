"""Costmap: exact distances (brute force), the inflation profile, grid/scan inputs."""

from __future__ import annotations

import numpy as np
import pytest

from agents.ground_robot.control.costmap import (
    INSCRIBED,
    LETHAL,
    build_costmap,
    inflation_cost,
    obstacle_distance_m,
    rolling_costmap,
)
from agents.ground_robot.control.params import CostmapParams


@pytest.mark.parametrize("density", [0.002, 0.05])
def test_distance_transform_matches_brute_force(density):
    rng = np.random.default_rng(21)
    mask = rng.random((57, 83)) < density
    mask[0, 0] = True
    d = obstacle_distance_m(mask, 0.05)
    oi, oj = np.nonzero(mask)
    ii, jj = np.mgrid[0:57, 0:83]
    ref = 0.05 * np.sqrt(((ii[..., None] - oi) ** 2 + (jj[..., None] - oj) ** 2).min(axis=-1))
    np.testing.assert_allclose(d, ref, atol=1e-12)
    # windowed row pass: exact up to the window, never below it beyond
    dw = obstacle_distance_m(mask, 0.05, max_distance_m=0.4)
    near = ref <= 0.4 + 1e-12
    np.testing.assert_allclose(dw[near], ref[near], atol=1e-12)
    assert np.all(dw[~near] >= 0.4)


def test_inflation_profile_is_ros_like_and_monotone():
    p = CostmapParams(robot_radius_m=0.2, inflation_radius_m=0.8, decay_per_m=6.0)
    d = np.linspace(0.0, 1.0, 201)
    c = inflation_cost(d, p)
    assert c[0] == LETHAL
    assert np.all(c[(d > 0) & (d <= 0.2)] == INSCRIBED)
    mid = (d > 0.2) & (d <= 0.8)
    np.testing.assert_allclose(c[mid], 252.0 * np.exp(-6.0 * (d[mid] - 0.2)))
    assert np.all(c[d > 0.8] == 0.0)
    assert np.all(np.diff(c) <= 0.0)


def test_scan_points_and_occupancy_grid_give_the_same_costmap():
    p = CostmapParams()
    occ = np.zeros((40, 60), dtype=int)
    occ[20, 10:50] = 100  # a wall along y = 1.025 m
    occ[5, 5] = -1  # unknown stays free by default
    from_grid = build_costmap((0.0, 0.0), occ.shape, p, occupancy=occ)
    xs = (np.arange(10, 50) + 0.5) * 0.05
    pts = np.column_stack([xs, np.full_like(xs, 20.5 * 0.05)])
    from_scan = build_costmap((0.0, 0.0), occ.shape, p, obstacle_points_xy_m=pts)
    np.testing.assert_array_equal(from_grid.cost, from_scan.cost)
    # a point 0.3 m below the wall centre line has the profile's value there
    row_c = 20.5 * 0.05
    val = from_grid.cost_at([[1.5 + 0.025, row_c - 0.3]])[0]
    assert val == pytest.approx(252.0 * np.exp(-6.0 * (0.3 - 0.2)), rel=1e-9)
    assert from_grid.cost_at([[-1.0, 0.0]])[0] == 0.0  # outside: no information
    strict = CostmapParams(unknown_is_obstacle=True)
    unknown_blocks = build_costmap((0.0, 0.0), occ.shape, strict, occupancy=occ)
    assert unknown_blocks.cost[5, 5] == LETHAL and from_grid.cost[5, 5] < LETHAL


def test_rolling_costmap_is_centred_and_empty_without_points():
    cm = rolling_costmap([3.0, -1.0], 4.0, CostmapParams(), obstacle_points_xy_m=np.empty((0, 2)))
    assert cm.shape == (80, 80)
    assert cm.origin_xy_m == pytest.approx((1.0, -3.0))
    assert cm.cost.max() == 0.0
