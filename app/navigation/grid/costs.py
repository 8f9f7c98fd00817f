"""Costs and validity of cell paths and polylines on the r_c grid (cell units): the trapezoidal cost
(4.6)-(4.7) of a cell path and the exact line integral of r_c along straight segments.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import NDArray

__all__ = ["path_cost", "path_is_valid", "polyline_cost", "segment_cost"]


FloatArray = NDArray[np.float64]


def path_cost(rc: FloatArray, cells: NDArray[Any]) -> float:
    """Trapezoidal cost (4.6)-(4.7) of an 8-connected cell path, cell units; inf if a cell is forbidden.

    >>> path_cost(np.full((2, 2), 0.5), np.array([[0, 0], [1, 1]]))
    0.7071067811865476
    >>> path_cost(np.full((2, 2), 0.5), np.zeros((1, 2), dtype=int))
    0.0
    """
    C = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    r = rc[C[:, 0], C[:, 1]]
    if np.any(r >= 1.0):
        return math.inf
    if len(C) < 2:
        return 0.0
    d = np.hypot(*np.diff(C, axis=0).T.astype(np.float64))
    return float((0.5 * (r[:-1] + r[1:]) * d).sum())


def path_is_valid(rc: FloatArray, cells: NDArray[Any]) -> bool:
    """True iff the cell path is inside, passable, 8-connected step by step and never cuts a corner."""
    C = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(C) == 0:
        return False
    n_rows, n_cols = rc.shape
    if np.any(C < 0) or np.any(C[:, 0] >= n_rows) or np.any(C[:, 1] >= n_cols):
        return False
    if np.any(rc[C[:, 0], C[:, 1]] >= 1.0):
        return False
    D = np.diff(C, axis=0)
    if np.any(np.abs(D) > 1) or np.any(np.all(D == 0, axis=1)):
        return False
    diag = np.all(D != 0, axis=1)
    a = C[:-1][diag]
    b = C[1:][diag]
    return bool(np.all(rc[a[:, 0], b[:, 1]] < 1.0) and np.all(rc[b[:, 0], a[:, 1]] < 1.0))


@nb.njit(cache=True)
def _segment_cost_kernel(rc: Any, r0: float, c0: float, r1: float, c1: float) -> float:
    """Exact integral of the cell field r_c along a straight segment (cell units); inf if it touches a
    forbidden cell, leaves the map, or passes through a corner with a forbidden orthogonal cell."""
    n_rows, n_cols = rc.shape
    i = math.floor(r0 + 0.5)
    j = math.floor(c0 + 0.5)
    if i < 0 or i >= n_rows or j < 0 or j >= n_cols or rc[i, j] >= 1.0:
        return math.inf
    dr = r1 - r0
    dc = c1 - c0
    L = math.sqrt(dr * dr + dc * dc)
    if L == 0.0:
        return 0.0
    inf = math.inf
    if dr > 0:
        si, tmr, tdr = 1, (i + 0.5 - r0) / dr, 1.0 / dr
    elif dr < 0:
        si, tmr, tdr = -1, (i - 0.5 - r0) / dr, -1.0 / dr
    else:
        si, tmr, tdr = 0, inf, inf
    if dc > 0:
        sj, tmc, tdc = 1, (j + 0.5 - c0) / dc, 1.0 / dc
    elif dc < 0:
        sj, tmc, tdc = -1, (j - 0.5 - c0) / dc, -1.0 / dc
    else:
        sj, tmc, tdc = 0, inf, inf
    eps = 1e-12
    t = 0.0
    cost = 0.0
    while True:
        tn = min(tmr, tmc)
        if tn >= 1.0 - eps:
            cost += rc[i, j] * (1.0 - t) * L
            return float(cost)
        cost += rc[i, j] * (tn - t) * L
        t = tn
        if abs(tmr - tmc) <= eps:  # through a corner: both orthogonal cells must be passable
            if not (0 <= i + si < n_rows and 0 <= j + sj < n_cols):
                return inf
            if rc[i + si, j] >= 1.0 or rc[i, j + sj] >= 1.0:
                return inf
            i += si
            j += sj
            tmr += tdr
            tmc += tdc
        elif tmr < tmc:
            i += si
            tmr += tdr
        else:
            j += sj
            tmc += tdc
        if i < 0 or i >= n_rows or j < 0 or j >= n_cols or rc[i, j] >= 1.0:
            return inf


def segment_cost(rc: FloatArray, p0: NDArray[Any], p1: NDArray[Any]) -> float:
    """Cost (integral of r_c ds, cell units) of the straight segment p0 -> p1 (cell coordinates); inf if
    it is not flyable. Equal to (4.7) on a grid move.

    >>> segment_cost(np.full((1, 3), 0.5), np.array([0.0, 0.0]), np.array([0.0, 2.0]))
    1.0
    """
    rcc = np.ascontiguousarray(rc, dtype=np.float64)
    return float(_segment_cost_kernel(rcc, float(p0[0]), float(p0[1]), float(p1[0]), float(p1[1])))


def polyline_cost(rc: FloatArray, points: NDArray[Any]) -> float:
    """Sum of :func:`segment_cost` over a polyline (cell coordinates); inf if any piece is not flyable."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    rcc = np.ascontiguousarray(rc, dtype=np.float64)
    total = 0.0
    for a, b in itertools.pairwise(P):
        total += float(_segment_cost_kernel(rcc, a[0], a[1], b[0], b[1]))
    return total
