"""Line integral of a gridded risk field along straight segments (thesis §4.4.1, Eqs. 4.16-4.17).

The risk map is a 2-D array ``risk_per_h[row, col]`` of casualties per flight hour, piecewise constant
over square cells of side ``cell_m``. Frame: local ENU metres; column ``col`` covers
``x_m in [origin_x_m + col*cell_m, origin_x_m + (col+1)*cell_m)`` and row ``row`` covers
``y_m in [origin_y_m + row*cell_m, ...)`` (row index grows with y, northwards). A cell whose value is
not finite (``inf`` or ``nan``) is forbidden (no-fly zone or obstacle); so is everything outside the grid.

The motion cost of riskRRT^X is the time integral of the risk (4.16)::

    c(a, b) = ∫_{t_a}^{t_b} r(x(t)) dt = (1 / v) ∫_a^b r(s) ds

The thesis approximates it with one trapezoid between the two nodes (4.17). Edges here are up to
30 m long on 5 m cells, so a single trapezoid misses the cells in between; instead the segment is cut
at every cell boundary it crosses (Amanatides-Woo traversal) and (4.17) is applied on each piece, where
the risk is constant: the result is the *exact* integral of the piecewise-constant field.

Kernels are compiled with numba; :func:`segment_risk_integral_sampled` is the plain numpy reference
(fine midpoint sampling) kept as the test oracle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from app.navigation.exceptions import InvalidParameter
from app.navigation.frame import GridFrame

__all__ = [
    "SECONDS_PER_HOUR",
    "GridGeometry",
    "path_risk_integral",
    "path_time_integrated_risk",
    "segment_risk_integral",
    "segment_risk_integral_sampled",
    "segments_risk_integral",
]

SECONDS_PER_HOUR = 3600.0

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class GridGeometry:
    """The compiled kernels' view of a :class:`~app.navigation.frame.GridFrame` with row 0 at the south
    and no rotation: the three floats they take (the grid's shape is the array's).

    Parameters
    ----------
    origin_x_m, origin_y_m : float
        ENU coordinates of the outer corner of cell (row 0, col 0), the grid's south-west corner.
    cell_m : float
        Side of a square cell, metres.

    Examples
    --------
    >>> GridGeometry.from_frame(GridFrame(3, 4, 5.0, "south"))
    GridGeometry(origin_x_m=0.0, origin_y_m=0.0, cell_m=5.0)
    >>> GridGeometry.from_frame(GridFrame(3, 4, 5.0, "north"))   # degenerate: rows counted from the north
    Traceback (most recent call last):
    ...
    app.navigation.exceptions.InvalidParameter: invalid parameter 'frame': the kernels need row0='south'...
    """

    origin_x_m: float
    origin_y_m: float
    cell_m: float

    @classmethod
    def from_frame(cls, frame: GridFrame) -> GridGeometry:
        """The kernels' placement of ``frame`` (which must index rows from the south, unrotated)."""
        if frame.row0 != "south" or frame.yaw_rad != 0.0:
            raise InvalidParameter("frame", f"the kernels need row0='south' and yaw_rad=0, got "
                                            f"row0={frame.row0!r}, yaw_rad={frame.yaw_rad!r}")
        return cls(float(frame.origin_x_m), float(frame.origin_y_m), float(frame.cell_size_m))


