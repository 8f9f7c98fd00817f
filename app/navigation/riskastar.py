"""riskA* (§4.3.1, Alg. 1, Eqs. (4.3)-(4.9)) and the shared grid-planner runner.

The search itself is :func:`app.navigation.grid.grid_search` (compiled) with the trapezoidal risk cost
(4.7) and heuristic (4.9); :func:`app.navigation.grid.reference_search` is the plain pure-Python oracle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

from app.navigation.contract import (
    FloatArray,
    ParamValue,
    PlanningProblem,
    PlanResult,
    check_endpoints,
    failure_result,
    risk_cost_grid,
    success_result,
)
from app.navigation.dubins import smooth_path
from app.navigation.exceptions import InvalidParameter, NavigationError
from app.navigation.grid import EdgeWeights, SearchOutcome, grid_search
from app.navigation.postopt import post_optimise, simplify_collinear

__all__ = ["RISKASTAR", "GridPlanner", "plan_grid", "riskastar"]

#: riskA*: only the trapezoidal risk cost (4.7)
RISKASTAR = EdgeWeights(alpha=1.0, beta=0.0, gamma=0.0)


def plan_grid(
    problem: PlanningProblem,
    *,
    weights: EdgeWeights,
    k: float,
    post_optimisation: bool,
    deadline_s: float = math.inf,
    rc: FloatArray | None = None,
    planner: str = "grid",
    params: Mapping[str, ParamValue] | None = None,
) -> PlanResult:
    """Plan on the grid and fill a :class:`PlanResult`; raises the typed exceptions on failure.

    The waypoints are the turning points of the cell path, or the post-optimised polyline (Alg. 2).
    ``extras["search_cost_cells"]`` is the search's own cost (cell units). With a ``turn_radius_m`` the
    waypoints are also smoothed with Dubins curves (§4.3.3): ``extras["dubins"]``
    (:class:`~app.navigation.dubins.DubinsSmoothing`), ``extras["dubins_length_m"]``,
    ``extras["dubins_clear"]`` (True if the smoothed path stays out of forbidden cells).
    """
    t0 = time.perf_counter()
    if not (k >= 0.0 and math.isfinite(k)):
        raise InvalidParameter("k", f"must be >= 0, got {k}")
    grid = risk_cost_grid(problem) if rc is None else rc
    check_endpoints(problem, grid)
    out: SearchOutcome = grid_search(
        grid, problem.start_cell, problem.goal_cell, weights=weights, k=k, deadline_s=deadline_s
    )
    wps = post_optimise(grid, out.cells) if post_optimisation else simplify_collinear(out.cells)
    extras: dict[str, object] = {"search_cost_cells": out.cost}
    if problem.turn_radius_m is not None:  # §4.3.3: make it flyable, report whether it stays clear
        sm = smooth_path(problem, problem.frame.cells_to_local_xy(wps))
        extras.update(dubins=sm, dubins_length_m=sm.length_m, dubins_clear=sm.clear)
    return success_result(
        problem,
        wps,
        planner=planner,
        params=dict(params or {}),
        solve_time_s=time.perf_counter() - t0,
        nodes=out.expanded,
        grid_path=out.cells,
        rc=grid,
        extras=extras,
    )


def riskastar(
    problem: PlanningProblem,
    *,
    k: float = 0.75,
    post_optimisation: bool = True,
    deadline_s: float = math.inf,
) -> PlanResult:
    """riskA* (Alg. 1) with heuristic weight k (Table 4.1: 0.75), optionally post-optimised (Alg. 2).

    Raises :class:`OutsideMap`, :class:`StartBlocked`, :class:`GoalBlocked`, :class:`NoPathFound`,
    :class:`PlannerTimedOut`.

    Examples
    --------
    >>> import numpy as np
    >>> p = PlanningProblem(np.zeros((5, 5)), 10.0, (0, 0), (4, 4))
    >>> r = riskastar(p)
    >>> r.ok, round(r.length_m, 3), round(r.cost, 3)
    (True, 56.569, 5.657)
    >>> riskastar(p.with_endpoints((2, 2), (2, 2))).length_m
    0.0
    """
    return plan_grid(
        problem,
        weights=RISKASTAR,
        k=k,
        post_optimisation=post_optimisation,
        deadline_s=deadline_s,
        planner="riskastar",
        params={"k": k, "post_optimisation": post_optimisation},
    )


@dataclass(frozen=True)
class GridPlanner:
    """A deterministic grid planner implementing the :class:`~app.navigation.contract.Planner` protocol."""

    name: str
    weights: EdgeWeights
    k: float
    post_optimisation: bool
    params: Mapping[str, ParamValue] = field(default_factory=dict)
    randomised: bool = False

    def plan(self, problem: PlanningProblem, deadline_s: float) -> PlanResult:
        """Plan; expected failures come back as a result with their status (never raised)."""
        t0 = time.perf_counter()
        try:
            return plan_grid(
                problem,
                weights=self.weights,
                k=self.k,
                post_optimisation=self.post_optimisation,
                deadline_s=deadline_s,
                planner=self.name,
                params=self.params,
            )
        except NavigationError as e:
            return failure_result(
                problem, e, planner=self.name, params=self.params, solve_time_s=time.perf_counter() - t0
            )
