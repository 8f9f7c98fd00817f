"""Informed-RRT* (Gammell et al. [68], thesis §7.2, (7.1)-(7.3)) through OMPL, on a :class:`SearchSpace`.

Geometric, 2-D ``RealVectorStateSpace`` in map-frame metres, path-length objective (the informed ellipse
(7.3) needs the length objective: InformedRRT* gains nothing with a custom one). The
sampling box is the bounding box of the statically free cells. Validity: a state checker and a motion
validator that walk the cells exactly (:mod:`.occupancy`), never OMPL's sampled resolution.

Traps of the PyPI bindings and what is done here: ``solve()`` holds the GIL (a service runs the
planner loop in a worker process, not in its event loop); ``ou.RNG.setSeed`` only takes effect once per
process, so ``seed`` is honoured at the first solve of a process only and runs are otherwise
randomised by OMPL's own generator (tests judge success over runs); states from ``si.allocState()`` are
never freed by hand.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import ompl.base as ob
import ompl.geometric as og
import ompl.util as ou
from numpy.typing import NDArray

from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.exceptions import InvalidParameter

__all__ = ["InformedResult", "informed_rrtstar"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class InformedResult:
    """Outcome of one Informed-RRT* solve.

    Attributes
    ----------
    waypoints_xy_m : (k, 2) float
        Start first, goal last (map frame); empty if no exact solution was found.
    length_m : float
        Path length (``inf`` without a solution).
    exact : bool
        True if the goal was reached.
    n_vertices : int
        Vertices of the tree (``BestTrajectory`` is read from it, Alg. 9 line 10).
    solve_time_s : float
        Wall time spent in ``solve()``.
    """

    waypoints_xy_m: FloatArray
    length_m: float
    exact: bool
    n_vertices: int
    solve_time_s: float


class _Walk(ob.MotionValidator):  # type: ignore[misc]
    """Exact motion check by cell walk (OMPL's sampled resolution steps over thin obstacles)."""

    def __init__(self, si: Any, fn: Any) -> None:
        super().__init__(si)
        self._fn = fn

    def checkMotion(self, s1: Any, s2: Any) -> bool:
        return bool(self._fn(s1[0], s1[1], s2[0], s2[1]))


class _Counter:
    """A termination condition that stops after ``limit`` evaluations (OMPL's RRT* evaluates it once per
    iteration), counted over every ``solve()`` of one planner."""

    def __init__(self) -> None:
        self.calls = 0
        self.limit = 0

    def __call__(self) -> bool:
        self.calls += 1
        return self.calls > self.limit


def informed_rrtstar(space: SearchSpace, start_xy_m: NDArray[Any] | tuple[float, float],
                     goal_xy_m: NDArray[Any] | tuple[float, float], *, time_budget_s: float,
                     max_time_s: float | None = None, range_m: float = 3.0, goal_bias: float = 0.05,
                     seed: int | None = None, bounds_m: tuple[float, float, float, float] | None = None,
                     iterations: int | None = None, max_iterations: int | None = None) -> InformedResult:
    """Plan with ``og.InformedRRTstar``: optimise for ``time_budget_s``; if no exact solution yet, keep
    growing the same tree until one is found or ``max_time_s`` (default = the budget) has passed.

    With ``iterations`` the budget is counted in planner iterations instead (``max_iterations``, default
    the same, caps the search while no solution exists): the outcome then does not depend on how busy
    the machine is (repeatable tests and benchmarks), at the price of a solve time that does.

    Parameters
    ----------
    space : SearchSpace
        Validity (static map + sensed obstacles, robot radius as tolerance).
    start_xy_m, goal_xy_m : (2,)
        Map frame metres. Both must be valid states (the caller checks; see :class:`DynamicPlanner`).
    time_budget_s : float
        Optimisation time.
    max_time_s : float, optional
        Hard cap when no solution has been found at the budget.
    range_m : float
        Steering range of the tree (``setRange``).
    goal_bias : float
        Probability of sampling the goal.
    iterations, max_iterations : int, optional
        Iteration budget and cap replacing the time budget and cap (both > 0).
    seed : int, optional
        ``ou.RNG.setSeed`` (effective at the first solve of a process only; see module docstring).
    bounds_m : (x_min, y_min, x_max, y_max), optional
        Sampling box; default :meth:`SearchSpace.free_bounds_m`.

    Returns
    -------
    InformedResult
        ``exact`` False (and no waypoints) when nothing reached the goal in time.

    Examples
    --------
    >>> occ = np.zeros((40, 40), bool)
    >>> class G:
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> r = informed_rrtstar(SearchSpace.from_map(G(), 0.2), (0.5, 0.5), (3.5, 3.5), time_budget_s=0.02,
    ...                      max_time_s=2.0)
    >>> r.exact, bool(abs(r.length_m - 3.0 * 2 ** 0.5) < 0.2)
    (True, True)
    """
    if not time_budget_s > 0.0:
        raise InvalidParameter("time_budget_s", f"must be > 0, got {time_budget_s}")
    if not range_m > 0.0:
        raise InvalidParameter("range_m", f"must be > 0, got {range_m}")
    for name, n in (("iterations", iterations), ("max_iterations", max_iterations)):
        if n is not None and n < 1:
            raise InvalidParameter(name, f"must be >= 1, got {n}")
    if seed is not None:
        ou.setLogLevel(ou.LOG_NONE)  # after the first solve OMPL logs that the seed comes too late
        try:
            ou.RNG.setSeed(int(seed))
        except Exception:  # pragma: no cover - OMPL refuses once its generators exist
            pass
    ou.setLogLevel(ou.LOG_ERROR)
    x0, y0, x1, y1 = space.free_bounds_m() if bounds_m is None else bounds_m
    s = np.asarray(start_xy_m, dtype=np.float64).reshape(2)
    g = np.asarray(goal_xy_m, dtype=np.float64).reshape(2)
    x0, x1 = min(x0, s[0], g[0]), max(x1, s[0], g[0])
    y0, y1 = min(y0, s[1], g[1]), max(y1, s[1], g[1])
    st = ob.RealVectorStateSpace(2)
    b = ob.RealVectorBounds(2)
    b.setLow(0, x0)
    b.setHigh(0, x1)
    b.setLow(1, y0)
    b.setHigh(1, y1)
    st.setBounds(b)
    si = ob.SpaceInformation(st)
    state_ok = space.state_fn()
    si.setStateValidityChecker(lambda q: state_ok(q[0], q[1]))
    si.setMotionValidator(_Walk(si, space.motion_fn()))
    si.setStateValidityCheckingResolution(min(1.0, space.resolution_m / max(x1 - x0, y1 - y0)))
    si.setup()
    start = si.allocState()
    goal = si.allocState()
    start[0], start[1] = float(s[0]), float(s[1])
    goal[0], goal[1] = float(g[0]), float(g[1])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, 1e-6)
    objective = ob.PathLengthOptimizationObjective(si)
    pdef.setOptimizationObjective(objective)
    planner = og.InformedRRTstar(si)
    planner.setRange(float(range_m))
    planner.setGoalBias(float(goal_bias))
    planner.setProblemDefinition(pdef)
    planner.setup()
    # the validity functions compile at their first call in a process: not inside the budget
    state_ok(float(s[0]), float(s[1]))
    space.motion_fn()(float(s[0]), float(s[1]), float(s[0]), float(s[1]))
    t0 = time.perf_counter()
    if iterations is None:
        planner.solve(ob.timedPlannerTerminationCondition(float(time_budget_s)))
        cap = time_budget_s if max_time_s is None else max_time_s
        while not pdef.hasExactSolution() and time.perf_counter() - t0 < cap:
            left = cap - (time.perf_counter() - t0)
            planner.solve(ob.timedPlannerTerminationCondition(float(min(left, 0.02))))
    else:
        count = _Counter()
        count.limit = iterations
        planner.solve(ob.PlannerTerminationCondition(count))
        cap_n = iterations if max_iterations is None else max(iterations, max_iterations)
        while not pdef.hasExactSolution() and count.calls < cap_n:
            count.limit = min(cap_n, count.calls + 200)
            planner.solve(ob.PlannerTerminationCondition(count))
    solve_s = time.perf_counter() - t0
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    n_vertices = int(pd.numVertices())
    if pdef.hasExactSolution():
        path = pdef.getSolutionPath()
        pts = np.array([(path.getState(i)[0], path.getState(i)[1]) for i in range(path.getStateCount())])
        length = float(np.hypot(*np.diff(pts, axis=0).T).sum()) if len(pts) > 1 else 0.0
        return InformedResult(pts, length, True, n_vertices, solve_s)
    return InformedResult(np.zeros((0, 2)), math.inf, False, n_vertices, solve_s)
