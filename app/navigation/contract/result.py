"""What every planner returns: :class:`PlanResult` with its metrics and risk profile, and the helpers that
fill it (success, failure) or raise the typed exception a failure stands for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.contract.planner import ParamValue
from app.navigation.contract.polyline import polyline_pieces
from app.navigation.contract.problem import PlanningProblem, risk_cost_grid
from app.navigation.exceptions import (
    NavigationError,
    NoPathFound,
    PlannerTimedOut,
    PlanStatus,
)

__all__ = ["PlanResult", "RiskProfile", "failure_result", "raise_for_status", "success_result"]


FloatArray = NDArray[np.float64]


IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class RiskProfile:
    """Risk along the path (Figs. 3.19, 3.22), one entry per piece of path inside one cell.

    ``distance_m[i]`` is where piece i starts (from the start), ``length_m[i]`` its length, ``cells[i]``
    its ``(row, col)``, ``risk_per_h[i]`` and ``risk_cost[i]`` the cell's values.
    """

    distance_m: FloatArray
    length_m: FloatArray
    risk_per_h: FloatArray
    risk_cost: FloatArray
    cells: IntArray


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What every planner returns. On failure the path fields are empty and metrics NaN.

    Attributes
    ----------
    status
        :class:`PlanStatus`; ``ok`` is ``status is SUCCESS``.
    waypoints_cells
        (N, 2) float cell coordinates ``(row, col)`` of the waypoints.
    waypoints_local_m
        (N, 2) local ENU metres, origin at the grid's south-west corner.
    waypoints_wgs84
        (N, 2) ``[lat_deg, lon_deg]`` if the problem had ``to_wgs84``, else ``None``.
    grid_path
        (K, 2) int cells of the 8-connected cell path a grid planner found (before smoothing), or None.
    length_m, flight_time_s
        Polyline length and ``length_m / cruise_speed_mps``.
    expected_casualties
        Integral of R dt along the flight (R per hour, dt in hours).
    mean_risk_per_h, max_risk_per_h
        Length-weighted mean and maximum of R over the cells the path crosses.
    elos_compliant
        ``max_risk_per_h < elos_per_h`` (a flyable cell is strictly below the ELOS).
    cost
        Thesis cost: integral of r_c ds in metres ((4.4), exact line integral of the cell field; equal to
        the trapezoidal sum (4.6)-(4.7) on 8-connected cell paths).
    mean_risk_cost
        ``cost / length_m``.
    """

    status: PlanStatus
    planner: str
    params: Mapping[str, ParamValue]
    map_version: str
    solve_time_s: float
    nodes: int
    waypoints_cells: FloatArray
    waypoints_local_m: FloatArray
    waypoints_wgs84: FloatArray | None
    grid_path: IntArray | None
    length_m: float
    flight_time_s: float
    expected_casualties: float
    mean_risk_per_h: float
    max_risk_per_h: float
    elos_compliant: bool
    cost: float
    mean_risk_cost: float
    risk_profile: RiskProfile | None
    message: str = ""
    extras: Mapping[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """True iff the planner found a path."""
        return self.status is PlanStatus.SUCCESS

    def raise_for_status(self) -> PlanResult:
        """Return self on success, else raise the typed exception of the status."""
        raise_for_status(self.status, self.extras, self.params, self.solve_time_s, self.message)
        return self


def raise_for_status(
    status: PlanStatus,
    extras: Mapping[str, Any],
    params: Mapping[str, Any],
    solve_time_s: float,
    message: str,
) -> None:
    """Raise the typed exception a failed result stands for (the one it carries, else by its status);
    nothing on success. Shared by every result type of the planning contract."""
    if status is PlanStatus.SUCCESS:
        return
    exc = extras.get("exception")
    if isinstance(exc, NavigationError):
        raise exc
    if status is PlanStatus.TIMEOUT:
        raise PlannerTimedOut(float(params.get("deadline_s") or 0.0), solve_time_s)
    raise NoPathFound(message or status.value)


def success_result(
    problem: PlanningProblem,
    waypoints_cells: NDArray[Any],
    *,
    planner: str,
    params: Mapping[str, ParamValue],
    solve_time_s: float,
    nodes: int,
    grid_path: NDArray[Any] | None = None,
    rc: FloatArray | None = None,
    message: str = "",
    extras: Mapping[str, Any] | None = None,
) -> PlanResult:
    """Fill a SUCCESS :class:`PlanResult` from waypoints in cell coordinates (computes every metric).

    >>> p = PlanningProblem(np.full((1, 3), 5e-7), 10.0, (0, 0), (0, 2), cruise_speed_mps=20.0)
    >>> r = success_result(p, np.array([[0.0, 0.0], [0.0, 2.0]]), planner="x", params={},
    ...                    solve_time_s=0.0, nodes=0)
    >>> r.length_m, r.flight_time_s, r.cost, r.elos_compliant
    (20.0, 1.0, 11.0, True)
    """
    W = np.asarray(waypoints_cells, dtype=np.float64).reshape(-1, 2)
    grid = risk_cost_grid(problem) if rc is None else rc
    cells, lengths = polyline_pieces(W)
    lengths_m = lengths * problem.cell_size_m
    R = problem.risk_per_h[cells[:, 0], cells[:, 1]] if len(cells) else np.zeros(0)
    rcs = grid[cells[:, 0], cells[:, 1]] if len(cells) else np.zeros(0)
    length_m = float(lengths_m.sum())
    cost = float((rcs * lengths_m).sum())
    dist = np.concatenate([[0.0], np.cumsum(lengths_m)[:-1]]) if len(cells) else np.zeros(0)
    # expected casualties: integral of R dt, dt = ds / v in hours
    exp_cas = float((np.maximum(R, 0.0) * lengths_m).sum() / problem.cruise_speed_mps / 3600.0)
    if length_m > 0:
        max_r = float(R.max())
        mean_r = min(float((R * lengths_m).sum() / length_m), max_r)  # no rounding above the max
        mean_rc = cost / length_m
    else:  # degenerate: start == goal
        i0, j0 = (round(W[0, 0]), round(W[0, 1])) if len(W) else (0, 0)
        mean_r = max_r = float(problem.risk_per_h[i0, j0]) if len(W) else float("nan")
        mean_rc = float(grid[i0, j0]) if len(W) else float("nan")
    local = problem.frame.cells_to_local_xy(W)
    wgs = None if problem.to_wgs84 is None else np.asarray(problem.to_wgs84(local), dtype=np.float64)
    return PlanResult(
        status=PlanStatus.SUCCESS,
        planner=planner,
        params=dict(params),
        map_version=problem.map_version,
        solve_time_s=float(solve_time_s),
        nodes=int(nodes),
        waypoints_cells=W,
        waypoints_local_m=local,
        waypoints_wgs84=wgs,
        grid_path=None if grid_path is None else np.asarray(grid_path, dtype=np.int64).reshape(-1, 2),
        length_m=length_m,
        flight_time_s=length_m / problem.cruise_speed_mps,
        expected_casualties=exp_cas,
        mean_risk_per_h=mean_r,
        max_risk_per_h=max_r,
        elos_compliant=bool(max_r < problem.elos_per_h and max_r >= 0.0),
        cost=cost,
        mean_risk_cost=mean_rc,
        risk_profile=RiskProfile(dist, lengths_m, R, rcs, cells),
        message=message,
        extras=dict(extras or {}),
    )


def failure_result(
    problem: PlanningProblem,
    error: NavigationError,
    *,
    planner: str,
    params: Mapping[str, ParamValue],
    solve_time_s: float,
    nodes: int = 0,
) -> PlanResult:
    """A failed :class:`PlanResult` carrying ``error`` (re-raised by :meth:`PlanResult.raise_for_status`)."""
    nan = float("nan")
    return PlanResult(
        status=error.status,
        planner=planner,
        params=dict(params),
        map_version=problem.map_version,
        solve_time_s=float(solve_time_s),
        nodes=int(nodes),
        waypoints_cells=np.zeros((0, 2)),
        waypoints_local_m=np.zeros((0, 2)),
        waypoints_wgs84=None,
        grid_path=None,
        length_m=nan,
        flight_time_s=nan,
        expected_casualties=nan,
        mean_risk_per_h=nan,
        max_risk_per_h=nan,
        elos_compliant=False,
        cost=nan,
        mean_risk_cost=nan,
        risk_profile=None,
        message=str(error),
        extras={"exception": error},
    )
