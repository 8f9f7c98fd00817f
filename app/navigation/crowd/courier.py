"""The Courier global planner (thesis §9.2.2): RRT* trading path length against clearance, Eq. (9.1).

``cost = delta_1 * length + delta_2 * clearance`` (9.1). The thesis does not write the clearance term out;
a cost is minimised, so here (as in OMPL's own length/clearance "balanced objective", which the thesis'
ROS/OMPL implementation most likely used) it is the line integral of the inverse clearance::

    c(a, b) = delta_1 * |b - a| + delta_2 * integral_a^b ds / (d(s) - r_robot + eps)       # (9.1)

with ``d(s)`` the distance (m) from the point to the nearest obstacle (static map, plus sensed obstacles
if the space has them), ``r_robot`` the robot radius and ``eps`` = 0.05 m. So a larger ``delta_2`` buys
clearance, a larger ``delta_1`` a shorter path. ``og.RRTstar`` minimises it through a ``motionCost``
override (the PyPI bindings ignore ``stateCost`` overrides), compiled with numba (sampled
every half cell); validity is the exact cell walk of :class:`SearchSpace`.

Same traps as :mod:`.informed` (GIL held in ``solve()``, seed honoured once per process).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from app.navigation.crowd.informed import _Counter, _Walk
from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.crowd.postprocess import interpolate
from app.navigation.crowd.result import GroundPlanResult, ground_failure, ground_success
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NoPathFound,
    PlannerTimedOut,
    StartBlocked,
)

__all__ = ["CourierParams", "clearance_field_m", "courier_cost", "courier_plan"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CourierParams:
    """Weights of (9.1) and RRT* settings."""

    delta_1: float = 1.0
    delta_2: float = 0.5
    eps_m: float = 0.05
    range_m: float = 3.0
    interp_step_m: float = 0.10

    def __post_init__(self) -> None:
        for name in ("delta_1", "delta_2"):
            v = getattr(self, name)
            if not (v >= 0.0 and math.isfinite(v)):
                raise InvalidParameter(name, f"must be >= 0, got {v}")
        if self.delta_1 == 0.0 and self.delta_2 == 0.0:
            raise InvalidParameter("delta_1", "delta_1 and delta_2 cannot both be 0")
        for name in ("eps_m", "range_m", "interp_step_m"):
            v = getattr(self, name)
            if not (v > 0.0 and math.isfinite(v)):
                raise InvalidParameter(name, f"must be > 0, got {v}")


def clearance_field_m(space: SearchSpace) -> FloatArray:
    """Distance (m) from each cell centre to the nearest obstacle: static map and sensed obstacles."""
    if len(space.obstacles_xy_m) == 0:
        return np.ascontiguousarray(space.static_clearance_m)
    blocked = space.blocked_static.copy()
    gx, gy = space.to_grid_cells(space.obstacles_xy_m)
    rows, cols = blocked.shape
    i, j = np.floor(gy).astype(int), np.floor(gx).astype(int)
    ok = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
    blocked[i[ok], j[ok]] = True
    return np.ascontiguousarray(distance_transform_edt(~blocked) * space.resolution_m, dtype=np.float64)


@nb.njit(cache=True)
def _motion_cost(field: Any, gx0: float, gy0: float, gx1: float, gy1: float, res: float, r_robot: float,
                 eps: float, d1: float, d2: float) -> float:
    """(9.1) of one straight motion, grid-aligned cell coordinates in, midpoint rule every half cell."""
    rows, cols = field.shape
    L_cells = math.hypot(gx1 - gx0, gy1 - gy0)
    n = max(1, int(math.ceil(2.0 * L_cells)))  # noqa: RUF046 (numba)
    ds = L_cells * res / n
    acc = 0.0
    for k in range(n):
        t = (k + 0.5) / n
        x = gx0 + t * (gx1 - gx0)
        y = gy0 + t * (gy1 - gy0)
        j = min(max(int(x), 0), cols - 1)
        i = min(max(int(y), 0), rows - 1)
        acc += 1.0 / (max(field[i, j] - r_robot, 0.0) + eps)
    return d1 * L_cells * res + d2 * acc * ds


def courier_cost(space: SearchSpace, path_xy_m: NDArray[Any], params: CourierParams = CourierParams(),
                 field_m: FloatArray | None = None) -> float:
    """(9.1) of a polyline (sum of its motions), map frame metres.

    >>> occ = np.zeros((10, 10), bool)
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> courier_cost(SearchSpace.from_map(G(), 0.1), np.array([[0.1, 0.5], [0.9, 0.5]]),
    ...              CourierParams(delta_2=0.0))
    0.8
    """
    f = clearance_field_m(space) if field_m is None else field_m
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    gx, gy = space.to_grid_cells(p)
    return float(sum(_motion_cost(f, gx[k], gy[k], gx[k + 1], gy[k + 1], space.resolution_m,
                                  space.robot_radius_m, params.eps_m, params.delta_1, params.delta_2)
                     for k in range(len(p) - 1)))


class _Objective(ob.OptimizationObjective):  # type: ignore[misc]
    """(9.1) as ``motionCost`` (the bindings ignore ``stateCost`` overrides)."""

    def __init__(self, si: Any, space: SearchSpace, field: FloatArray, params: CourierParams) -> None:
        super().__init__(si)
        self._f = field
        self._to_cells = space.frame.grid_cells_fn()
        self._g = (space.resolution_m, space.robot_radius_m, params.eps_m, params.delta_1, params.delta_2)

    def motionCost(self, s1: Any, s2: Any) -> Any:
        res, rr, eps, d1, d2 = self._g
        return ob.Cost(_motion_cost(self._f, *self._to_cells(s1[0], s1[1]), *self._to_cells(s2[0], s2[1]),
                                    res, rr, eps, d1, d2))


def courier_plan(space: SearchSpace, start_xy_m: NDArray[Any] | tuple[float, float],
                 goal_xy_m: NDArray[Any] | tuple[float, float], *, time_budget_s: float,
                 params: CourierParams = CourierParams(), rng: np.random.Generator | None = None,
                 iterations: int | None = None) -> GroundPlanResult:
    """Plan the Courier's global path with ``og.RRTstar`` minimising (9.1) for ``time_budget_s``.

    The budget counts the search only: the compiled cost and validity functions are run once before the
    clock starts (their first call in a process compiles them, which can take longer than the budget).
    With ``iterations`` the budget is counted in RRT* iterations instead, so the outcome does not depend
    on how busy the machine is (tests, benchmarks); ``time_budget_s`` is then only recorded.

    Returns a :class:`GroundPlanResult` (states every ``interp_step_m``; ``extras["cost"]`` is (9.1)).
    Failures are typed: ``StartBlocked``, ``GoalBlocked``, ``PlannerTimedOut`` (no path in the budget),
    ``InvalidParameter`` (``time_budget_s`` or ``iterations`` not > 0). ``rng`` seeds OMPL (honoured once
    per process).
    """
    if not time_budget_s > 0.0:
        raise InvalidParameter("time_budget_s", f"must be > 0, got {time_budget_s}")
    if iterations is not None and iterations < 1:
        raise InvalidParameter("iterations", f"must be >= 1, got {iterations}")
    t0 = time.perf_counter()
    prm: dict[str, float] = {"delta_1": params.delta_1, "delta_2": params.delta_2,
                             "deadline_s": float(time_budget_s)}
    if iterations is not None:
        prm["iterations"] = float(iterations)
    name = "courier_rrtstar"
    s = np.asarray(start_xy_m, dtype=np.float64).reshape(2)
    g = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    ok = space.states_valid(np.stack([s, g]))
    cells = [(math.floor(y), math.floor(x)) for x, y in zip(*space.to_grid_cells(np.stack([s, g])),
                                                                strict=True)]
    if not ok[0]:
        return ground_failure(StartBlocked(cells[0]), planner=name, params=prm, solve_time_s=0.0)
    if not ok[1]:
        return ground_failure(GoalBlocked(cells[1]), planner=name, params=prm, solve_time_s=0.0)
    ou.setLogLevel(ou.LOG_ERROR)
    if rng is not None:
        try:
            ou.RNG.setSeed(int(rng.integers(1, 2**31 - 1)))
        except Exception:  # pragma: no cover
            pass
    field = clearance_field_m(space)
    x0, y0, x1, y1 = space.free_bounds_m()
    st = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0, min(x0, s[0], g[0]))
    b.setHigh(0, max(x1, s[0], g[0]))
    b.setLow(1, min(y0, s[1], g[1]))
    b.setHigh(1, max(y1, s[1], g[1]))
    st.setBounds(b)
    si = ob.SpaceInformation(st)
    state_ok = space.state_fn()
    si.setStateValidityChecker(lambda q: state_ok(q[0], q[1]))
    si.setMotionValidator(_Walk(si, space.motion_fn()))
    si.setup()
    a_st = si.allocState()
    g_st = si.allocState()
    a_st[0], a_st[1] = float(s[0]), float(s[1])
    g_st[0], g_st[1] = float(g[0]), float(g[1])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(a_st, g_st, 1e-6)
    obj = _Objective(si, space, field, params)
    pdef.setOptimizationObjective(obj)
    planner = og.RRTstar(si)
    planner.setRange(params.range_m)
    planner.setProblemDefinition(pdef)
    planner.setup()
    # compile (or load from numba's cache) before the budget starts
    _motion_cost(field, 0.0, 0.0, 0.5, 0.5, space.resolution_m, space.robot_radius_m, params.eps_m,
                 params.delta_1, params.delta_2)
    space.motion_fn()(float(s[0]), float(s[1]), float(s[0]), float(s[1]))
    state_ok(float(s[0]), float(s[1]))
    t_solve = time.perf_counter()
    if iterations is None:
        planner.solve(ob.timedPlannerTerminationCondition(float(time_budget_s)))
    else:
        count = _Counter()
        count.limit = iterations
        planner.solve(ob.PlannerTerminationCondition(count))
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    nodes = int(pd.numVertices())
    if not pdef.hasExactSolution():
        cs = space.states_valid(np.stack([s, g]))
        err = PlannerTimedOut(time_budget_s, time.perf_counter() - t_solve) if cs.all() else NoPathFound()
        return ground_failure(err, planner=name, params=prm, solve_time_s=time.perf_counter() - t0,
                              nodes=nodes)
    path = pdef.getSolutionPath()
    pts = np.array([(path.getState(i)[0], path.getState(i)[1]) for i in range(path.getStateCount())])
    cost = float(path.cost(obj).value())
    dense = interpolate(pts, params.interp_step_m, space)  # chords never cut a corner
    return ground_success(space, dense, planner=name, params=prm, solve_time_s=time.perf_counter() - t0,
                          nodes=nodes, extras={"cost": cost, "waypoints_xy_m": pts})
