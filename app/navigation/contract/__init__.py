"""The planning contract shared by every CloudNav planner (CONVENTIONS §3; thesis §4.2).

Modules: :mod:`.problem` (:class:`PlanningProblem`, its checks), :mod:`.normalisation` (the risk cost of
§4.3.1), :mod:`.polyline` (exact traversal of a path through the cells), :mod:`.result`
(:class:`PlanResult` and its metrics), :mod:`.planner` (the :class:`Planner` protocol).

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

from app.navigation.contract.normalisation import RiskNormalisation
from app.navigation.contract.planner import ParamValue, Planner
from app.navigation.contract.polyline import polyline_pieces
from app.navigation.contract.problem import PlanningProblem, check_endpoints, risk_cost_grid
from app.navigation.contract.result import (
    FloatArray,
    IntArray,
    PlanResult,
    RiskProfile,
    failure_result,
    raise_for_status,
    success_result,
)

__all__ = [
    "FloatArray",
    "IntArray",
    "ParamValue",
    "PlanResult",
    "Planner",
    "PlanningProblem",
    "RiskNormalisation",
    "RiskProfile",
    "check_endpoints",
    "failure_result",
    "polyline_pieces",
    "raise_for_status",
    "risk_cost_grid",
    "success_result",
]
