"""The planning contract shared by every CloudNav planner (CONVENTIONS §3; thesis §4.2).

Frames and units
----------------
* The grid of a problem is :attr:`PlanningProblem.frame`, a :class:`~app.navigation.frame.GridFrame`:
  ``risk_per_h[row, col]``, row 0 is the **northern** edge (image / GeoTIFF order), col 0 the western
  edge; cell coordinates are floats with cell centres at integers.
* Local metres: ENU, origin at the **south-west corner of the grid** (outer corner of cell
  ``(n_rows - 1, 0)``): ``x_east_m = (col + 0.5) * cell_size_m``,
  ``y_north_m = (n_rows - row - 0.5) * cell_size_m``.
* WGS84: not known here. A caller may give ``to_wgs84``: a callable taking an ``(N, 2)`` array of local
  ENU metres ``[x_east_m, y_north_m]`` and returning ``(N, 2)`` ``[lat_deg, lon_deg]`` (the plan service
  gives :meth:`GridFrame.local_xy_to_wgs84 <app.navigation.frame.GridFrame.local_xy_to_wgs84>` of the
  map's frame).
* Start and goal are **cells** ``(row, col)``; :meth:`PlanningProblem.from_local_m` builds a problem
  from local metres.

Risk cost
---------
``risk_per_h`` is the probability of a casualty per flight hour; ``-1`` (any negative value or NaN) marks
a forbidden cell. A cell is flyable iff ``0 <= R < ELOS``. The risk cost ``r_c`` of §4.3.1 lies in
``(0, 1]``, never 0; ``r_c = 1`` means not flyable. See :class:`RiskNormalisation`.

Examples
--------
>>> import numpy as np
>>> p = PlanningProblem(np.zeros((3, 4)), cell_size_m=5.0, start_cell=(2, 0), goal_cell=(0, 3))
>>> p.frame.cells_to_local_xy(np.array([[2.0, 0.0]])).tolist()
[[2.5, 2.5]]
>>> float(risk_cost_grid(p).max())
0.1
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal, Protocol, runtime_checkable

import numba as nb
import numpy as np
from numpy.typing import NDArray

from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NavigationError,
    NoPathFound,
    OutsideMap,
    PlannerTimedOut,
    PlanStatus,
    StartBlocked,
)
from app.navigation.frame import GridFrame

__all__ = [
    "ParamValue",
    "PlanResult",
    "Planner",
    "PlanningProblem",
    "RiskNormalisation",
    "RiskProfile",
    "check_endpoints",
    "failure_result",
    "polyline_pieces",
    "risk_cost_grid",
    "success_result",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
ParamValue = float | int | str | bool | None


# ---------------------------------------------------------------------------------------------------------
# risk cost normalisation (§4.3.1)
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _normalise_kernel(R: Any, out: Any, elos: float, r_min: float, log: bool, decades: float) -> None:
    """One pass over the grid: r_c in [r_min, 1), forbidden (NaN, < 0, >= ELOS) exactly 1."""
    top = np.nextafter(1.0, 0.0)  # a flyable cell never reaches 1 by rounding
    floor = elos * 10.0 ** (-decades)
    for i in range(R.size):
        r = R[i]
        if r >= 0.0 and r < elos:  # False for NaN
            frac = r / elos
            if log:
                frac = 0.0 if r <= floor else min(math.log10(r / floor) / decades, 1.0)
            out[i] = min(r_min + (1.0 - r_min) * frac, top)
        else:
            out[i] = 1.0


@dataclass(frozen=True)
class RiskNormalisation:
    """How the risk per hour R becomes the risk cost r_c in (0, 1] of §4.3.1.

    Flyable cells (``0 <= R < ELOS``) get

    * ``method="linear"`` (default): ``r_c = r_min + (1 - r_min) * R / ELOS``;
    * ``method="log"``: ``r_c = r_min + (1 - r_min) * clip(log10(R / R_floor) / decades, 0, 1)`` with
      ``R_floor = ELOS * 10**-decades`` (risk spans many decades in real maps; this spreads them).

    Forbidden cells (``R < 0``, NaN, ``R >= ELOS``) get ``r_c = 1``. ``r_min`` (default 0.1) is the cost
    of one metre over a risk-free cell relative to one metre at the ELOS: it sets the length/risk
    trade-off and keeps r_c > 0 ("we cannot say that no one will be involved in the crash").

    >>> RiskNormalisation().r_min
    0.1
    """

    method: Literal["linear", "log"] = "linear"
    r_min: float = 0.1
    decades: float = 4.0

    def __post_init__(self) -> None:
        if self.method not in ("linear", "log"):
            raise InvalidParameter("normalisation.method", f"must be 'linear' or 'log', got {self.method!r}")
        if not (0.0 < self.r_min < 1.0):
            raise InvalidParameter("normalisation.r_min", f"must be in (0, 1), got {self.r_min}")
        if not (self.decades > 0.0 and math.isfinite(self.decades)):
            raise InvalidParameter("normalisation.decades", f"must be > 0, got {self.decades}")

    def apply(self, risk_per_h: NDArray[Any], elos_per_h: float) -> FloatArray:
        """Return r_c (same shape as ``risk_per_h``), forbidden cells exactly 1.0.

        >>> RiskNormalisation().apply(np.array([0.0, 5e-7, 1e-6, -1.0]), 1e-6).tolist()
        [0.1, 0.55, 1.0, 1.0]
        """
        R = np.ascontiguousarray(risk_per_h, dtype=np.float64)
        out = np.empty_like(R)
        _normalise_kernel(
            R.reshape(-1), out.reshape(-1), float(elos_per_h), self.r_min, self.method == "log", self.decades
        )
        return out


# ---------------------------------------------------------------------------------------------------------
# the problem
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """A planning request (§4.2): risk grid, start and goal cells, aircraft data.

    Parameters
    ----------
    risk_per_h
        2-D array, casualties per flight hour per cell; ``-1`` (or any negative / NaN) = forbidden.
        Row 0 is north (module docstring). Copied and made read-only (a read-only float64 array is
        taken as it is: it is assumed to be nobody's to change).
    cell_size_m
        Side of a square cell, metres.
    start_cell, goal_cell
        ``(row, col)`` integer cells. They may lie outside the map: planners then report OUTSIDE_MAP.
    cruise_speed_mps
        Ground speed used for flight time and expected casualties.
    turn_radius_m
        Minimum turn radius for Dubins smoothing (§4.3.3); ``None`` = no smoothing.
    start_heading_rad, goal_heading_rad
        ENU headings (counter-clockwise from east), optional.
    elos_per_h
        Equivalent level of safety, casualties per flight hour (default 1e-6, §4.3.1).
    map_version
        Opaque version of the risk map, copied into every result.
    normalisation
        Risk-cost normalisation (:class:`RiskNormalisation`).
    to_wgs84
        Optional converter local ENU metres (N, 2) -> (N, 2) ``[lat_deg, lon_deg]``.
    """

    risk_per_h: FloatArray
    cell_size_m: float
    start_cell: tuple[int, int]
    goal_cell: tuple[int, int]
    cruise_speed_mps: float = 10.0
    turn_radius_m: float | None = None
    start_heading_rad: float | None = None
    goal_heading_rad: float | None = None
    elos_per_h: float = 1e-6
    map_version: str = "unversioned"
    normalisation: RiskNormalisation = field(default_factory=RiskNormalisation)
    to_wgs84: Callable[[FloatArray], FloatArray] | None = None

    def __post_init__(self) -> None:
        R = self.risk_per_h
        # a read-only float64 array already belongs to a problem (with_endpoints, with_risk): no copy
        if not (isinstance(R, np.ndarray) and R.dtype == np.float64 and not R.flags.writeable):
            R = np.array(R, dtype=np.float64, copy=True)
            R.setflags(write=False)
        if R.ndim != 2 or R.shape[0] < 1 or R.shape[1] < 1:
            raise InvalidParameter("risk_per_h", f"must be a non-empty 2-D array, got shape {R.shape}")
        object.__setattr__(self, "risk_per_h", R)
        for name in ("start_cell", "goal_cell"):
            v = getattr(self, name)
            if len(v) != 2:
                raise InvalidParameter(name, f"must be (row, col), got {v!r}")
            object.__setattr__(self, name, (int(v[0]), int(v[1])))
        if not (self.cell_size_m > 0 and math.isfinite(self.cell_size_m)):
            raise InvalidParameter("cell_size_m", f"must be > 0, got {self.cell_size_m}")
        if not (self.cruise_speed_mps > 0 and math.isfinite(self.cruise_speed_mps)):
            raise InvalidParameter("cruise_speed_mps", f"must be > 0, got {self.cruise_speed_mps}")
        tr = self.turn_radius_m
        if tr is not None and not (tr > 0 and math.isfinite(tr)):
            raise InvalidParameter("turn_radius_m", f"must be > 0 or None, got {self.turn_radius_m}")
        if not (self.elos_per_h > 0 and math.isfinite(self.elos_per_h)):
            raise InvalidParameter("elos_per_h", f"must be > 0, got {self.elos_per_h}")

    @property
    def shape(self) -> tuple[int, int]:
        """Grid shape ``(n_rows, n_cols)``."""
        return (int(self.risk_per_h.shape[0]), int(self.risk_per_h.shape[1]))

    @cached_property
    def frame(self) -> GridFrame:
        """The grid's frame: row 0 north, local ENU origin at the south-west corner (module docstring).

        >>> PlanningProblem(np.zeros((4, 4)), 2.0, (0, 0), (3, 3)).frame.cells_to_local_xy([[0, 0]]).tolist()
        [[1.0, 7.0]]
        """
        n_rows, n_cols = self.shape
        return GridFrame(n_rows, n_cols, float(self.cell_size_m), "north")

    @classmethod
    def from_local_m(
        cls,
        risk_per_h: NDArray[Any],
        cell_size_m: float,
        start_xy_m: tuple[float, float],
        goal_xy_m: tuple[float, float],
        **kwargs: Any,
    ) -> PlanningProblem:
        """Build a problem from start/goal in local ENU metres (snapped to the cell containing them).

        >>> p = PlanningProblem.from_local_m(np.zeros((4, 4)), 2.0, (1.0, 7.0), (7.9, 0.1))
        >>> p.start_cell, p.goal_cell
        ((0, 0), (3, 3))
        """
        R = np.asarray(risk_per_h, dtype=np.float64)
        if R.ndim != 2 or 0 in R.shape:
            raise InvalidParameter("risk_per_h", f"must be a non-empty 2-D array, got shape {R.shape}")
        frame = GridFrame(int(R.shape[0]), int(R.shape[1]), float(cell_size_m), "north")
        xy = np.array([start_xy_m, goal_xy_m], dtype=np.float64)
        rows, cols = frame.local_to_cell(xy[:, 0], xy[:, 1])
        return cls(R, cell_size_m, (int(rows[0]), int(cols[0])), (int(rows[1]), int(cols[1])), **kwargs)

    def with_risk(self, risk_per_h: NDArray[Any], map_version: str | None = None) -> PlanningProblem:
        """Same problem on a new risk map (for repairs)."""
        from dataclasses import replace

        return replace(
            self,
            risk_per_h=np.asarray(risk_per_h, dtype=np.float64),
            map_version=self.map_version if map_version is None else map_version,
        )

    def with_endpoints(self, start_cell: tuple[int, int], goal_cell: tuple[int, int]) -> PlanningProblem:
        """Same map and aircraft, other start and goal."""
        from dataclasses import replace

        return replace(self, start_cell=start_cell, goal_cell=goal_cell)


def risk_cost_grid(problem: PlanningProblem) -> FloatArray:
    """r_c grid of a problem (§4.3.1): in (0, 1], 1 = forbidden. Fresh writable array."""
    return problem.normalisation.apply(problem.risk_per_h, problem.elos_per_h)


def check_endpoints(problem: PlanningProblem, rc: FloatArray | None = None) -> None:
    """Raise :class:`OutsideMap`, :class:`StartBlocked` or :class:`GoalBlocked` when the endpoints are bad."""
    n_rows, n_cols = problem.shape
    for which, cell in (("start", problem.start_cell), ("goal", problem.goal_cell)):
        if not (0 <= cell[0] < n_rows and 0 <= cell[1] < n_cols):
            raise OutsideMap(which, cell, (n_rows, n_cols))
    grid = risk_cost_grid(problem) if rc is None else rc
    if grid[problem.start_cell] >= 1.0:
        raise StartBlocked(problem.start_cell)
    if grid[problem.goal_cell] >= 1.0:
        raise GoalBlocked(problem.goal_cell)


# ---------------------------------------------------------------------------------------------------------
# exact traversal of a polyline through the grid
# ---------------------------------------------------------------------------------------------------------
def polyline_pieces(points_cells: NDArray[Any]) -> tuple[IntArray, FloatArray]:
    """Cut a polyline (cell coordinates) at cell borders.

    Returns ``(cells (M, 2) int, lengths (M,) in cells)``: the piece of the polyline inside each cell, in
    order. Pieces of zero length (a line through a cell corner) are dropped. Exact, vectorised per segment.

    >>> cells, lengths = polyline_pieces(np.array([[0.0, 0.0], [0.0, 2.0]]))
    >>> cells.tolist(), lengths.tolist()
    ([[0, 0], [0, 1], [0, 2]], [0.5, 1.0, 0.5])
    >>> polyline_pieces(np.array([[1.0, 1.0]]))[0].shape
    (0, 2)
    """
    P = np.asarray(points_cells, dtype=np.float64).reshape(-1, 2)
    all_cells: list[IntArray] = []
    all_len: list[FloatArray] = []
    for i in range(len(P) - 1):
        p0, p1 = P[i], P[i + 1]
        d = p1 - p0
        seg_len = float(math.hypot(d[0], d[1]))
        if seg_len == 0.0:
            continue
        ts = [np.array([0.0, 1.0])]
        for ax in (0, 1):
            if d[ax] != 0.0:
                lo, hi = sorted((p0[ax], p1[ax]))
                ks = np.arange(math.ceil(lo - 0.5), math.floor(hi - 0.5) + 1, dtype=np.float64) + 0.5
                ks = ks[(ks > lo) & (ks < hi)]
                ts.append((ks - p0[ax]) / d[ax])
        t = np.unique(np.concatenate(ts))
        dt = np.diff(t)
        keep = dt * seg_len > 1e-12
        tm = 0.5 * (t[:-1] + t[1:])[keep]
        mid = p0[None, :] + tm[:, None] * d[None, :]
        all_cells.append(np.floor(mid + 0.5).astype(np.int64))
        all_len.append(dt[keep] * seg_len)
    if not all_cells:
        return np.zeros((0, 2), dtype=np.int64), np.zeros(0, dtype=np.float64)
    return np.concatenate(all_cells), np.concatenate(all_len)


# ---------------------------------------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------------------------------------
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


# ---------------------------------------------------------------------------------------------------------
# the planner protocol
# ---------------------------------------------------------------------------------------------------------
@runtime_checkable
class Planner(Protocol):
    """A planner (CONVENTIONS §3). Build one with :func:`app.navigation.registry.make_planner`.

    ``plan`` never raises for expected failures: it returns a :class:`PlanResult` whose ``status`` says
    what happened (``raise_for_status()`` turns it into the typed exception). ``deadline_s`` is a time
    budget in seconds from the call. Randomised planners get their ``rng`` at construction.
    """

    @property
    def name(self) -> str:
        """Registered name."""
        ...

    @property
    def randomised(self) -> bool:
        """True if results depend on the rng given at construction."""
        ...

    @property
    def params(self) -> Mapping[str, ParamValue]:
        """Validated parameters."""
        ...

    def plan(self, problem: PlanningProblem, deadline_s: float) -> PlanResult:
        """Solve ``problem`` within ``deadline_s`` seconds."""
        ...
