"""Courier RRT* (9.1): a larger delta_2 buys clearance, a larger delta_1 a shorter path.

The room has a wall with two gaps: a narrow one on the straight line (short, little clearance) and a wide
one off to the side (longer, more clearance). Clearance and length are measured independently of the
planner (EDT of the map, polyline length)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.navigation.crowd.courier import CourierParams, courier_cost, courier_plan
from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.exceptions import GoalBlocked, InvalidParameter, PlanStatus
from sim.robot.maps import grid_from_rectangles

R = 0.25
REPO = Path(__file__).resolve().parents[4]


@pytest.fixture(scope="module")
def space() -> SearchSpace:
    # wall at x in [4.8, 5.2]; narrow gap y in [3.6, 4.5] (0.9 m), wide gap y in [6.0, 8.0]
    walls = [(4.8, 0.0, 5.2, 3.6), (4.8, 4.5, 5.2, 6.0), (4.8, 8.0, 5.2, 9.0)]
    g = grid_from_rectangles(10.0, 9.0, 0.05, walls, wall_thickness_m=0.1)
    return SearchSpace.from_map(g, R)


def _runs(space: SearchSpace, params: CourierParams, n: int = 2) -> tuple[float, float]:
    lengths, clearances = [], []
    for k in range(n):
        # a budget in iterations (about 0.4 s here): the outcome does not depend on the machine's load
        r = courier_plan(space, (1.0, 4.0), (9.0, 4.0), time_budget_s=0.4, iterations=800, params=params,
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


def test_time_budget_counts_the_search_only(tmp_path: Path) -> None:
    """The first call of a process compiles the cost function; that time is not taken from the budget
    (a fresh process, so numba's cache may be cold as on a clean clone)."""
    code = (
        "import numpy as np\n"
        "from app.navigation.crowd.courier import courier_plan\n"
        "from app.navigation.crowd.occupancy import SearchSpace\n"
        "from sim.robot.maps import grid_from_rectangles\n"
        "g = grid_from_rectangles(10.0, 9.0, 0.05, [(4.8, 0.0, 5.2, 3.6), (4.8, 4.5, 5.2, 9.0)], "
        "wall_thickness_m=0.1)\n"
        "r = courier_plan(SearchSpace.from_map(g, 0.25), (1.0, 4.0), (9.0, 4.0), time_budget_s=0.3)\n"
        "print(r.status.value, r.nodes)\n"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path)}  # an empty cache: everything compiles
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env,
                         cwd=REPO, check=True).stdout.split()
    # compiling takes ~2.3 s on these machines, far more than the 0.3 s budget: had it been counted, the
    # search would have had no time left and stopped at its first vertices. ~450 vertices grow in 0.3 s on
    # an idle machine; whether RRT* has reached the goal by then is chance (about 1 run in 15 has not), so
    # the test asks that the search ran, not that it succeeded
    assert out[0] in ("success", "timeout"), out
    assert int(out[1]) > 60, out


def test_bad_budget_names_the_field(space: SearchSpace) -> None:
    with pytest.raises(InvalidParameter) as e:
        courier_plan(space, (1.0, 4.0), (9.0, 4.0), time_budget_s=0.4, iterations=0)
    assert e.value.name == "iterations"
    with pytest.raises(InvalidParameter) as e:
        courier_plan(space, (1.0, 4.0), (9.0, 4.0), time_budget_s=0.0)
    assert e.value.name == "time_budget_s"


def test_courier_typed_failures(space: SearchSpace) -> None:
    r = courier_plan(space, (1.0, 4.0), (5.0, 1.0), time_budget_s=0.05)
    assert r.status is PlanStatus.GOAL_BLOCKED and not r.ok
    with pytest.raises(GoalBlocked):
        r.raise_for_status()
