"""Sampling planners of §4.4 behind the planning contract: riskRRT^X, dynamic RRT*, RRT* (OMPL).

:class:`SamplingPlanner` runs, by its ``kind`` (the names :func:`app.navigation.registry.default_registry`
registers them under):

* ``riskrrtx`` — :class:`app.navigation.riskrrtx.RiskRRTX` (Algs. 4-8);
* ``dynamic_rrtstar`` — :class:`app.navigation.baselines.dynamic_rrtstar.DynamicRRTStar` ([62]);
* ``rrtstar_ompl`` — ``og.RRTstar`` with the risk objective (:mod:`app.navigation.baselines.rrtstar_ompl`).

Objective. Every planner minimises the time integral (4.16) of a cell field along the path,
``∫ f dt`` with ``dt = ds / cruise_speed_mps`` in hours. ``objective="risk_cost"`` (default) integrates
the normalised risk cost r_c of §4.3.1 (never 0, so a risk-free detour is never free, and comparable
with riskA*); ``objective="risk_per_h"`` integrates the risk itself, as in Table 4.6 (cost in
expected casualties). Forbidden cells (r_c = 1) are never crossed. The value is in
``result.extras["objective_value"]`` and equals ``result.cost / (v * 3600)`` (risk_cost) or
``result.expected_casualties`` (risk_per_h).

Frames. The kernels index rows from the south: :func:`objective_field` re-indexes the field from the
problem's frame (row 0 north) to the same frame with row 0 south (:meth:`GridFrame.rows_to
<app.navigation.frame.GridFrame.rows_to>`); both share the contract's local ENU metres (origin at the
south-west corner), in which the kernels take and return points.

The tree of a riskRRT^X or dynamic RRT* plan is returned in ``result.extras["tree"]``; pass it with
the new problem to :func:`replan_online` for the online phase.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from app.navigation.baselines.dynamic_rrtstar import DynamicRRTStar, DynamicRRTStarParams
from app.navigation.contract import (
    ParamValue,
    PlanningProblem,
    PlanResult,
    check_endpoints,
    failure_result,
    risk_cost_grid,
    success_result,
)
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NavigationError,
    NoPathFound,
    OutsideMap,
    PlannerTimedOut,
    StartBlocked,
)
from app.navigation.risk_integral import SECONDS_PER_HOUR, GridGeometry
from app.navigation.riskrrtx import RiskRRTX, RiskRRTXParams, TreePath

__all__ = [
    "OBJECTIVES",
    "SamplingPlanner",
    "objective_field",
    "replan_online",
]

FloatArray = npt.NDArray[np.float64]
OBJECTIVES: tuple[str, ...] = ("risk_cost", "risk_per_h")
_CHUNK = 2000  # samples between two deadline checks


def objective_field(problem: PlanningProblem, objective: str) -> tuple[FloatArray, GridGeometry]:
    """The field the sampling planners integrate, in the kernels' frame (row 0 south), ``inf`` forbidden.

    Examples
    --------
    >>> p = PlanningProblem(np.array([[0.0, -1.0]]), 5.0, (0, 0), (0, 0))
    >>> f, g = objective_field(p, "risk_cost")
    >>> f.tolist(), g.cell_m
    ([[0.1, inf]], 5.0)
    """
    if objective not in OBJECTIVES:
        raise InvalidParameter("objective", f"must be one of {OBJECTIVES}, got {objective!r}")
    rc = risk_cost_grid(problem)
    base = rc if objective == "risk_cost" else np.maximum(np.nan_to_num(problem.risk_per_h, nan=0.0), 0.0)
    kernel = problem.frame.with_row0("south")
    f = problem.frame.rows_to(kernel, np.where(rc >= 1.0, np.inf, base))
    return np.ascontiguousarray(f, dtype=np.float64), GridGeometry.from_frame(kernel)


def _endpoints_m(problem: PlanningProblem) -> tuple[FloatArray, FloatArray]:
    e = problem.frame.cells_to_local_xy(np.array([problem.start_cell, problem.goal_cell], dtype=np.float64))
    return e[0], e[1]


def _result(
    problem: PlanningProblem, path_xy_m: FloatArray, objective_value: float, *, planner: str,
    params: Mapping[str, ParamValue], t0: float, nodes: int, extras: Mapping[str, Any],
) -> PlanResult:
    cells = problem.frame.local_xy_to_cells(path_xy_m)
    ex = {"objective": params.get("objective", "risk_cost"), "objective_value": objective_value, **extras}
    return success_result(problem, cells, planner=planner, params=params,
                          solve_time_s=time.perf_counter() - t0, nodes=nodes, extras=ex)


@dataclass
class SamplingPlanner:
    """A sampling planner implementing the :class:`~app.navigation.contract.Planner` protocol.

    ``kind`` is ``"riskrrtx"``, ``"dynamic_rrtstar"`` or ``"rrtstar_ompl"``; ``rng`` drives the samples
    (for OMPL it gives the seed, honoured once per process: see :mod:`app.navigation.baselines.rrtstar_ompl`).
    """

    name: str
    kind: str
    rng: np.random.Generator
    params: Mapping[str, ParamValue] = field(default_factory=dict)
    randomised: bool = True

    def plan(self, problem: PlanningProblem, deadline_s: float) -> PlanResult:
        """Plan; expected failures come back as a result with their status (never raised)."""
        t0 = time.perf_counter()
        try:
            return self._plan(problem, deadline_s, t0)
        except NavigationError as e:
            return failure_result(problem, e, planner=self.name, params=self.params,
                                  solve_time_s=time.perf_counter() - t0)

    def _plan(self, problem: PlanningProblem, deadline_s: float, t0: float) -> PlanResult:
        p = self.params
        check_endpoints(problem)
        objective = str(p.get("objective", "risk_cost"))
        grid, geo = objective_field(problem, objective)
        start, goal = _endpoints_m(problem)
        speed = problem.cruise_speed_mps
        if self.kind == "rrtstar_ompl":
            return self._plan_ompl(problem, grid, geo, start, goal, deadline_s, t0)
        tree: RiskRRTX | DynamicRRTStar
        if self.kind == "riskrrtx":
            tree = RiskRRTX(grid, geo, goal, speed, self.rng, RiskRRTXParams(
                float(p["max_range_m"] or 30.0), float(p["ball_radius_m"] or 30.0),
                float(p.get("epsilon_casualties") or 0.0)))
        else:
            tree = DynamicRRTStar(grid, geo, goal, speed, self.rng, DynamicRRTStarParams(
                float(p["max_range_m"] or 30.0), float(p["ball_radius_m"] or 30.0),
                int(p.get("regrow_samples") or 0)))
        n = int(p["n_samples"] or 0)
        done = 0
        while done < n:
            k = min(_CHUNK, n - done)
            tree.offline(k)
            done += k
            if time.perf_counter() - t0 > deadline_s:
                break
        path = tree.plan_from(start)
        if not math.isfinite(path.cost_casualties):
            elapsed = time.perf_counter() - t0
            if done < n:
                raise PlannerTimedOut(deadline_s, elapsed)
            raise NoPathFound(f"no tree branch reaches the start after {done} samples")
        return _result(problem, path.waypoints_xy_m, path.cost_casualties, planner=self.name, params=p, t0=t0,
                       nodes=path.n_nodes, extras={"tree": tree, "samples": done})

    def _plan_ompl(
        self, problem: PlanningProblem, grid: FloatArray, geo: GridGeometry, start: FloatArray,
        goal: FloatArray, deadline_s: float, t0: float,
    ) -> PlanResult:
        from app.navigation.baselines.rrtstar_ompl import ompl_rrtstar, ompl_rrtstar_subprocess

        p = self.params
        seed = int(self.rng.integers(1, 2**31 - 1))
        budget = max(deadline_s - (time.perf_counter() - t0), 0.0)
        kw: dict[str, Any] = {"n_iterations": int(p["n_iterations"] or 0),
                              "max_range_m": float(p["max_range_m"] or 30.0), "seed": seed}
        if p.get("isolate"):
            res = ompl_rrtstar_subprocess(grid, geo, start, goal, timeout_s=budget, **kw)
            if res is None:
                raise PlannerTimedOut(deadline_s, time.perf_counter() - t0)
        else:
            res = ompl_rrtstar(grid, geo, start, goal, time_limit_s=budget, **kw)
        if not res.exact:
            if res.n_iterations < int(p["n_iterations"] or 0):
                raise PlannerTimedOut(deadline_s, time.perf_counter() - t0)
            raise NoPathFound(f"OMPL RRT* found no exact solution in {res.n_iterations} iterations")
        value = res.cost_risk_m / (problem.cruise_speed_mps * SECONDS_PER_HOUR)
        return _result(problem, res.waypoints_xy_m, value, planner=self.name, params=p, t0=t0,
                       nodes=res.n_vertices, extras={"seed": seed, "iterations": res.n_iterations,
                                                     "ompl_cost_risk_m": res.cost_risk_m})


def replan_online(
    tree: RiskRRTX | DynamicRRTStar,
    problem: PlanningProblem,
    position_cell: tuple[float, float] | None = None,
    *,
    planner: str = "riskrrtx",
    params: Mapping[str, ParamValue] | None = None,
) -> PlanResult:
    """Online phase on ``problem``'s new risk map (Alg. 8 for riskRRT^X, prune-and-regrow for [62]).

    ``position_cell`` is the vehicle's ``(row, col)`` (float allowed), default the problem's start.
    The objective must be the one the tree was built with (``params["objective"]``).
    """
    prm: dict[str, ParamValue] = dict(params or {"objective": "risk_cost"})
    t0 = time.perf_counter()
    try:
        objective = str(prm.get("objective", "risk_cost"))
        grid, _ = objective_field(problem, objective)
        cell = problem.start_cell if position_cell is None else position_cell
        pos = problem.frame.cells_to_local_xy(np.array([cell], dtype=np.float64))[0]
        rc = risk_cost_grid(problem)
        if rc[problem.goal_cell] >= 1.0:
            raise GoalBlocked(problem.goal_cell)
        r, c = round(cell[0]), round(cell[1])
        if not (0 <= r < problem.shape[0] and 0 <= c < problem.shape[1]):
            raise OutsideMap("start", (r, c), problem.shape)
        if rc[r, c] >= 1.0:
            raise StartBlocked((r, c))
        path: TreePath = tree.online(pos, grid)
        if not math.isfinite(path.cost_casualties):
            raise NoPathFound("the repaired tree does not reach the vehicle position")
        return _result(problem, path.waypoints_xy_m, path.cost_casualties, planner=planner, params=prm, t0=t0,
                       nodes=path.n_nodes, extras={"tree": tree, "phase": "online"})
    except NavigationError as e:
        return failure_result(problem, e, planner=planner, params=prm, solve_time_s=time.perf_counter() - t0)

