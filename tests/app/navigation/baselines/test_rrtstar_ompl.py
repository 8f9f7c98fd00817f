"""RRT* through OMPL 2.0.1 with the risk objective: valid paths, reported cost = our integral."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from app.navigation.baselines.rrtstar_ompl import ompl_rrtstar, ompl_rrtstar_subprocess
from app.navigation.contract import PlanningProblem
from app.navigation.registry import default_registry
from app.navigation.risk_integral import GridGeometry, path_risk_integral, segment_risk_integral_sampled


def load_ompl_env(path: Path) -> tuple[np.ndarray, tuple[int, int], tuple[int, int]]:
    """OMPL's tests/resources 0/1 grid (1 = obstacle), start/end cells."""
    lines = path.read_text().splitlines()
    start = tuple(int(v) for v in lines[1].split(":")[1].split())
    end = tuple(int(v) for v in lines[2].split(":")[1].split())
    grid = np.array([[int(v) for v in ln.split()] for ln in lines[4:] if ln.strip()])
    return grid, start, end  # type: ignore[return-value]


def test_finds_valid_paths_on_ompl_env1_and_cost_is_our_integral(datasets):
    occ, start, end = load_ompl_env(datasets / "ompl" / "env1.txt")
    risk = np.where(occ == 1, np.inf, 1.0)
    geo = GridGeometry(0.0, 0.0, 5.0)
    # rows of the file as y (frame of risk_integral); cell centres
    s = ((start[1] + 0.5) * 5.0, (start[0] + 0.5) * 5.0)
    g = ((end[1] + 0.5) * 5.0, (end[0] + 0.5) * 5.0)
    res = ompl_rrtstar(risk, geo, s, g, n_iterations=1500, max_range_m=10.0, seed=3)
    assert res.exact
    w = res.waypoints_xy_m
    assert np.allclose(w[0], s) and np.allclose(w[-1], g)
    assert res.cost_risk_m == pytest.approx(path_risk_integral(risk, geo, w), rel=1e-12)
    sampled = sum(segment_risk_integral_sampled(risk, geo, w[i], w[i + 1], 400) for i in range(len(w) - 1))
    assert math.isfinite(sampled)  # never crosses an obstacle cell
    # uniform field: the cost is the length, at least the straight line, at most ~1.3x it
    straight = float(np.hypot(*(np.subtract(g, s))))
    assert straight <= res.cost_risk_m <= 1.3 * straight


def test_registry_planner_on_a_risk_map_matches_contract_cost():
    R = np.full((40, 60), 3e-7)
    R[10:30, 20:24] = 9e-7  # a high-risk band worth a detour
    R[0:18, 40:42] = -1.0
    problem = PlanningProblem(R, 5.0, (35, 2), (5, 57), cruise_speed_mps=12.0)
    planner = default_registry().make("rrtstar_ompl", rng=np.random.default_rng(0), n_iterations=2000)
    res = planner.plan(problem, 60.0)
    assert res.ok, res.message
    assert res.risk_profile is not None and np.all(res.risk_profile.risk_per_h >= 0)
    assert res.extras["objective_value"] == pytest.approx(res.cost / (12.0 * 3600.0), rel=1e-9)


def test_subprocess_is_seeded_and_times_out():
    risk = np.ones((30, 30))
    risk[10:20, 0:25] = np.inf
    geo = GridGeometry(0.0, 0.0, 5.0)
    kw = {"n_iterations": 800, "seed": 17, "timeout_s": 120.0}
    a = ompl_rrtstar_subprocess(risk, geo, (5.0, 5.0), (145.0, 145.0), **kw)
    b = ompl_rrtstar_subprocess(risk, geo, (5.0, 5.0), (145.0, 145.0), **kw)
    assert a is not None and b is not None and a.exact
    assert np.array_equal(a.waypoints_xy_m, b.waypoints_xy_m)  # fresh process: the seed takes effect
    assert ompl_rrtstar_subprocess(risk, geo, (5.0, 5.0), (145.0, 145.0), n_iterations=10**9, seed=1,
                                   timeout_s=3.0) is None
