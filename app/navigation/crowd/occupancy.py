"""The search space of the dynamic planner (thesis §7.4, Alg. 9 line 5 ``UpdateSearchSpace``).

A static occupancy grid (the map) plus the obstacles sensed in the latest loop (scan end points and
people), each grown by the robot radius: the robot's *centre* is valid in a cell iff no obstacle lies
within the tolerance of that cell. This is the "robot radius as tolerance" of the Check routine.

Frames and units
----------------
Map frame metres, x right/east, y up/north (as ``sim.robot.maps``). Grids are indexed ``[row, col]`` with
**row 0 at the bottom** (smallest y); cell ``(row, col)`` covers ``[col*res, (col+1)*res] x
[row*res, (row+1)*res]`` in *grid-aligned* coordinates, which are the map frame rotated by the origin yaw
and shifted by the origin (the ROS map_server convention): :attr:`SearchSpace.frame` is that
:class:`~app.navigation.frame.GridFrame` (``row0="south"``), and every conversion goes through it. The
static map is any object shaped like ``sim.robot.maps.OccupancyGrid`` (:class:`StaticMap`); the cloud does
not import ``sim``.

Guarantee (what "valid" means, testable)
---------------------------------------
A cell is blocked for the robot centre when its centre lies within ``r + res * sqrt(2) / 2`` of the centre
of a statically blocked cell (``r = robot_radius_m``), or within ``r + r_obj + res * sqrt(2) / 2`` of a
sensed point obstacle of radius ``r_obj`` (0 for scan points, the person radius for people). Hence every
point of a free cell is farther than ``r`` from every blocked cell centre and farther than
``r + r_obj`` from every sensed obstacle. A segment is valid iff every cell it crosses is free (exact
Amanatides-Woo traversal, not sampling: OMPL's default resolution crosses thin obstacles).

:func:`inflate_reference` and :func:`segment_valid_reference` are the plain implementations kept as test
oracles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numba as nb
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import distance_transform_edt

from app.navigation.exceptions import InvalidParameter
from app.navigation.frame import GridFrame

__all__ = [
    "SearchSpace",
    "StaticMap",
    "inflate_reference",
    "segment_valid_reference",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
U8Array = NDArray[np.uint8]

_HALF_DIAG = math.sqrt(2.0) / 2.0


class _Pose(Protocol):
    @property
    def x_m(self) -> float: ...
    @property
    def y_m(self) -> float: ...
    @property
    def theta_rad(self) -> float: ...


class StaticMap(Protocol):
    """What the planner needs of a static map; ``sim.robot.maps.OccupancyGrid`` has exactly this shape."""

    @property
    def occupied(self) -> BoolArray: ...
    @property
    def free(self) -> BoolArray: ...
    @property
    def resolution_m(self) -> float: ...
    @property
    def origin(self) -> _Pose: ...


# ---------------------------------------------------------------------------------------------------------
# compiled kernels
# ---------------------------------------------------------------------------------------------------------
@nb.njit(cache=True)
def _stamp(mask: Any, gx: Any, gy: Any, radius_cells: Any) -> None:
    """Mark every cell whose centre is within ``radius_cells[k]`` of point k (grid-aligned, cell units)."""
    rows, cols = mask.shape
    for k in range(gx.size):
        x = gx[k]
        y = gy[k]
        r = radius_cells[k]
        r2 = r * r
        c0 = max(math.floor(x - r - 0.5), 0)
        c1 = min(math.ceil(x + r - 0.5), cols - 1)
        r0 = max(math.floor(y - r - 0.5), 0)
        r1 = min(math.ceil(y + r - 0.5), rows - 1)
        for i in range(r0, r1 + 1):
            dy = i + 0.5 - y
            for j in range(c0, c1 + 1):
                dx = j + 0.5 - x
                if dx * dx + dy * dy <= r2:
                    mask[i, j] = 1


@nb.njit(cache=True)
def _cell_free(mask: Any, gx: float, gy: float) -> bool:
    """True if the grid-aligned point (cell units) lies in a free in-bounds cell."""
    rows, cols = mask.shape
    if not (gx >= 0.0 and gy >= 0.0):  # False for NaN too
        return False
    j = int(gx)
    i = int(gy)
    if i >= rows or j >= cols:
        return False
    return bool(mask[i, j] == 0)


@nb.njit(cache=True)
def _segment_free(mask: Any, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Amanatides-Woo walk (grid-aligned, cell units): True iff every cell the segment crosses is free."""
    if not _cell_free(mask, x0, y0) or not _cell_free(mask, x1, y1):
        return False
    i = int(y0)
    j = int(x0)
    i_end = int(y1)
    j_end = int(x1)
    dx = x1 - x0
    dy = y1 - y0
    step_j = 1 if dx > 0.0 else -1
    step_i = 1 if dy > 0.0 else -1
    inf = 1e300
    if dx != 0.0:
        t_max_x = ((j + (1 if dx > 0.0 else 0)) - x0) / dx
        t_dx = abs(1.0 / dx)
    else:
        t_max_x = inf
        t_dx = inf
    if dy != 0.0:
        t_max_y = ((i + (1 if dy > 0.0 else 0)) - y0) / dy
        t_dy = abs(1.0 / dy)
    else:
        t_max_y = inf
        t_dy = inf
    n = abs(i_end - i) + abs(j_end - j)
    for _ in range(n):
        if t_max_x < t_max_y:
            j += step_j
            t_max_x += t_dx
        else:
            i += step_i
            t_max_y += t_dy
        if i < 0 or j < 0 or i >= mask.shape[0] or j >= mask.shape[1] or mask[i, j] != 0:
            return False
    return True