@njit(cache=True)
def _risk_m(
    risk: FloatArray, ox: float, oy: float, cell: float, ax: float, ay: float, bx: float, by: float
) -> float:  # pragma: no cover - compiled
    """∫ r ds along [a, b] in (risk unit) x metres; inf if the segment touches a forbidden cell."""
    nrow, ncol = risk.shape
    gx0 = (ax - ox) / cell
    gy0 = (ay - oy) / cell
    gx1 = (bx - ox) / cell
    gy1 = (by - oy) / cell
    j = math.floor(gx0)
    i = math.floor(gy0)
    if i < 0 or j < 0 or i >= nrow or j >= ncol:
        return math.inf
    j_end = math.floor(gx1)
    i_end = math.floor(gy1)
    if i_end < 0 or j_end < 0 or i_end >= nrow or j_end >= ncol:
        return math.inf
    length_m = math.hypot(bx - ax, by - ay)
    if length_m == 0.0:
        return 0.0 if math.isfinite(risk[i, j]) else math.inf
    dx = gx1 - gx0
    dy = gy1 - gy0
    step_j = 1 if dx > 0 else -1
    step_i = 1 if dy > 0 else -1
    if dx > 0:
        t_max_x = ((j + 1) - gx0) / dx
        t_delta_x = 1.0 / dx
    elif dx < 0:
        t_max_x = (gx0 - j) / (-dx)
        t_delta_x = -1.0 / dx
    else:
        t_max_x = math.inf
        t_delta_x = math.inf
    if dy > 0:
        t_max_y = ((i + 1) - gy0) / dy
        t_delta_y = 1.0 / dy
    elif dy < 0:
        t_max_y = (gy0 - i) / (-dy)
        t_delta_y = -1.0 / dy
    else:
        t_max_y = math.inf
        t_delta_y = math.inf
    t = 0.0
    acc = 0.0
    max_steps = abs(j_end - j) + abs(i_end - i) + 4
    for _ in range(max_steps):
        r = risk[i, j]
        if not math.isfinite(r):
            return math.inf
        t_next = min(t_max_x, t_max_y, 1.0)
        if t_next >= 1.0 - 1e-12:  # last piece (a rounding sliver past the end point is not a crossing)
            acc += r * (1.0 - t)
            break
        acc += r * (t_next - t)  # (4.17) on a piece of constant risk
        t = t_next
        if t_max_x < t_max_y:
            j += step_j
            t_max_x += t_delta_x
        elif t_max_y < t_max_x:
            i += step_i
            t_max_y += t_delta_y
        else:
            # exact corner crossing: the two orthogonal neighbours are touched too (no corner cutting)
            jj = j + step_j
            ii = i + step_i
            if 0 <= jj < ncol and not math.isfinite(risk[i, jj]):
                return math.inf
            if 0 <= ii < nrow and not math.isfinite(risk[ii, j]):
                return math.inf
            i = ii
            j = jj
            t_max_x += t_delta_x
            t_max_y += t_delta_y
        if i < 0 or j < 0 or i >= nrow or j >= ncol:
            return math.inf
    return acc * length_m


