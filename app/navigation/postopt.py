"""Post-optimisation of a grid path by line-of-sight shortcuts (§4.3.1, Alg. 2, Fig. 4.3).

From an anchor ``x_j`` the procedure tries ``LOS(x_j, x_k)`` for ``k = j + 2, j + 3, ...`` and keeps the
furthest ``x_k`` whose straight segment is flyable and costs no more than the path it replaces (line 5 of
Alg. 2); the first failure ends the extension (line 10) and the anchor moves to the kept ``x_k``.

Differences from the thesis, on purpose:

* the cost of a segment is the *exact* integral of the r_c cell field along it (Amanatides-Woo
  traversal), the limit of the thesis' interpolation "with a step comparable with the grid resolution";
  on grid moves it equals the trapezoidal cost (4.7), so old and new costs are measured alike;
* a segment is flyable iff every cell it crosses is passable and, where it passes exactly through a
  cell corner, both orthogonal cells are passable (the corner rule of the grid);
* the anchor moves to the kept waypoint rather than to an interpolated node, so no extra nodes appear.

Hence the result never costs more than the input (up to a relative 1e-12 allowed so that collinear runs
are merged despite rounding) and never enters a forbidden cell.
"""

from __future__ import annotations

from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

from app.navigation.grid.costs import _segment_cost_kernel

__all__ = ["post_optimise", "simplify_collinear"]

FloatArray = NDArray[np.float64]

_REL_TOL = 1e-12


@nb.njit(cache=True)
def _postopt_kernel(rc: Any, P: Any, rel_tol: float) -> Any:
    n = P.shape[0]
    cum = np.zeros(n)
    for i in range(n - 1):
        cum[i + 1] = cum[i] + _segment_cost_kernel(rc, P[i, 0], P[i, 1], P[i + 1, 0], P[i + 1, 1])
    keep = np.empty(n, dtype=np.int64)
    keep[0] = 0
    m = 1
    a = 0
    while a < n - 1:
        best = a + 1
        k = a + 2
        while k < n:
            old = cum[k] - cum[a]
            c = _segment_cost_kernel(rc, P[a, 0], P[a, 1], P[k, 0], P[k, 1])  # LOS(x_j, x_k)
            if c <= old + rel_tol * abs(old):  # Alg. 2, line 5
                best = k
                k += 1
            else:
                break
        keep[m] = best
        m += 1
        a = best
    return keep[:m]


def post_optimise(rc: FloatArray, points_cells: NDArray[Any]) -> FloatArray:
    """Shorten a path by line-of-sight shortcuts that do not raise its cost (Alg. 2).

    Parameters
    ----------
    rc
        Risk-cost grid (``>= 1`` forbidden).
    points_cells
        (N, 2) waypoints in cell coordinates (a grid path, or any flyable polyline).

    Returns
    -------
    (M, 2) float waypoints, a subsequence of the input with the same first and last point.

    Examples
    --------
    >>> rc = np.full((3, 5), 0.5)
    >>> post_optimise(rc, np.array([[0, 0], [0, 1], [1, 2], [2, 3], [2, 4]])).tolist()
    [[0.0, 0.0], [2.0, 4.0]]
    >>> post_optimise(rc, np.zeros((1, 2))).tolist()
    [[0.0, 0.0]]
    """
    P = np.ascontiguousarray(np.asarray(points_cells, dtype=np.float64).reshape(-1, 2))
    if len(P) <= 2:
        return P.copy()
    keep = _postopt_kernel(np.ascontiguousarray(rc, dtype=np.float64), P, _REL_TOL)
    out: FloatArray = P[keep]
    return out


def simplify_collinear(cells: NDArray[Any]) -> FloatArray:
    """Drop the interior points of straight runs of a cell path (same cost, same cells).

    >>> simplify_collinear(np.array([[0, 0], [0, 1], [0, 2], [1, 3]])).tolist()
    [[0.0, 0.0], [0.0, 2.0], [1.0, 3.0]]
    """
    C = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
    if len(C) <= 2:
        return C.copy()
    d = np.diff(C, axis=0)
    turn = np.any(d[1:] != d[:-1], axis=1)
    keep = np.concatenate([[True], turn, [True]])
    out: FloatArray = C[keep]
    return out
