"""The planning contract for ground robots: a result in map-frame metres (after the drone contract).

The drone-centric :class:`app.navigation.contract.PlanningProblem` is a risk grid with cells, ELOS and
cruise speed; a ground robot plans on an occupancy grid in metres with a robot radius. So the planners of
this package return :class:`GroundPlanResult`, which keeps the contract's parts that apply: the
:class:`~app.navigation.exceptions.PlanStatus` enum, the typed failures (``StartBlocked``, ``GoalBlocked``,
``NoPathFound``, ``PlannerTimedOut``: :meth:`GroundPlanResult.raise_for_status` raises them), the planner
name and parameters, solve time, tree size, and path metrics (length, clearance).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.contract import ParamValue, raise_for_status
from app.navigation.crowd.occupancy import SearchSpace
from app.navigation.exceptions import NavigationError, PlanStatus

__all__ = ["GroundPlanResult", "ground_failure", "ground_success", "path_length_m"]

FloatArray = NDArray[np.float64]


def path_length_m(path_xy_m: NDArray[Any]) -> float:
    """Length of a polyline ``(N, 2)`` in metres (0 for fewer than two points).

    >>> path_length_m(np.array([[0.0, 0.0], [3.0, 4.0]])), path_length_m(np.zeros((0, 2)))
    (5.0, 0.0)
    """
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    return float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0


@dataclass(frozen=True, eq=False)
class GroundPlanResult:
    """What a ground-robot planner returns. On failure the path is empty and the metrics NaN.

    Attributes
    ----------
    status : PlanStatus
    planner : str
    params : mapping
    solve_time_s : float
    nodes : int
        Tree vertices of the last Informed-RRT*/RRT* solve (0 when no tree was grown).
    waypoints_xy_m : (N, 2) float
        Map frame metres, start first.
    length_m, min_clearance_m, mean_clearance_m : float
        Path length; min and mean clearance (m, to static and sensed obstacles, robot radius not
        subtracted) over the waypoints.
    message : str
    extras : mapping
        ``"exception"`` on failure; planner-specific data otherwise.
    """

    status: PlanStatus
    planner: str
    params: Mapping[str, ParamValue]
    solve_time_s: float
    nodes: int
    waypoints_xy_m: FloatArray
    length_m: float
    min_clearance_m: float
    mean_clearance_m: float
    message: str = ""
    extras: Mapping[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True iff a path was found."""
        return self.status is PlanStatus.SUCCESS

    def raise_for_status(self) -> GroundPlanResult:
        """Return self on success, else raise the typed exception of the status."""
        raise_for_status(self.status, self.extras, self.params, self.solve_time_s, self.message)
        return self


def ground_success(space: SearchSpace, path_xy_m: NDArray[Any], *, planner: str,
                   params: Mapping[str, ParamValue], solve_time_s: float, nodes: int,
                   message: str = "", extras: Mapping[str, Any] | None = None) -> GroundPlanResult:
    """A SUCCESS result with the metrics computed on ``space``."""
    p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
    cl = space.clearance_at(p) if len(p) else np.zeros(0)
    return GroundPlanResult(PlanStatus.SUCCESS, planner, dict(params), float(solve_time_s), int(nodes), p,
                            path_length_m(p), float(cl.min()) if len(cl) else math.nan,
                            float(cl.mean()) if len(cl) else math.nan, message, dict(extras or {}))


def ground_failure(error: NavigationError, *, planner: str, params: Mapping[str, ParamValue],
                   solve_time_s: float, nodes: int = 0,
                   extras: Mapping[str, Any] | None = None) -> GroundPlanResult:
    """A failed result carrying ``error`` (re-raised by :meth:`GroundPlanResult.raise_for_status`)."""
    ex = dict(extras or {})
    ex["exception"] = error
    nan = math.nan
    return GroundPlanResult(error.status, planner, dict(params), float(solve_time_s), int(nodes),
                            np.zeros((0, 2)), nan, nan, nan, str(error), ex)
