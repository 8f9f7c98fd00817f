"""riskA* search against independent shortest-path solvers (scipy Dijkstra, the pure-Python oracle)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from scipy.sparse.csgraph import dijkstra

from app.navigation.exceptions import NoPathFound, PlannerTimedOut
from app.navigation.grid import (
    EdgeWeights,
    build_csgraph,
    grid_search,
    path_cost,
    path_is_valid,
    reference_search,
)


def random_rc(rng: np.random.Generator, shape: tuple[int, int], p_block: float = 0.2) -> np.ndarray:
    """Smooth random risk cost in (0.05, 0.95) with random forbidden cells (r_c = 1)."""
    f = ndimage.gaussian_filter(rng.random(shape), 2.0)
    f = (f - f.min()) / (f.max() - f.min() + 1e-12)
    rc = 0.05 + 0.9 * f
    rc[rng.random(shape) < p_block] = 1.0
    return rc


def free_pair(rng: np.random.Generator, rc: np.ndarray) -> tuple[tuple[int, int], tuple[int, int]]:
    free = np.argwhere(rc < 1.0)
    a, b = rng.choice(len(free), 2, replace=False)
    return (int(free[a][0]), int(free[a][1])), (int(free[b][0]), int(free[b][1]))


WEIGHTS = {
    "riskastar": EdgeWeights(1.0, 0.0, 0.0),
    "astar": EdgeWeights(0.0, 1.0, 0.0),
    "rastar": EdgeWeights(0.0, 1.0, 2.0),
}


@pytest.mark.parametrize("wname", sorted(WEIGHTS))
@pytest.mark.parametrize("k", [0.0, 0.5, 0.75, 1.0])
def test_cost_equals_scipy_dijkstra(wname: str, k: float) -> None:
    rng = np.random.default_rng(7)
    w = WEIGHTS[wname]
    n_checked = 0
    for _ in range(4):
        rc = random_rc(rng, (45, 70))
        G = build_csgraph(rc, w)
        for _ in range(5):
            s, g = free_pair(rng, rc)
            dist = dijkstra(G, indices=s[0] * rc.shape[1] + s[1])[g[0] * rc.shape[1] + g[1]]
            if not math.isfinite(dist):
                with pytest.raises(NoPathFound):
                    grid_search(rc, s, g, weights=w, k=k)
                continue
            out = grid_search(rc, s, g, weights=w, k=k)
            assert out.cost == pytest.approx(dist, rel=1e-9)
            assert path_is_valid(rc, out.cells)
            assert tuple(out.cells[0]) == s and tuple(out.cells[-1]) == g
            if wname == "riskastar":  # the reported cost is the trapezoidal cost (4.7) of the returned path
                assert path_cost(rc, out.cells) == pytest.approx(out.cost, rel=1e-12)
            n_checked += 1
    assert n_checked >= 12


@pytest.mark.parametrize("k", [0.0, 0.75, 2.0])
def test_compiled_matches_pure_python_reference(k: float) -> None:
    rng = np.random.default_rng(11)
    for _ in range(6):
        rc = random_rc(rng, (30, 40), 0.15)
        s, g = free_pair(rng, rc)
        try:
            ref = reference_search(rc, s, g, k=k)
        except NoPathFound:
            with pytest.raises(NoPathFound):
                grid_search(rc, s, g, k=k)
            continue
        out = grid_search(rc, s, g, k=k)
        assert out.cost == pytest.approx(ref.cost, rel=1e-9)
        if k <= 1.0:
            assert out.expanded <= ref.expanded + 8  # same algorithm: same order up to exact ties


def test_weighted_heuristic_bounded_suboptimality() -> None:
    """With k > 1 and a consistent heuristic, cost <= k * optimum (Table 4.1 trend: cost grows with k)."""
    rng = np.random.default_rng(3)
    for _ in range(10):
        rc = random_rc(rng, (50, 50), 0.1)
        s, g = free_pair(rng, rc)
        try:
            opt = grid_search(rc, s, g, k=0.0)
        except NoPathFound:
            continue
        for k in (1.5, 2.5):
            out = grid_search(rc, s, g, k=k)
            assert opt.cost - 1e-9 <= out.cost <= k * opt.cost + 1e-9
            assert out.expanded <= opt.expanded


def test_corner_rule_blocks_diagonal_squeeze() -> None:
    rc = np.full((2, 2), 0.5)
    rc[0, 1] = 1.0
    rc[1, 0] = 1.0
    with pytest.raises(NoPathFound):
        grid_search(rc, (0, 0), (1, 1))
    rc[1, 0] = 0.5  # one side open: still no diagonal, but the orthogonal detour exists
    out = grid_search(rc, (0, 0), (1, 1), k=0.0)
    assert out.cells.tolist() == [[0, 0], [1, 0], [1, 1]]
    assert out.cost == pytest.approx(1.0)


def test_start_equals_goal_expands_one_node() -> None:
    out = grid_search(np.full((3, 3), 0.5), (1, 1), (1, 1))
    assert out.expanded == 1 and out.cost == 0.0 and out.cells.tolist() == [[1, 1]]


def test_deadline_raises_timeout() -> None:
    rc = np.full((400, 400), 0.3)
    with pytest.raises(PlannerTimedOut):
        grid_search(rc, (0, 0), (399, 399), k=0.0, deadline_s=0.0, chunk=1000)


def test_heap_breaks_f_ties_toward_lower_risk_cost() -> None:
    """Alg. 1, l. 6-7: among equal f, the node with the lower r_c comes out first (unit test of the heap)."""
    from app.navigation.grid.search import _sift_down, _sift_up

    rng = np.random.default_rng(0)
    n = 200
    f = rng.integers(0, 5, n).astype(float)  # many exact f ties
    t = rng.random(n)
    hf, ht = np.empty(n), np.empty(n)
    hn, pos = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    for i in range(n):
        _sift_up(hf, ht, hn, pos, i, f[i], t[i], i)
    out = []
    size = n
    while size:
        out.append(int(hn[0]))
        size -= 1
        if size:
            _sift_down(hf, ht, hn, pos, size)
    assert out == sorted(range(n), key=lambda i: (f[i], t[i]))
