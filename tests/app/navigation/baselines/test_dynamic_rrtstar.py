"""Dynamic RRT* ([62]): costs are the integrals along the tree, pruning removes invalid branches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from app.navigation.baselines.dynamic_rrtstar import DynamicRRTStar, DynamicRRTStarParams
from app.navigation.risk_integral import GridGeometry, segment_risk_integral

GEO = GridGeometry(0.0, 0.0, 5.0)
START, GOAL = (20.0, 20.0), (380.0, 280.0)


def field(seed: int) -> np.ndarray:
    f = gaussian_filter(np.random.default_rng(seed).random((60, 80)), 4.0)
    return 1e-8 + (f - f.min()) / (f.max() - f.min()) * 9e-7


def test_costs_are_integrals_along_the_tree_and_prune_regrow_is_valid():
    risk = field(1)
    params = DynamicRRTStarParams(regrow_samples=1500)
    t = DynamicRRTStar(risk, GEO, GOAL, 15.0, np.random.default_rng(2), params)
    t.offline(3000)
    p = t.plan_from(START)
    assert p.cost_casualties == pytest.approx(t.path_cost_casualties(p), rel=1e-9)
    n0 = t.n_nodes
    # oracle: every node's cost is the sum of its edge integrals up to the root
    n = int(t._counts[0])
    for v in np.random.default_rng(0).choice(np.nonzero(t._status[:n] == 1)[0], 50, replace=False):
        total, u = 0.0, int(v)
        while t._parent[u] >= 0:
            q = int(t._parent[u])
            total += segment_risk_integral(risk, GEO, t._xy[u], t._xy[q])
            u = q
        assert u == 0
        assert t._cost[v] == pytest.approx(total, rel=1e-9)
    new = field(2)
    mid = p.waypoints_xy_m[len(p.waypoints_xy_m) // 2]
    i, j = int(mid[1] // 5), int(mid[0] // 5)
    new[max(i - 5, 0):i + 5, max(j - 5, 0):j + 5] = np.inf
    q = t.online(START, new)
    assert math.isfinite(q.cost_casualties)
    assert q.cost_casualties == pytest.approx(t.path_cost_casualties(q), rel=1e-9)
    assert n0 - 200 < t.n_nodes <= n0 + 1500 + 1  # pruned some, regrew up to the new samples
    xy = t.nodes_xy_m()
    cells = np.floor(xy / 5.0).astype(int)
    assert np.all(np.isfinite(new[cells[:, 1], cells[:, 0]]))  # no node left in the new zone


# ------------------------------------------------------------------ zero-risk areas (regression)
# The real maps hold zero-risk cells (7 % of central Helsinki at 5 m: parks, water), so many edges cost
# exactly 0. The old kernel moved a rewired subtree's costs by ``cost -= delta``, which rounds: a node
# could end up an ulp cheaper than its parent across a zero edge, and the strict rewiring test then
# hung an ancestor under its own descendant. The cycle overran the propagation stack (segfault in
# _grow) or looped. Seeds 5 and 8 of this map crashed the old kernel within 3 x 1000 samples.


def zero_patch_map(seed: int, shape: tuple[int, int] = (40, 60)) -> np.ndarray:
    f = gaussian_filter(np.random.default_rng(seed).random(shape), 3.0)
    f = (f - f.min()) / (f.max() - f.min())
    risk = np.where(f < 0.45, 0.0, 1e-7 * f)  # zero-risk areas next to populated ones
    risk[f > 0.85] = np.inf  # and some no-fly cells
    return risk


def goal_of(risk: np.ndarray) -> tuple[float, float]:
    free = np.argwhere(np.isfinite(risk))
    i, j = free[len(free) * 7 // 10]
    return (j + 0.5) * 5.0, (i + 0.5) * 5.0


def assert_tree_invariants(t: DynamicRRTStar, risk: np.ndarray) -> None:
    """No cycle (every member reaches the root through members), child lists match the parent pointers,
    a node never costs less than its parent, every cost is the sum of the edge integrals to the root
    (recomputed with segment_risk_integral), and the bucket lists hold every stored node exactly once."""
    n = int(t._counts[0])
    status, parent, cost, xy = t._status[:n], t._parent[:n], t._cost[:n], t._xy[:n]
    members = np.nonzero(status == 1)[0]
    assert parent[0] == -1 and cost[0] == 0.0
    depth = np.full(n, -1)
    depth[0] = 0
    for v in members:
        path, u = [], int(v)
        while depth[u] < 0:
            path.append(u)
            u = int(parent[u])
            assert u >= 0 and status[u] == 1, f"node {v}: branch leaves the tree at {u}"
            assert len(path) <= n, f"node {v}: parent pointers form a cycle"
        for k, w in enumerate(reversed(path)):
            depth[w] = depth[u] + k + 1
    # child lists (first_child / next_sib) hold exactly the members whose parent is the node
    children: dict[int, list[int]] = {int(v): [] for v in members}
    for u in members[members != 0]:
        children[int(parent[u])].append(int(u))
    for v in members:
        kids, c = [], int(t._first_child[v])
        while c >= 0:
            kids.append(c)
            assert len(kids) <= n
            c = int(t._next_sib[c])
        assert sorted(kids) == children[int(v)]
    nonroot = members[members != 0]
    assert np.all(cost[nonroot] >= cost[parent[nonroot]])  # exact: edges >= 0, so rewiring is acyclic
    ref = np.zeros(n)
    for v in nonroot[np.argsort(depth[nonroot], kind="stable")]:
        ref[v] = ref[parent[v]] + segment_risk_integral(risk, GEO, xy[parent[v]], xy[v])
    np.testing.assert_allclose(cost[members], ref[members], rtol=1e-9, atol=1e-15)
    seen = np.zeros(n, dtype=int)
    for b, h in enumerate(t._head):
        v = int(h)
        while v != -1:
            seen[v] += 1
            assert seen[v] == 1, f"node {v} twice in the bucket lists"
            bx = min(int(xy[v, 0] // t._bm), t._nbx - 1)
            by = min(int(xy[v, 1] // t._bm), t._nby - 1)
            assert by * t._nbx + bx == b
            v = int(t._nxt[v])
    assert np.all(seen == 1)


@pytest.mark.parametrize("seed", [5, 8])
def test_zero_risk_areas_keep_the_tree_acyclic_and_consistent(seed):
    risk = zero_patch_map(seed)
    assert (risk == 0).mean() > 0.2
    goal = goal_of(risk)
    t = DynamicRRTStar(risk, GEO, goal, 15.0, np.random.default_rng(seed),
                       DynamicRRTStarParams(regrow_samples=800))
    for _ in range(3):  # the reported pattern; the second call also reallocates the node arrays
        t.offline(1000)
        assert_tree_invariants(t, risk)
    assert t._xy.shape[0] > 1024
    start = tuple(float(c) for c in t.nodes_xy_m()[-1])
    p = t.plan_from(start)
    assert p.cost_casualties == pytest.approx(t.path_cost_casualties(p), rel=1e-9, abs=1e-15)
    new = zero_patch_map(seed + 100)  # zero areas elsewhere, other no-fly cells
    gi, gj = int(goal[1] // 5), int(goal[0] // 5)
    new[gi, gj] = 0.0
    new[int(start[1] // 5), int(start[0] // 5)] = 0.0
    q = t.online(start, new)
    assert_tree_invariants(t, new)
    if math.isfinite(q.cost_casualties):
        assert q.cost_casualties == pytest.approx(t.path_cost_casualties(q), rel=1e-9, abs=1e-15)


def test_invariants_hold_on_a_map_without_zero_cells():
    risk = field(1)
    t = DynamicRRTStar(risk, GEO, GOAL, 15.0, np.random.default_rng(4),
                       DynamicRRTStarParams(regrow_samples=500))
    t.offline(1500)
    assert_tree_invariants(t, risk)
    new = field(2)
    new[20:30, 30:40] = np.inf
    t.online(START, new)
    assert_tree_invariants(t, new)


def test_negative_risk_is_refused():
    risk = field(1)
    bad = risk.copy()
    bad[10, 10] = -1.0  # the contract grid's "forbidden" marker, not converted to inf
    with pytest.raises(ValueError, match="negative"):
        DynamicRRTStar(bad, GEO, GOAL, 15.0, np.random.default_rng(0))
    t = DynamicRRTStar(risk, GEO, GOAL, 15.0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="negative"):
        t.online(START, bad)
