"""Courier RRT* (9.1): a larger delta_2 buys clearance, a larger delta_1 a shorter path.

The room has a wall with two gaps: a narrow one on the straight line (short, little clearance) and a wide
one off to the side (longer, more clearance). Clearance and length are measured independently of the
planner (EDT of the map, polyline length)."""

from __future__ import annotations

import numpy as np
import pytest

from app.navigation.dynamic.courier import CourierParams, courier_cost, courier_plan
from app.navigation.dynamic.occupancy import SearchSpace
from app.navigation.exceptions import GoalBlocked, PlanStatus
from sim.robot.maps import grid_from_rectangles

R = 0.25


@pytest.fixture(scope="module")
def space() -> SearchSpace:
    # wall at x in [4.8, 5.2]; narrow gap y in [3.6, 4.5] (0.9 m), wide gap y in [6.0, 8.0]
    walls = [(4.8, 0.0, 5.2, 3.6), (4.8, 4.5, 5.2, 6.0), (4.8, 8.0, 5.2, 9.0)]
    g = grid_from_rectangles(10.0, 9.0, 0.05, walls, wall_thickness_m=0.1)
    return SearchSpace.from_map(g, R)


def _runs(space: SearchSpace, params: CourierParams, n: int = 2) -> tuple[float, float]:
    lengths, clearances = [], []
    for k in range(n):
        r = courier_plan(space, (1.0, 4.0), (9.0, 4.0), time_budget_s=0.4, params=params,
                         rng=np.random.default_rng(k))
        assert r.ok and space.path_valid(r.waypoints_xy_m)
        lengths.append(r.length_m)
        clearances.append(float(np.mean(space.static_clearance_at(r.waypoints_xy_m))))
        assert r.extras["cost"] == pytest.approx(courier_cost(space, r.extras["waypoints_xy_m"], params),
                                                 rel=1e-6)
    return float(np.mean(lengths)), float(np.mean(clearances))


def test_delta2_buys_clearance_and_delta1_length(space: SearchSpace) -> None:
    short_len, short_cl = _runs(space, CourierParams(delta_1=1.0, delta_2=0.0))
    safe_len, safe_cl = _runs(space, CourierParams(delta_1=1.0, delta_2=3.0))
    assert safe_cl > short_cl + 0.1
    assert short_len < safe_len - 0.5
    assert short_len == pytest.approx(8.0, rel=0.08)  # through the narrow gap, near the straight line


def test_courier_typed_failures(space: SearchSpace) -> None:
    r = courier_plan(space, (1.0, 4.0), (5.0, 1.0), time_budget_s=0.05)
    assert r.status is PlanStatus.GOAL_BLOCKED and not r.ok
    with pytest.raises(GoalBlocked):
        r.raise_for_status()
