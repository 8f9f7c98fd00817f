"""Dynamic RRT* ([62]): costs are the integrals along the tree, pruning removes invalid branches."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from app.navigation.dynamic_rrt import DynamicRRTStar, DynamicRRTStarParams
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
