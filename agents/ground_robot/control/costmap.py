"""Obstacle costmap for the PF-MPEPC cost term c_obs of (8.28) (thesis §8.5-8.6).

A grid in the map frame (origin = map-frame coordinates of the lower-left corner of cell
``[0, 0]``; row index grows with y, column index with x; square cells of ``resolution_m``).
Values follow the ROS costmap_2d convention the thesis uses (§8.6): 0 free, 254 lethal (the cell
holds an obstacle), 253 inscribed (the robot centre there means a collision: distance to the
nearest obstacle <= robot radius), and between them an exponential decay

    c(d) = 252 * exp(-decay_per_m * (d - robot_radius_m)),   robot_radius_m < d <= inflation_radius_m

and 0 beyond ``inflation_radius_m``. Distances are exact Euclidean distances between cell
centres (an exact separable distance transform in numpy, :func:`obstacle_distance_m`).
Obstacles come from scan endpoints (map frame) and/or an occupancy grid (ROS OccupancyGrid
values: 0..100, -1 unknown) with the same geometry. Cells outside the grid cost 0 (no
information), as in a rolling local costmap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .params import CostmapParams

__all__ = [
    "INSCRIBED",
    "LETHAL",
    "Costmap",
    "build_costmap",
    "inflation_cost",
    "obstacle_distance_m",
    "rolling_costmap",
]

LETHAL = 254.0
INSCRIBED = 253.0


def inflation_cost(distance_m: Any, params: CostmapParams) -> NDArray[np.float64]:
    """Cost (0..254) of a cell at ``distance_m`` from the nearest obstacle (see module docstring).

    >>> p = CostmapParams()
    >>> inflation_cost([0.0, 0.1, 0.2, 0.3, 5.0], p).round(1).tolist()
    [254.0, 253.0, 253.0, 138.3, 0.0]
    """
    d = np.asarray(distance_m, dtype=float)
    decay = 252.0 * np.exp(-params.decay_per_m * (d - params.robot_radius_m))
    cost = np.where(d <= params.robot_radius_m, INSCRIBED, decay)
    cost = np.where(d > params.inflation_radius_m, 0.0, cost)
    return np.where(d <= 0.0, LETHAL, cost)


@dataclass(frozen=True)
class Costmap:
    """Costmap grid. ``cost[row, col]`` (float, 0..254), ``origin_xy_m`` of the grid corner."""

    cost: NDArray[np.float64]
    origin_xy_m: tuple[float, float]
    resolution_m: float

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (int(self.cost.shape[0]), int(self.cost.shape[1]))

    def cells_of(self, xy_m: Any) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """``(row, col, inside)`` of map-frame points (any leading shape, last axis (x, y))."""
        p = np.asarray(xy_m, dtype=float)
        col = np.floor((p[..., 0] - self.origin_xy_m[0]) / self.resolution_m).astype(np.intp)
        row = np.floor((p[..., 1] - self.origin_xy_m[1]) / self.resolution_m).astype(np.intp)
        rows, cols = self.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        return np.where(inside, row, 0), np.where(inside, col, 0), inside

    def cost_at(self, xy_m: Any) -> NDArray[np.float64]:
        """Cost at map-frame points, 0 outside the grid.

        >>> cm = build_costmap((0.0, 0.0), (10, 10), CostmapParams(), obstacle_points_xy_m=[[0.25, 0.25]])
        >>> cm.cost_at([[0.25, 0.25], [5.0, 5.0]]).tolist()
        [254.0, 0.0]
        """
        row, col, inside = self.cells_of(xy_m)
        return np.where(inside, self.cost[row, col], 0.0)


def _obstacle_mask(
    origin_xy_m: tuple[float, float],
    shape: tuple[int, int],
    params: CostmapParams,
    obstacle_points_xy_m: Any,
    occupancy: Any,
) -> NDArray[np.bool_]:
    rows, cols = shape
    mask = np.zeros((rows, cols), dtype=bool)
    if occupancy is not None:
        occ = np.asarray(occupancy)
        if occ.shape != (rows, cols):
            raise ValueError(f"occupancy grid shape {occ.shape} != costmap shape {shape}")
        mask |= occ >= params.occupied_threshold
        if params.unknown_is_obstacle:
            mask |= occ < 0
    if obstacle_points_xy_m is not None:
        pts = np.asarray(obstacle_points_xy_m, dtype=float).reshape(-1, 2)
        pts = pts[np.all(np.isfinite(pts), axis=1)]
        col = np.floor((pts[:, 0] - origin_xy_m[0]) / params.resolution_m).astype(np.intp)
        row = np.floor((pts[:, 1] - origin_xy_m[1]) / params.resolution_m).astype(np.intp)
        ok = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        mask[row[ok], col[ok]] = True
    return mask


def obstacle_distance_m(
    mask: NDArray[np.bool_], resolution_m: float, max_distance_m: float | None = None
) -> NDArray[np.float64]:
    """Exact Euclidean distance (m) from each cell centre to the nearest obstacle cell centre.

    Separable exact transform: the distance along each column (running last/next obstacle row,
    vectorised over columns), then ``min_j' (j - j')^2 + g(i, j')^2`` along each row. With
    ``max_distance_m`` the row pass only looks that far (the result is exact up to it and
    ``>= max_distance_m`` beyond), which is all an inflation layer needs. ``inf`` where no obstacle.

    >>> m = np.zeros((1, 4), dtype=bool); m[0, 0] = True
    >>> obstacle_distance_m(m, 0.5).tolist()
    [[0.0, 0.5, 1.0, 1.5]]
    """
    rows, cols = mask.shape
    if not mask.any():
        return np.full((rows, cols), np.inf)
    idx = np.arange(rows, dtype=float)[:, None]
    last = np.maximum.accumulate(np.where(mask, idx, -np.inf), axis=0)
    nxt = np.minimum.accumulate(np.where(mask, idx, np.inf)[::-1], axis=0)[::-1]
    g2 = np.minimum(idx - last, nxt - idx) ** 2  # squared column distance in cells (inf: none)
    reach = cols - 1 if max_distance_m is None else min(cols - 1, math.floor(max_distance_m / resolution_m))
    out = g2.copy()
    for dj in range(1, reach + 1):
        d2 = float(dj * dj)
        np.minimum(out[:, dj:], g2[:, :-dj] + d2, out=out[:, dj:])
        np.minimum(out[:, :-dj], g2[:, dj:] + d2, out=out[:, :-dj])
    result: NDArray[np.float64] = resolution_m * np.sqrt(out)
    return result


def build_costmap(
    origin_xy_m: tuple[float, float],
    shape: tuple[int, int],
    params: CostmapParams,
    *,
    obstacle_points_xy_m: Any = None,
    occupancy: Any = None,
) -> Costmap:
    """Costmap from scan endpoints (map frame, shape (N, 2)) and/or an occupancy grid.

    >>> cm = build_costmap((0.0, 0.0), (4, 4), CostmapParams())        # degenerate: no obstacle
    >>> float(cm.cost.max())
    0.0
    """
    mask = _obstacle_mask(origin_xy_m, shape, params, obstacle_points_xy_m, occupancy)
    dist = obstacle_distance_m(mask, params.resolution_m, params.inflation_radius_m)
    cost = np.where(mask, LETHAL, inflation_cost(np.where(np.isfinite(dist), dist, 1e9), params))
    return Costmap(cost=cost, origin_xy_m=(float(origin_xy_m[0]), float(origin_xy_m[1])),
                   resolution_m=params.resolution_m)


def rolling_costmap(
    center_xy_m: Any, size_m: float, params: CostmapParams, *, obstacle_points_xy_m: Any = None
) -> Costmap:
    """Square local costmap of side ``size_m`` centred on ``center_xy_m`` (e.g. the robot) from scan points.

    >>> cm = rolling_costmap([1.0, 1.0], 2.0, CostmapParams(), obstacle_points_xy_m=np.empty((0, 2)))
    >>> cm.shape, cm.origin_xy_m
    ((40, 40), (0.0, 0.0))
    """
    n = math.ceil(size_m / params.resolution_m)
    c = np.asarray(center_xy_m, dtype=float)
    origin = (float(c[0] - 0.5 * n * params.resolution_m), float(c[1] - 0.5 * n * params.resolution_m))
    return build_costmap(origin, (n, n), params, obstacle_points_xy_m=obstacle_points_xy_m)