@nb.njit(cache=True)
def _states_free(mask: Any, gx: Any, gy: Any, out: Any) -> None:
    for k in range(gx.size):
        out[k] = _cell_free(mask, gx[k], gy[k])


@nb.njit(cache=True)
def _segments_free(mask: Any, ax: Any, ay: Any, bx: Any, by: Any, out: Any) -> None:
    for k in range(ax.size):
        out[k] = _segment_free(mask, ax[k], ay[k], bx[k], by[k])


@nb.njit(cache=True)
def _point_clearance(dist_static_m: Any, obs_x: Any, obs_y: Any, obs_r: Any, gx: Any, gy: Any,
                     res: float, out: Any) -> None:
    """Clearance (m) of grid-aligned points: static EDT of their cell and exact distance to sensed discs."""
    rows, cols = dist_static_m.shape
    for k in range(gx.size):
        j = int(gx[k])
        i = int(gy[k])
        if gx[k] < 0.0 or gy[k] < 0.0 or i >= rows or j >= cols:
            out[k] = 0.0
            continue
        c = dist_static_m[i, j]
        for m in range(obs_x.size):
            d = math.hypot((gx[k] - obs_x[m]) * res, (gy[k] - obs_y[m]) * res) - obs_r[m]
            if d < c:
                c = d
        out[k] = max(c, 0.0)


