"""The planning problem (thesis §4.2): risk grid, start and goal cells, aircraft data, and its checks.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.contract.normalisation import RiskNormalisation
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    OutsideMap,
    StartBlocked,
)
from app.navigation.frame import GridFrame

__all__ = ["PlanningProblem", "check_endpoints", "risk_cost_grid"]


FloatArray = NDArray[np.float64]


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
