"""Informed-RRT* through OMPL: the iteration budget makes a solve independent of the machine's load."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.navigation.crowd.informed import informed_rrtstar
from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.exceptions import InvalidParameter
from sim.robot.maps import grid_from_rectangles

REPO = Path(__file__).resolve().parents[4]

# a fresh process: OMPL's generator is seeded once per process, at its first solve
_SOLVE = """
import json, sys, time
sys.path.insert(0, {repo!r})
from app.navigation.crowd.informed import informed_rrtstar
from app.navigation.crowd.occupancy import SearchSpace
from sim.robot.maps import grid_from_rectangles
walls = [(3.0, 0.0, 3.4, 4.5), (5.0, 1.5, 5.4, 6.0)]
grid = grid_from_rectangles(8.0, 6.0, 0.05, walls, wall_thickness_m=0.1)
space = SearchSpace.from_map(grid, 0.3)
busy = {busy}
t_end = time.perf_counter() + busy
while time.perf_counter() < t_end:  # a busy machine: this process loses time before it plans
    pass
r = informed_rrtstar(space, (1.0, 1.0), (7.0, 5.0), time_budget_s=1.0, iterations=1500, seed=7)
print(json.dumps({{"exact": r.exact, "pts": r.waypoints_xy_m.tolist(), "n": r.n_vertices}}))
"""


def _run(busy_s: float) -> dict:
    out = subprocess.run([sys.executable, "-c", _SOLVE.format(repo=str(REPO), busy=busy_s)],
                         capture_output=True, text=True, timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_iteration_budget_gives_the_same_tree_in_fresh_processes() -> None:
    a, b = _run(0.0), _run(0.3)
    assert a["exact"] and b["exact"]
    assert a["n"] == b["n"]
    np.testing.assert_array_equal(np.array(a["pts"]), np.array(b["pts"]))


def _space() -> SearchSpace:
    grid = grid_from_rectangles(8.0, 6.0, 0.05, [(3.0, 0.0, 3.4, 4.5)], wall_thickness_m=0.1)
    return SearchSpace.from_map(grid, 0.3)


def test_more_iterations_grow_a_bigger_tree_and_the_cap_bounds_an_impossible_search() -> None:
    space = _space()
    small = informed_rrtstar(space, (1.0, 1.0), (7.0, 5.0), time_budget_s=1.0, iterations=300,
                             max_iterations=20_000)
    big = informed_rrtstar(space, (1.0, 1.0), (7.0, 5.0), time_budget_s=1.0, iterations=6000)
    assert small.exact and big.exact
    assert big.n_vertices > small.n_vertices
    # a goal inside the wall's inflation cannot be reached: the search stops at the iteration cap (at most
    # one vertex per iteration, plus the start), not at the 10 s time budget; no solution
    walled = informed_rrtstar(space, (1.0, 1.0), (3.2, 2.0), time_budget_s=10.0, iterations=100,
                              max_iterations=2000)
    assert not walled.exact and 100 < walled.n_vertices <= 2001


@pytest.mark.parametrize("field", ["iterations", "max_iterations"])
def test_bad_iteration_budget_names_the_field(field: str) -> None:
    with pytest.raises(InvalidParameter) as err:
        informed_rrtstar(_space(), (1.0, 1.0), (7.0, 5.0), time_budget_s=1.0, **{field: 0})
    assert err.value.name == field