# ---------------------------------------------------------------------------------------------------------
# the search space
# ---------------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SearchSpace:
    """Static map + sensed obstacles, inflated by the robot radius (module docstring).

    Build with :meth:`from_map`; add the latest scan and people with :meth:`with_obstacles` (returns a new
    space sharing the static part; nothing is mutated).

    Attributes
    ----------
    blocked_static : (rows, cols) bool
        Cells that are obstacles in the static map (occupied, plus unknown if asked).
    blocked : (rows, cols) uint8, read-only
        1 where the robot centre may not be (static + sensed obstacles, inflated).
    static_clearance_m : (rows, cols) float
        Distance from each cell centre to the nearest statically blocked cell centre.
    frame : GridFrame
        The grid's frame (row 0 at the bottom, the map's origin pose).
    obstacles_xy_m, obstacles_radius_m
        The sensed obstacles of this space (map frame), empty for the static space.

    Examples
    --------
    >>> occ = np.zeros((20, 20), bool); occ[:, 10] = True
    >>> class G:  # any OccupancyGrid-shaped object
    ...     occupied = occ; free = ~occ; resolution_m = 0.1
    ...     class origin: x_m = 0.0; y_m = 0.0; theta_rad = 0.0
    >>> s = SearchSpace.from_map(G(), robot_radius_m=0.2)
    >>> s.states_valid(np.array([[0.3, 1.0], [0.9, 1.0]])).tolist()
    [True, False]
    >>> s.segments_valid(np.array([[0.3, 1.0]]), np.array([[1.8, 1.0]])).tolist()
    [False]
    >>> s.with_obstacles(np.zeros((0, 2))).states_valid(np.zeros((0, 2))).shape  # empty scan, no states
    (0,)
    """

    blocked_static: BoolArray
    blocked: U8Array
    static_clearance_m: FloatArray
    frame: GridFrame
    robot_radius_m: float
    blocked_static_inflated: U8Array
    obstacles_xy_m: FloatArray
    obstacles_radius_m: FloatArray

    # ---- construction ------------------------------------------------------------------------------
    @classmethod
    def from_map(cls, grid: StaticMap, robot_radius_m: float, *,
                 unknown_is_blocked: bool = True) -> SearchSpace:
        """Static search space of a map; unknown cells are obstacles by default (never plan into them)."""
        if not (robot_radius_m >= 0.0 and math.isfinite(robot_radius_m)):
            raise InvalidParameter("robot_radius_m", f"must be >= 0, got {robot_radius_m}")
        occ = np.asarray(grid.occupied, dtype=bool)
        free = np.asarray(grid.free, dtype=bool)
        blocked = occ | ~free if unknown_is_blocked else occ.copy()
        res = float(grid.resolution_m)
        if blocked.any():
            dist = np.asarray(distance_transform_edt(~blocked), dtype=np.float64) * res
        else:
            dist = np.full(blocked.shape, np.inf)
        infl = np.ascontiguousarray(dist <= robot_radius_m + res * _HALF_DIAG, dtype=np.uint8)
        infl.setflags(write=False)
        blocked.setflags(write=False)
        dist.setflags(write=False)
        o = grid.origin
        frame = GridFrame(int(blocked.shape[0]), int(blocked.shape[1]), res, "south", float(o.x_m),
                          float(o.y_m), float(o.theta_rad))
        return cls(blocked, infl, dist, frame, float(robot_radius_m), infl, np.zeros((0, 2)), np.zeros(0))

    def with_obstacles(self, points_xy_m: NDArray[Any], people_xy_m: NDArray[Any] | None = None,
                       people_radius_m: float | NDArray[Any] = 0.25) -> SearchSpace:
        """A new space: the static one plus scan end points (radius 0) and people (disc radius), inflated.

        Scan points inside the static obstacles' own cells (the walls the map already has) are skipped.
        """
        pts = np.asarray(points_xy_m, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts):  # drop returns off walls already in the map (their cell or a neighbour is blocked)
            cl = self.static_clearance_at(pts)
            pts = pts[cl > 1.5 * self.resolution_m]
        ppl = np.zeros((0, 2)) if people_xy_m is None else np.asarray(people_xy_m, np.float64).reshape(-1, 2)
        pr = np.broadcast_to(np.asarray(people_radius_m, dtype=np.float64), (len(ppl),))
        xy = np.concatenate([pts, ppl])
        rad = np.concatenate([np.zeros(len(pts)), pr])
        mask = self.blocked_static_inflated.copy()
        if len(xy):
            gx, gy = self.to_grid_cells(xy)
            r_cells = (rad + self.robot_radius_m) / self.resolution_m + _HALF_DIAG
            _stamp(mask, gx, gy, np.ascontiguousarray(r_cells))
        mask.setflags(write=False)
        return SearchSpace(self.blocked_static, mask, self.static_clearance_m, self.frame,
                           self.robot_radius_m, self.blocked_static_inflated, xy, rad)

    # ---- frames --------------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.blocked.shape[0]), int(self.blocked.shape[1]))

    @property
    def resolution_m(self) -> float:
        """Cell size (m)."""
        return float(self.frame.cell_size_m)

    def to_grid_cells(self, xy_m: NDArray[Any]) -> tuple[FloatArray, FloatArray]:
        """Map-frame ``(N, 2)`` metres to grid-aligned ``(gx, gy)`` in cell units.

        Cell ``(i, j)`` is ``[j, j+1) x [i, i+1)``.
        """
        p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        gx, gy = self.frame.local_to_grid_cells(p[:, 0], p[:, 1])
        return np.ascontiguousarray(gx), np.ascontiguousarray(gy)

    def cells_to_world(self, rows: NDArray[Any], cols: NDArray[Any]) -> FloatArray:
        """Centres of cells ``(rows, cols)`` in the map frame, ``(N, 2)``."""
        x, y = self.frame.cell_to_local(rows, cols)
        return np.stack([x, y], axis=1)

    def free_bounds_m(self) -> tuple[float, float, float, float]:
        """Map-frame bounding box ``(x_min, y_min, x_max, y_max)`` of the free cells (the sampling box)."""
        ii, jj = np.nonzero(self.blocked_static_inflated == 0)
        if len(ii) == 0:
            raise InvalidParameter("map", "has no free cell for this robot radius")
        corners = []
        for di in (0, 1):
            for dj in (0, 1):
                corners.append(self.cells_to_world(np.array([ii.min(), ii.max()]) + di - 0.5,
                                                   np.array([jj.min(), jj.max()]) + dj - 0.5))
        c = np.concatenate(corners)
        return float(c[:, 0].min()), float(c[:, 1].min()), float(c[:, 0].max()), float(c[:, 1].max())

    # ---- queries ---------------------------------------------------------------------------------------
    def states_valid(self, xy_m: NDArray[Any]) -> BoolArray:
        """True where the robot centre may be at each map-frame point ``(N, 2)``."""
        gx, gy = self.to_grid_cells(xy_m)
        out = np.zeros(gx.size, dtype=np.bool_)
        _states_free(self.blocked, gx, gy, out)
        return out

    def segments_valid(self, a_xy_m: NDArray[Any], b_xy_m: NDArray[Any]) -> BoolArray:
        """True where the straight motion ``a[k] -> b[k]`` crosses free cells only (exact walk)."""
        ax, ay = self.to_grid_cells(a_xy_m)
        bx, by = self.to_grid_cells(b_xy_m)
        out = np.zeros(ax.size, dtype=np.bool_)
        _segments_free(self.blocked, ax, ay, bx, by, out)
        return out

    def path_valid(self, path_xy_m: NDArray[Any]) -> bool:
        """True iff every state and every edge of the polyline is valid (an empty path is not)."""
        p = np.asarray(path_xy_m, dtype=np.float64).reshape(-1, 2)
        if len(p) == 0:
            return False
        if len(p) == 1:
            return bool(self.states_valid(p)[0])
        return bool(self.segments_valid(p[:-1], p[1:]).all())

    def static_clearance_at(self, xy_m: NDArray[Any]) -> FloatArray:
        """Distance (m) from the centre of the cell holding each point to the nearest static obstacle
        cell centre (0 outside the grid)."""
        gx, gy = self.to_grid_cells(xy_m)
        rows, cols = self.shape
        j = np.floor(gx).astype(np.int64)
        i = np.floor(gy).astype(np.int64)
        inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
        out = np.zeros(gx.size)
        out[inside] = self.static_clearance_m[i[inside], j[inside]]
        return out

    def clearance_at(self, xy_m: NDArray[Any]) -> FloatArray:
        """Clearance (m) of each point: min of the static clearance of its cell and the exact distance to
        the surfaces of the sensed obstacles (not counting the robot radius)."""
        gx, gy = self.to_grid_cells(xy_m)
        ox, oy = self.to_grid_cells(self.obstacles_xy_m)
        out = np.zeros(gx.size)
        _point_clearance(self.static_clearance_m, ox, oy, np.ascontiguousarray(self.obstacles_radius_m),
                         gx, gy, self.resolution_m, out)
        return out

    # ---- scalar hooks for OMPL callbacks (no array allocation) -------------------------------------------
    def state_fn(self) -> Any:
        """A fast ``f(x_m, y_m) -> bool`` for OMPL's state validity checker."""
        mask, to_cells = self.blocked, self.frame.grid_cells_fn()

        def f(x: float, y: float) -> bool:
            return bool(_cell_free(mask, *to_cells(x, y)))

        return f

    def motion_fn(self) -> Any:
        """A fast ``f(x0, y0, x1, y1) -> bool`` for OMPL's motion validator (exact cell walk)."""
        mask, to_cells = self.blocked, self.frame.grid_cells_fn()

        def f(x0: float, y0: float, x1: float, y1: float) -> bool:
            return bool(_segment_free(mask, *to_cells(x0, y0), *to_cells(x1, y1)))

        return f