@njit(cache=True)
def _risk_m_batch(
    risk: FloatArray, ox: float, oy: float, cell: float, a: FloatArray, b: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    n = a.shape[0]
    out = np.empty(n)
    for k in range(n):
        out[k] = _risk_m(risk, ox, oy, cell, a[k, 0], a[k, 1], b[k, 0], b[k, 1])
    return out


def segment_risk_integral(
    risk_per_h: FloatArray, geometry: GridGeometry, a_xy_m: npt.ArrayLike, b_xy_m: npt.ArrayLike
) -> float:
    """Integral of the risk along the segment [a, b] over distance, ``∫ r ds`` (risk_per_h x m).

    Divide by ``speed_mps * 3600`` to get the time integral of (4.16), i.e. expected casualties.

    Parameters
    ----------
    risk_per_h : (rows, cols) float array
        Risk per flight hour; non-finite cells are forbidden.
    geometry : GridGeometry
        Placement of the grid.
    a_xy_m, b_xy_m : (2,) array-like
        Segment end points, ENU metres.

    Returns
    -------
    float
        ``∫ r ds``; ``inf`` if the segment leaves the grid or touches a forbidden cell.

    Examples
    --------
    >>> import numpy as np
    >>> g = GridGeometry(0.0, 0.0, 1.0)
    >>> segment_risk_integral(np.full((2, 2), 2.0), g, (0.5, 0.5), (1.5, 0.5))
    2.0
    >>> segment_risk_integral(np.full((2, 2), 2.0), g, (0.5, 0.5), (0.5, 0.5))  # empty segment
    0.0
    """
    a = np.asarray(a_xy_m, dtype=np.float64)
    b = np.asarray(b_xy_m, dtype=np.float64)
    risk = np.ascontiguousarray(risk_per_h, dtype=np.float64)
    return float(
        _risk_m(
            risk, geometry.origin_x_m, geometry.origin_y_m, geometry.cell_m, a[0], a[1], b[0], b[1]
        )
    )


def segments_risk_integral(
    risk_per_h: FloatArray, geometry: GridGeometry, a_xy_m: FloatArray, b_xy_m: FloatArray
) -> FloatArray:
    """Vectorised :func:`segment_risk_integral` over ``(n, 2)`` arrays of end points.

    Examples
    --------
    >>> import numpy as np
    >>> g = GridGeometry(0.0, 0.0, 1.0)
    >>> segments_risk_integral(np.ones((2, 2)), g, np.zeros((0, 2)), np.zeros((0, 2))).shape
    (0,)
    """
    a = np.ascontiguousarray(a_xy_m, dtype=np.float64).reshape(-1, 2)
    b = np.ascontiguousarray(b_xy_m, dtype=np.float64).reshape(-1, 2)
    if a.shape != b.shape:
        raise ValueError(f"end point arrays differ in shape: {a.shape} vs {b.shape}")
    risk = np.ascontiguousarray(risk_per_h, dtype=np.float64)
    return np.asarray(
        _risk_m_batch(risk, geometry.origin_x_m, geometry.origin_y_m, geometry.cell_m, a, b),
        dtype=np.float64,
    )


def path_risk_integral(risk_per_h: FloatArray, geometry: GridGeometry, waypoints_xy_m: FloatArray) -> float:
    """``∫ r ds`` along a polyline (sum over its segments); 0 for a path of fewer than two points.

    Examples
    --------
    >>> import numpy as np
    >>> path_risk_integral(np.ones((3, 3)), GridGeometry(0, 0, 1.0), np.zeros((0, 2)))
    0.0
    """
    w = np.asarray(waypoints_xy_m, dtype=np.float64).reshape(-1, 2)
    if w.shape[0] < 2:
        return 0.0
    return float(np.sum(segments_risk_integral(risk_per_h, geometry, w[:-1], w[1:])))


def path_time_integrated_risk(
    risk_per_h: FloatArray, geometry: GridGeometry, waypoints_xy_m: FloatArray, speed_mps: float
) -> float:
    """Expected casualties of flying the polyline at constant ground speed, ``∫ r dt`` (4.16).

    Examples
    --------
    >>> import numpy as np
    >>> # 3600 m at 1 m/s over a field of 1e-6 /h: one hour -> 1e-6 casualties
    >>> round(path_time_integrated_risk(np.full((1, 3600), 1e-6), GridGeometry(0, 0, 1.0),
    ...       np.array([[0.0, 0.5], [3599.999, 0.5]]), 1.0) / 1e-6, 4)
    1.0
    """
    if speed_mps <= 0:
        raise ValueError(f"speed_mps must be positive, got {speed_mps}")
    return path_risk_integral(risk_per_h, geometry, waypoints_xy_m) / (speed_mps * SECONDS_PER_HOUR)


def segment_risk_integral_sampled(
    risk_per_h: FloatArray,
    geometry: GridGeometry,
    a_xy_m: npt.ArrayLike,
    b_xy_m: npt.ArrayLike,
    samples_per_cell: int = 200,
) -> float:
    """Plain reference: midpoint rule with ``samples_per_cell`` samples per cell length (test oracle).

    Forbidden cells or points outside the grid that a sample lands in give ``inf``.

    Examples
    --------
    >>> import numpy as np
    >>> g = GridGeometry(0.0, 0.0, 1.0)
    >>> segment_risk_integral_sampled(np.full((2, 2), 2.0), g, (0.5, 0.5), (1.5, 0.5))
    2.0
    """
    a = np.asarray(a_xy_m, dtype=np.float64)
    b = np.asarray(b_xy_m, dtype=np.float64)
    length_m = float(np.hypot(*(b - a)))
    n = max(1, int(np.ceil(length_m / geometry.cell_m * samples_per_cell)))
    s = (np.arange(n) + 0.5) / n
    p = a[None, :] + s[:, None] * (b - a)[None, :]
    j = np.floor((p[:, 0] - geometry.origin_x_m) / geometry.cell_m).astype(np.int64)
    i = np.floor((p[:, 1] - geometry.origin_y_m) / geometry.cell_m).astype(np.int64)
    rows, cols = risk_per_h.shape
    if np.any((i < 0) | (j < 0) | (i >= rows) | (j >= cols)):
        return float("inf")
    r = np.asarray(risk_per_h, dtype=np.float64)[i, j]
    if not np.all(np.isfinite(r)):
        return float("inf")
    return float(np.mean(r) * length_m)
