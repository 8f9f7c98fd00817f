"""RRT* through OMPL 2.0.1 with the time-integrated risk as the objective (baseline of Table 4.6).

``ompl.geometric.RRTstar`` plans in a 2-D ``RealVectorStateSpace`` (ENU metres, frame of
:mod:`app.navigation.risk_integral`). Known traps of the PyPI bindings and what is done:

* overriding ``StateCostIntegralObjective.stateCost`` is silently ignored, so the objective subclasses
  ``ob.OptimizationObjective`` and overrides ``motionCost`` with the compiled line integral (4.16);
* the default validity resolution (~1.4 % of the extent) lets edges cross thin obstacles, so a Python
  ``ob.MotionValidator`` checks each motion exactly by walking the cells it crosses (the same kernel);
* ``ou.RNG.setSeed`` only takes effect once per process, and ``solve()`` holds the GIL for its whole
  run: :func:`ompl_rrtstar_subprocess` runs each solve in a fresh ``spawn`` process with a timeout,
  which also makes the seed effective. :func:`ompl_rrtstar` solves in the calling process: a service
  must not call it from its event loop or its threads.

Costs inside OMPL are ``∫ r ds`` on the grid passed in; the caller divides by ``speed * 3600``.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou

from app.navigation.risk_integral import GridGeometry, _risk_m

__all__ = ["OmplRRTStarResult", "ompl_rrtstar", "ompl_rrtstar_subprocess"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class OmplRRTStarResult:
    """Outcome of one OMPL RRT* solve.

    Attributes
    ----------
    waypoints_xy_m : (k, 2) float array
        Start first, goal last; empty if no exact solution.
    cost_risk_m : float
        OMPL's path cost, ``∫ r ds`` on the grid given (``inf`` if no exact solution).
    exact : bool
        True if OMPL reached the goal.
    n_vertices : int
        Vertices of the RRT* tree at the end.
    n_iterations : int
        RRT* iterations run.
    solve_time_s : float
        Wall time of ``solve()``.
    seed : int
        Seed given to ``ou.RNG`` (honoured only at the first solve of a process).
    """

    waypoints_xy_m: FloatArray
    cost_risk_m: float
    exact: bool
    n_vertices: int
    n_iterations: int
    solve_time_s: float
    seed: int


class _CellWalkValidator(ob.MotionValidator):  # type: ignore[misc]
    """Exact motion check: the segment touches no forbidden cell (walks every cell it crosses)."""

    def __init__(self, space_info: Any, grid: FloatArray, geometry: GridGeometry) -> None:
        super().__init__(space_info)
        self._grid = grid
        self._g = (geometry.origin_x_m, geometry.origin_y_m, geometry.cell_m)

    def checkMotion(self, s1: Any, s2: Any) -> bool:
        ox, oy, cell = self._g
        return bool(math.isfinite(_risk_m(self._grid, ox, oy, cell, s1[0], s1[1], s2[0], s2[1])))


class _RiskObjective(ob.OptimizationObjective):  # type: ignore[misc]
    """∫ r ds of a motion (4.16) as ``motionCost`` (``stateCost`` overrides are ignored by the bindings)."""

    def __init__(self, space_info: Any, grid: FloatArray, geometry: GridGeometry) -> None:
        super().__init__(space_info)
        self._grid = grid
        self._g = (geometry.origin_x_m, geometry.origin_y_m, geometry.cell_m)

    def motionCost(self, s1: Any, s2: Any) -> Any:
        ox, oy, cell = self._g
        return ob.Cost(_risk_m(self._grid, ox, oy, cell, s1[0], s1[1], s2[0], s2[1]))


def ompl_rrtstar(
    risk: FloatArray,
    geometry: GridGeometry,
    start_xy_m: npt.ArrayLike,
    goal_xy_m: npt.ArrayLike,
    *,
    n_iterations: int,
    time_limit_s: float = math.inf,
    max_range_m: float = 30.0,
    seed: int = 1,
) -> OmplRRTStarResult:
    """Solve with ``og.RRTstar`` in this process (blocks the GIL; see the module docstring).

    Parameters
    ----------
    risk : (rows, cols) float array
        Field to integrate (non-finite = forbidden), frame of :mod:`app.navigation.risk_integral`.
    geometry : GridGeometry
    start_xy_m, goal_xy_m : (2,) array-like
        ENU metres, in valid cells.
    n_iterations : int
        RRT* iterations (Table 4.6 uses trees of 10,000 nodes).
    time_limit_s : float
        Wall-clock cap of ``solve()``.
    max_range_m : float
        ``RRTstar.setRange`` (δ).
    seed : int
        ``ou.RNG.setSeed`` (effective once per process).

    Returns
    -------
    OmplRRTStarResult
    """
    ou.setLogLevel(ou.LOG_WARN)
    try:
        ou.RNG.setSeed(int(seed))
    except Exception:  # pragma: no cover - OMPL warns/raises once the seed is fixed
        pass
    grid = np.ascontiguousarray(risk, dtype=np.float64)
    rows, cols = grid.shape
    ox, oy, cell = geometry.origin_x_m, geometry.origin_y_m, geometry.cell_m
    w_m, h_m = cols * cell, rows * cell
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    bounds.setLow(0, ox)
    bounds.setHigh(0, ox + w_m * (1 - 1e-12))
    bounds.setLow(1, oy)
    bounds.setHigh(1, oy + h_m * (1 - 1e-12))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)

    def state_valid(s: Any) -> bool:
        return bool(math.isfinite(_risk_m(grid, ox, oy, cell, s[0], s[1], s[0], s[1])))

    si.setStateValidityChecker(state_valid)
    validator = _CellWalkValidator(si, grid, geometry)
    si.setMotionValidator(validator)
    si.setStateValidityCheckingResolution(min(1.0, cell / max(w_m, h_m)))
    si.setup()
    start = si.allocState()
    goal = si.allocState()
    s = np.asarray(start_xy_m, dtype=np.float64)
    g = np.asarray(goal_xy_m, dtype=np.float64)
    start[0], start[1] = float(s[0]), float(s[1])
    goal[0], goal[1] = float(g[0]), float(g[1])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, 1e-9)
    objective = _RiskObjective(si, grid, geometry)
    pdef.setOptimizationObjective(objective)
    planner = og.RRTstar(si)
    planner.setRange(float(max_range_m))
    planner.setProblemDefinition(pdef)
    planner.setup()
    t_end = time.perf_counter() + time_limit_s
    limit = int(n_iterations)

    def stop() -> bool:
        return bool(planner.numIterations() >= limit or time.perf_counter() >= t_end)

    t0 = time.perf_counter()
    planner.solve(ob.PlannerTerminationCondition(stop))
    solve_s = time.perf_counter() - t0
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    n_vertices = int(pd.numVertices())
    exact = bool(pdef.hasExactSolution())
    if exact:
        path = pdef.getSolutionPath()
        pts = np.array([(path.getState(i)[0], path.getState(i)[1]) for i in range(path.getStateCount())])
        cost = float(path.cost(objective).value())
    else:
        pts = np.zeros((0, 2))
        cost = math.inf
    result = OmplRRTStarResult(pts, cost, exact, n_vertices, int(planner.numIterations()), solve_s, int(seed))
    # no si.freeState: the bindings own states from allocState (freeing them here double-frees)
    return result


def _worker(kwargs: dict[str, Any]) -> OmplRRTStarResult:
    return ompl_rrtstar(**kwargs)


def ompl_rrtstar_subprocess(
    risk: FloatArray,
    geometry: GridGeometry,
    start_xy_m: npt.ArrayLike,
    goal_xy_m: npt.ArrayLike,
    *,
    n_iterations: int,
    timeout_s: float,
    max_range_m: float = 30.0,
    seed: int = 1,
) -> OmplRRTStarResult | None:
    """:func:`ompl_rrtstar` in a fresh ``spawn`` process; ``None`` if it did not finish in ``timeout_s``.

    The child is terminated on timeout. Process start-up (importing numpy, numba and OMPL) is part of
    ``timeout_s``. The solve itself is also capped at ``timeout_s``.
    """
    kwargs: dict[str, Any] = {
        "risk": np.ascontiguousarray(risk, dtype=np.float64), "geometry": geometry,
        "start_xy_m": np.asarray(start_xy_m, dtype=np.float64),
        "goal_xy_m": np.asarray(goal_xy_m, dtype=np.float64),
        "n_iterations": int(n_iterations), "time_limit_s": float(timeout_s),
        "max_range_m": float(max_range_m), "seed": int(seed),
    }
    ctx = mp.get_context("spawn")
    pool = ctx.Pool(1)
    try:
        res: OmplRRTStarResult = pool.apply_async(_worker, (kwargs,)).get(timeout=timeout_s)
    except mp.TimeoutError:
        return None
    finally:
        pool.terminate()
        pool.join()
    return res
