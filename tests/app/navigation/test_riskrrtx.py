"""riskRRT^X (Algs. 4-8): monotone offline cost, exact tree costs, the three online scenarios of Table 4.6."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from app.navigation.contract import PlanningProblem
from app.navigation.registry import default_registry
from app.navigation.risk_integral import GridGeometry, segment_risk_integral_sampled
from app.navigation.riskrrtx import RiskRRTX, RiskRRTXParams
from app.navigation.rrt_planners import replan_online

GEO = GridGeometry(0.0, 0.0, 5.0)
SPEED = 15.0
START = (20.0, 20.0)
GOAL = (380.0, 280.0)


def smooth_field(seed: int, shape: tuple[int, int] = (60, 80)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    f = gaussian_filter(rng.random(shape), 4.0)
    return 1e-8 + (f - f.min()) / (f.max() - f.min()) * 9e-7


@pytest.fixture(scope="module")
def base_map() -> np.ndarray:
    risk = smooth_field(3)
    risk[25:30, 0:55] = np.inf  # a no-fly strip with a way round on the east
    return risk


def tree_dijkstra(tree: RiskRRTX) -> np.ndarray:
    """Oracle: shortest cost-to-goal of every stored state on the stored neighbour graph (scipy)."""
    u, v, w = tree.neighbour_edges()
    n = tree.nodes_xy_m().shape[0]
    ok = np.isfinite(w)
    m = coo_matrix((np.r_[w[ok], w[ok]], (np.r_[u[ok], v[ok]], np.r_[v[ok], u[ok]])), shape=(n, n)).tocsr()
    return dijkstra(m, indices=0)


def sampled_path_cost(risk: np.ndarray, path_xy: np.ndarray) -> float:
    total = sum(segment_risk_integral_sampled(risk, GEO, path_xy[i], path_xy[i + 1], 300)
                for i in range(len(path_xy) - 1))
    return total / (SPEED * 3600.0)


def test_cost_does_not_increase_with_nested_samples(base_map):
    for seed in (0, 1):
        costs = []
        for n in (300, 800, 2000, 4000):
            t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(seed))
            t.offline(n)
            costs.append(t.plan_from(START).cost_casualties)
        assert all(math.isfinite(c) for c in costs[1:])
        assert all(b <= a * (1 + 1e-12) for a, b in itertools.pairwise(costs)), costs
        assert costs[-1] < costs[1]  # and it does improve


def test_tree_costs_equal_shortest_paths_of_the_neighbour_graph(base_map):
    t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(5))
    t.offline(1500)
    t.plan_from(START)
    ref = tree_dijkstra(t)
    got = t.node_costs_casualties()
    fin = np.isfinite(ref)
    assert np.array_equal(fin, np.isfinite(got))
    np.testing.assert_allclose(got[fin], ref[fin], rtol=1e-9, atol=0)


def test_epsilon_cascade_stays_close_and_parents_are_consistent(base_map):
    exact = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(6))
    exact.offline(1500)
    c0 = exact.plan_from(START).cost_casualties
    eps = 1e-3 * c0
    params = RiskRRTXParams(epsilon_casualties=eps)
    lazy = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(6), params)
    lazy.offline(1500)
    p = lazy.plan_from(START)
    assert c0 <= p.cost_casualties * (1 + 1e-12)
    # the path actually flown never costs more than the tree says (stale costs are upper bounds)
    assert lazy.path_cost_casualties(p) <= p.cost_casualties * (1 + 1e-9)
    assert p.cost_casualties <= c0 * 1.05


def test_path_cost_equals_independent_integral(base_map):
    t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(7))
    t.offline(2000)
    p = t.plan_from(START)
    assert np.allclose(p.waypoints_xy_m[0], START) and np.allclose(p.waypoints_xy_m[-1], GOAL)
    assert p.cost_casualties == pytest.approx(t.path_cost_casualties(p), rel=1e-9)
    assert p.cost_casualties == pytest.approx(sampled_path_cost(base_map, p.waypoints_xy_m), rel=5e-3)


def _crosses(risk: np.ndarray, path_xy: np.ndarray) -> bool:
    return not math.isfinite(sampled_path_cost(risk, path_xy))


@pytest.mark.parametrize("scenario", [1, 2, 3])
def test_online_scenarios_of_table_4_6(base_map, scenario):
    """(i) risk values change; (ii) new obstacles + risk change; (iii) obstacles removed + risk change."""
    t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(11))
    t.offline(3000)
    before = t.plan_from(START)
    nodes_before = t.n_nodes
    new = smooth_field(100 + scenario)
    if scenario in (1, 2):
        new[25:30, 0:55] = np.inf
    if scenario == 2:  # a no-fly zone across the current path
        mid = before.waypoints_xy_m[len(before.waypoints_xy_m) // 2]
        i, j = int(mid[1] // 5), int(mid[0] // 5)
        new[max(i - 6, 0):i + 6, max(j - 6, 0):j + 6] = np.inf
        assert _crosses(new, before.waypoints_xy_m)
    after = t.online(START, new)
    assert math.isfinite(after.cost_casualties)
    assert not _crosses(new, after.waypoints_xy_m)
    assert after.cost_casualties == pytest.approx(t.path_cost_casualties(after), rel=1e-9)
    assert after.cost_casualties == pytest.approx(sampled_path_cost(new, after.waypoints_xy_m), rel=5e-3)
    ref = tree_dijkstra(t)
    np.testing.assert_allclose(t.node_costs_casualties()[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-9)
    if scenario == 2:
        assert t.n_nodes < nodes_before  # nodes in the new zone went to I
    if scenario == 3:
        assert t.n_nodes > nodes_before  # states of I in the freed strip joined the tree
    # the repair is as good as a fresh tree with as many samples (Table 4.6: within ~1 %)
    fresh_costs = []
    for s in (21, 22, 23):
        f = RiskRRTX(new, GEO, GOAL, SPEED, np.random.default_rng(s))
        f.offline(3000)
        fresh_costs.append(f.plan_from(START).cost_casualties)
    assert after.cost_casualties <= 1.05 * float(np.median(fresh_costs))


def test_reproducible_with_a_seed(base_map):
    paths = []
    for _ in range(2):
        t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(99))
        t.offline(1000)
        paths.append(t.plan_from(START).waypoints_xy_m)
    assert np.array_equal(paths[0], paths[1])


def test_errors_and_degenerate_cases(base_map):
    with pytest.raises(ValueError, match="goal"):
        RiskRRTX(base_map, GEO, (100.0, 135.0), SPEED, np.random.default_rng(0))  # inside the strip
    t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(0))
    t.offline(0)
    assert t.plan_from(GOAL).length_m == 0.0
    assert math.isinf(t.plan_from(START).cost_casualties)  # no samples: no branch
    with pytest.raises(ValueError, match="shape"):
        t.online(START, base_map[:-1])


def test_planner_through_the_registry_and_online_repair(base_map):
    # contract frame: row 0 north, -1 forbidden; our kernel frame: row 0 south
    R = np.where(np.isfinite(base_map), base_map, -1.0)[::-1]
    problem = PlanningProblem.from_local_m(R, 5.0, START, GOAL, cruise_speed_mps=SPEED)
    planner = default_registry().make("riskrrtx", rng=np.random.default_rng(4), n_samples=3000)
    res = planner.plan(problem, 30.0)
    assert res.ok, res.message
    assert res.extras["objective_value"] == pytest.approx(res.cost / (SPEED * 3600.0), rel=1e-9)
    R2 = R.copy()
    R2[20:40, 30:50] = -1.0
    rep = replan_online(res.extras["tree"], problem.with_risk(R2), params=res.params)
    assert rep.ok and rep.risk_profile is not None
    assert np.all(rep.risk_profile.risk_per_h >= 0)  # crosses no forbidden cell
    assert rep.extras["objective_value"] == pytest.approx(rep.cost / (SPEED * 3600.0), rel=1e-9)
    blocked = problem.with_endpoints(problem.start_cell, (30, 40))
    assert planner.plan(blocked.with_risk(R2), 5.0).status.value == "goal_blocked"
    per_h = default_registry().make("riskrrtx", rng=np.random.default_rng(4), n_samples=2000,
                                    objective="risk_per_h").plan(problem, 30.0)
    assert per_h.extras["objective_value"] == pytest.approx(per_h.expected_casualties, rel=1e-9)


# ------------------------------------------------------------------ zero-risk areas, negative values
# Real maps hold zero-risk cells (zero-cost edges); dynamic RRT* built a cycle there (see
# test_rrt_dynamic.py). riskRRT^X rebuilds costs as lmc[parent] + w, so with w >= 0 a node never costs
# less than its ancestors and its cascade cannot make a cycle; a negative value could (the cascade then
# looped forever), so the map is checked.


def zero_patch_map(seed: int, shape: tuple[int, int] = (40, 60)) -> np.ndarray:
    f = gaussian_filter(np.random.default_rng(seed).random(shape), 3.0)
    f = (f - f.min()) / (f.max() - f.min())
    risk = np.where(f < 0.45, 0.0, 1e-7 * f)
    risk[f > 0.85] = np.inf
    return risk


def assert_rrtx_invariants(t: RiskRRTX) -> None:
    """Every node with a finite cost reaches the goal through finite-cost parents (no cycle), never costs
    less than its parent, and the bucket lists hold every stored state exactly once."""
    par, cost = t.parents(), t.node_costs_casualties()
    n = len(par)
    fin = np.nonzero(np.isfinite(cost))[0]
    reached = np.zeros(n, dtype=bool)
    reached[0] = True
    for v in fin:
        path, u = [], int(v)
        while not reached[u]:
            path.append(u)
            u = int(par[u])
            assert u >= 0 and math.isfinite(cost[u]), f"node {v}: branch leaves the tree"
            assert len(path) <= n, f"node {v}: parent pointers form a cycle"
        reached[path] = True
    nonroot = fin[fin != 0]
    assert np.all(cost[nonroot] >= cost[par[nonroot]])
    seen = np.zeros(n, dtype=int)
    for h in t._head:
        v = int(h)
        while v != -1:
            seen[v] += 1
            assert seen[v] == 1, f"state {v} twice in the bucket lists"
            v = int(t._nxt[v])
    assert np.all(seen == 1)


@pytest.mark.parametrize("seed", [5, 8])
def test_zero_risk_areas_keep_the_tree_acyclic(seed):
    risk = zero_patch_map(seed)
    free = np.argwhere(np.isfinite(risk))
    i, j = free[len(free) * 7 // 10]
    goal = ((j + 0.5) * 5.0, (i + 0.5) * 5.0)
    for eps in (0.0, 1e-12):
        params = RiskRRTXParams(epsilon_casualties=eps)
        t = RiskRRTX(risk, GEO, goal, SPEED, np.random.default_rng(seed), params)
        for _ in range(3):
            t.offline(1000)
            assert_rrtx_invariants(t)
        if eps == 0.0:
            ref = tree_dijkstra(t)
            fin = np.isfinite(ref)
            np.testing.assert_allclose(t.node_costs_casualties()[fin], ref[fin], rtol=1e-9, atol=1e-18)
        start = tuple(float(c) for c in t.nodes_xy_m()[np.isfinite(t.node_costs_casualties())][-1])
        new = zero_patch_map(seed + 100)
        new[int(goal[1] // 5), int(goal[0] // 5)] = 0.0
        new[int(start[1] // 5), int(start[0] // 5)] = 0.0
        q = t.online(start, new)
        assert_rrtx_invariants(t)
        if math.isfinite(q.cost_casualties):
            assert q.cost_casualties == pytest.approx(t.path_cost_casualties(q), rel=1e-9, abs=1e-18)


def test_negative_risk_is_refused(base_map):
    bad = base_map.copy()
    bad[5, 5] = -1.0  # the contract grid's "forbidden" marker, not converted to inf
    with pytest.raises(ValueError, match="negative"):
        RiskRRTX(bad, GEO, GOAL, SPEED, np.random.default_rng(0))
    t = RiskRRTX(base_map, GEO, GOAL, SPEED, np.random.default_rng(0))
    with pytest.raises(ValueError, match="negative"):
        t.online(START, bad)
