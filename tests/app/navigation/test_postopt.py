"""Post-optimisation (Alg. 2): never raises the cost, never enters a forbidden cell."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from app.navigation.contract import PlanningProblem, polyline_pieces, success_result
from app.navigation.exceptions import NoPathFound
from app.navigation.grid import grid_search, path_cost, polyline_cost, segment_cost
from app.navigation.postopt import post_optimise, simplify_collinear


def random_rc(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    f = ndimage.gaussian_filter(rng.random(shape), 3.0)
    f = (f - f.min()) / (f.max() - f.min())
    rc = 0.05 + 0.9 * f
    rc[ndimage.binary_dilation(rng.random(shape) < 0.01, iterations=2)] = 1.0
    return rc


def test_segment_cost_is_the_exact_line_integral() -> None:
    """The compiled traversal equals the contract's vectorised piecewise integral, and (4.7) on grid moves."""
    rng = np.random.default_rng(0)
    rc = rng.uniform(0.05, 0.95, (20, 20))
    for _ in range(200):
        p0, p1 = rng.uniform(0, 19, 2), rng.uniform(0, 19, 2)
        cells, lengths = polyline_pieces(np.array([p0, p1]))
        exact = float((rc[cells[:, 0], cells[:, 1]] * lengths).sum())
        assert segment_cost(rc, p0, p1) == pytest.approx(exact)
    for dr, dc in [(0, 1), (1, 0), (1, 1), (-1, 1)]:
        a, b = np.array([5, 5]), np.array([5 + dr, 5 + dc])
        assert segment_cost(rc, a, b) == pytest.approx(path_cost(rc, np.array([a, b])), rel=1e-12)


def test_segment_through_blocked_corner_is_not_flyable() -> None:
    rc = np.full((2, 2), 0.5)
    rc[0, 1] = 1.0
    assert segment_cost(rc, np.array([0.0, 0.0]), np.array([1.0, 1.0])) == np.inf
    assert segment_cost(rc, np.array([0.0, 0.0]), np.array([1.0, 0.0])) == pytest.approx(0.5)


def test_never_raises_cost_nor_enters_forbidden_cells() -> None:
    rng = np.random.default_rng(42)
    n_short = 0
    n_cases = 0
    for _ in range(40):
        rc = random_rc(rng, (60, 60))
        free = np.argwhere(rc < 1.0)
        s, g = free[rng.choice(len(free), 2, replace=False)]
        try:
            out = grid_search(rc, tuple(s), tuple(g), k=0.75)
        except NoPathFound:
            continue
        n_cases += 1
        before = path_cost(rc, out.cells)
        po = post_optimise(rc, out.cells)
        after = polyline_cost(rc, po)
        assert np.isfinite(after)  # every piece flyable: no forbidden cell, no cut corner
        assert after <= before * (1 + 1e-9)
        assert po[0].tolist() == out.cells[0].tolist() and po[-1].tolist() == out.cells[-1].tolist()
        cells, _ = polyline_pieces(po)
        assert np.all(rc[cells[:, 0], cells[:, 1]] < 1.0)
        n_short += after < before * (1 - 1e-6)
        # the result metrics agree: thesis cost in metres = cell-unit cost * cell size
        p = PlanningProblem(np.zeros_like(rc), 2.0, tuple(s), tuple(g))
        res = success_result(p, po, planner="t", params={}, solve_time_s=0, nodes=0, rc=rc)
        assert res.cost == pytest.approx(after * 2.0, rel=1e-9)
    assert n_cases >= 30 and n_short >= n_cases // 2  # it does shorten most 8-connected paths


def test_simplify_collinear_keeps_cost() -> None:
    rc = np.random.default_rng(1).uniform(0.1, 0.9, (10, 10))
    cells = np.array([[0, 0], [0, 1], [0, 2], [1, 3], [2, 4], [3, 4], [4, 4]])
    s = simplify_collinear(cells)
    assert polyline_cost(rc, s) == pytest.approx(path_cost(rc, cells), rel=1e-12)
    assert len(s) == 4