# ---------------------------------------------------------------------------------------------------------
# plain references (test oracles)
# ---------------------------------------------------------------------------------------------------------
def inflate_reference(blocked_static: BoolArray, resolution_m: float, robot_radius_m: float,
                      obstacles_grid_m: FloatArray, obstacles_radius_m: FloatArray) -> BoolArray:
    """Plain numpy version of the inflated mask, by brute-force distances (grid-aligned metres in)."""
    rows, cols = blocked_static.shape
    cy, cx = np.mgrid[0:rows, 0:cols]
    centres = np.stack([(cx.ravel() + 0.5) * resolution_m, (cy.ravel() + 0.5) * resolution_m], axis=1)
    tol = resolution_m * _HALF_DIAG
    out = np.zeros(rows * cols, dtype=bool)
    bi, bj = np.nonzero(blocked_static)
    bc = np.stack([(bj + 0.5) * resolution_m, (bi + 0.5) * resolution_m], axis=1)
    for p in bc:
        out |= np.hypot(*(centres - p).T) <= robot_radius_m + tol
    for p, r in zip(np.asarray(obstacles_grid_m).reshape(-1, 2), np.asarray(obstacles_radius_m), strict=True):
        out |= np.hypot(*(centres - p).T) <= robot_radius_m + r + tol
    return out.reshape(rows, cols)


def segment_valid_reference(blocked: NDArray[Any], a_cells: tuple[float, float],
                            b_cells: tuple[float, float], samples_per_cell: int = 64) -> bool:
    """Dense-sampling version of the cell walk (grid-aligned cell units): False if any sample is blocked."""
    rows, cols = blocked.shape
    a = np.asarray(a_cells, dtype=np.float64)
    b = np.asarray(b_cells, dtype=np.float64)
    n = max(2, math.ceil(float(np.hypot(*(b - a))) * samples_per_cell) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    p = a + t * (b - a)
    j = np.floor(p[:, 0]).astype(int)
    i = np.floor(p[:, 1]).astype(int)
    if (i < 0).any() or (j < 0).any() or (i >= rows).any() or (j >= cols).any():
        return False
    return not bool(np.asarray(blocked)[i, j].any())
