"""Occupancy grids of the simulated world, read from ROS map_server maps (yaml + image).

Grid convention (read this before indexing)
-------------------------------------------
:class:`OccupancyGrid` stores boolean arrays indexed ``[row, col]`` with **row 0 at the BOTTOM** of the
map (smallest y) and col 0 at the left (smallest x), so ``row`` grows with ``y`` and ``col`` with ``x``.
This is the *flipped* image: in a map_server image row 0 is the TOP row, and the yaml ``origin`` is the
map-frame pose ``[x_m, y_m, yaw_rad]`` of the **bottom-left corner of the bottom-left pixel**.
Cell ``(row, col)`` therefore covers, in grid-aligned coordinates,
``[col*res, (col+1)*res] x [row*res, (row+1)*res]``, rotated by the origin yaw and shifted by the origin.
The conversions are those of :attr:`OccupancyGrid.frame`, the grid's
:class:`~app.navigation.frame.GridFrame` (``row0="south"``).

The format itself (yaml fields, thresholds, negate, image decoding) is read by the cloud's pure core
:mod:`app.navigation.rosmap`, the one reader the cloud and the simulator share; :func:`load_map` only
reads the files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.navigation.frame import GridFrame
from app.navigation.rosmap import (
    MapFormatError,
    MapMetadata,
    RosMap,
    classify_grey,
    grey_from_pixels,
    read_map_server,
)
from sim.robot.base import Pose2D

__all__ = [
    "CellClass",
    "MapFormatError",
    "MapMetadata",
    "OccupancyGrid",
    "grid_from_image",
    "grid_from_rectangles",
    "load_map",
    "with_obstacles",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.int64]


class CellClass:
    """Integer codes returned by :meth:`OccupancyGrid.classify`."""

    FREE = 0
    OCCUPIED = 1
    UNKNOWN = 2
    OUTSIDE = 3


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A 2-D occupancy grid, row 0 at the bottom (see module docstring).

    Parameters
    ----------
    occupied, free : ndarray of bool, shape (rows, cols)
        Class masks; cells in neither are unknown. They must not overlap.
    resolution_m : float
        Cell size (m/cell).
    origin : Pose2D
        Map-frame pose of the bottom-left corner of cell (0, 0).
    occupancy : ndarray of float, optional
        Occupancy probability per cell in [0, 1] (1 occupied); derived from the masks if omitted.

    Examples
    --------
    >>> g = OccupancyGrid(np.array([[False, True]]), np.array([[True, False]]), 0.5, Pose2D(0, 0, 0))
    >>> g.classify(np.array([0.25, 0.75, 2.0]), np.array([0.25, 0.25, 0.25])).tolist()
    [0, 1, 3]
    """

    occupied: BoolArray
    free: BoolArray
    resolution_m: float
    origin: Pose2D = field(default_factory=lambda: Pose2D(0.0, 0.0, 0.0))
    occupancy: FloatArray | None = None

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied, dtype=bool)
        fr = np.asarray(self.free, dtype=bool)
        if occ.ndim != 2 or occ.shape != fr.shape:
            raise ValueError(f"occupied and free must be 2-D of one shape, got {occ.shape}, {fr.shape}")
        if np.any(occ & fr):
            raise ValueError("a cell cannot be both occupied and free")
        if not self.resolution_m > 0.0:
            raise ValueError(f"resolution_m must be > 0, got {self.resolution_m}")
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "free", fr)
        if self.occupancy is None:
            p = np.where(occ, 1.0, np.where(fr, 0.0, 0.5))
            object.__setattr__(self, "occupancy", p)

    # ---- shape ---------------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        r, c = self.occupied.shape
        return int(r), int(c)

    @cached_property
    def unknown(self) -> BoolArray:
        """Cells neither occupied nor free."""
        out: BoolArray = ~(self.occupied | self.free)
        return out

    @property
    def width_m(self) -> float:
        """Extent along the grid's x axis (columns)."""
        return self.shape[1] * self.resolution_m

    @property
    def height_m(self) -> float:
        """Extent along the grid's y axis (rows)."""
        return self.shape[0] * self.resolution_m

    # ---- frames ----------------------------------------------------------------------------------
    @cached_property
    def frame(self) -> GridFrame:
        """The grid's frame: row 0 at the bottom, the origin pose at the bottom-left cell's outer corner."""
        o = self.origin
        rows, cols = self.shape
        return GridFrame(rows, cols, float(self.resolution_m), "south", float(o.x_m), float(o.y_m),
                         float(o.theta_rad))

    def world_to_grid(self, x_m: FloatArray | float,
                      y_m: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Map-frame points -> grid-aligned coordinates ``(gx_m, gy_m)`` from cell (0,0)'s outer corner."""
        return self.frame.local_to_grid_m(x_m, y_m)

    def grid_to_world(self, gx_m: FloatArray | float,
                      gy_m: FloatArray | float) -> tuple[FloatArray, FloatArray]:
        """Inverse of :meth:`world_to_grid`."""
        return self.frame.grid_m_to_local(gx_m, gy_m)

    def world_to_cell(self, x_m: FloatArray | float, y_m: FloatArray | float) -> tuple[IntArray, IntArray]:
        """Map-frame points -> ``(row, col)`` (floor; may be out of bounds, check :meth:`in_bounds`)."""
        return self.frame.local_to_cell(x_m, y_m)

    def cell_to_world(self, row: IntArray | int, col: IntArray | int) -> tuple[FloatArray, FloatArray]:
        """Centre of cell ``(row, col)`` in the map frame."""
        return self.frame.cell_to_local(row, col)

    def in_bounds(self, row: IntArray | int, col: IntArray | int) -> BoolArray:
        """True where ``(row, col)`` is inside the grid."""
        return self.frame.contains_cell(row, col)

    def classify(self, x_m: FloatArray | float, y_m: FloatArray | float) -> IntArray:
        """:class:`CellClass` code of the cell holding each map-frame point (``OUTSIDE`` off the grid)."""
        row, col = self.world_to_cell(x_m, y_m)
        inside = self.in_bounds(row, col)
        rr = np.where(inside, row, 0)
        cc = np.where(inside, col, 0)
        code = np.where(self.occupied[rr, cc], CellClass.OCCUPIED,
                        np.where(self.free[rr, cc], CellClass.FREE, CellClass.UNKNOWN))
        out: IntArray = np.where(inside, code, CellClass.OUTSIDE).astype(np.int64)
        return out

    def blocked_mask(self, unknown_is_blocked: bool = False) -> BoolArray:
        """Cells that stop rays and bodies: occupied, plus unknown if asked."""
        if unknown_is_blocked:
            out: BoolArray = self.occupied | self.unknown
            return out
        return self.occupied

    def blocked_u8(self, unknown_is_blocked: bool = False) -> NDArray[np.uint8]:
        """:meth:`blocked_mask` as a C-contiguous uint8 array, computed once per grid (compiled kernels)."""
        key = "_blocked_u8_unknown" if unknown_is_blocked else "_blocked_u8"
        cached = self.__dict__.get(key)
        if cached is None:
            cached = np.ascontiguousarray(self.blocked_mask(unknown_is_blocked), dtype=np.uint8)
            cached.flags.writeable = False
            self.__dict__[key] = cached
        out: NDArray[np.uint8] = cached
        return out

    @cached_property
    def distance_to_occupied_m(self) -> FloatArray:
        """Euclidean distance (m) from each cell centre to the nearest occupied cell centre (inf if none)."""
        from scipy.ndimage import distance_transform_edt

        if not self.occupied.any():
            return np.full(self.shape, np.inf)
        d: FloatArray = distance_transform_edt(~self.occupied) * self.resolution_m
        return d


def grid_from_image(image: NDArray[Any], meta: MapMetadata) -> OccupancyGrid:
    """Classify a map_server image (as read from the file, row 0 = TOP) into an :class:`OccupancyGrid`.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, C), integer 0-255
        The pixels; colour images are averaged over channels (an alpha channel, if C is 2 or 4, is
        dropped as map_server does for trinary mode).
    meta : MapMetadata
        Thresholds, negate, resolution and origin.

    Examples
    --------
    >>> img = np.array([[0, 254], [205, 254]], dtype=np.uint8)       # top row: occupied, free
    >>> g = grid_from_image(img, MapMetadata("x", 1.0))
    >>> g.occupied.astype(int).tolist(), g.unknown.astype(int).tolist()   # row 0 is now the bottom
    ([[0, 0], [1, 0]], [[1, 0], [0, 0]])
    """
    occupied, free, p = classify_grey(grey_from_pixels(image), meta)
    return OccupancyGrid(occupied, free, meta.resolution_m,
                         Pose2D(meta.origin_x_m, meta.origin_y_m, meta.origin_yaw_rad), occupancy=p)


def _from_ros(m: RosMap) -> OccupancyGrid:
    o = m.meta
    origin = Pose2D(o.origin_x_m, o.origin_y_m, o.origin_yaw_rad)
    return OccupancyGrid(m.occupied, m.free, o.resolution_m, origin, occupancy=m.occupancy)


def grid_from_rectangles(width_m: float, height_m: float, resolution_m: float,
                         rectangles_m: list[tuple[float, float, float, float]],
                         origin: Pose2D | None = None, wall_thickness_m: float = 0.0) -> OccupancyGrid:
    """Build a free grid with occupied axis-aligned rectangles ``(x0, y0, x1, y1)`` (grid-aligned metres).

    A cell is occupied when its centre lies in a rectangle. ``wall_thickness_m > 0`` also adds a border
    wall of that thickness around the whole grid. Handy for tests and toy worlds.

    Examples
    --------
    >>> g = grid_from_rectangles(1.0, 1.0, 0.25, [(0.5, 0.5, 1.0, 1.0)])
    >>> int(g.occupied.sum())
    4
    >>> int(grid_from_rectangles(1.0, 1.0, 0.25, []).occupied.sum())
    0
    """
    cols = round(width_m / resolution_m)
    rows = round(height_m / resolution_m)
    cx = (np.arange(cols) + 0.5) * resolution_m
    cy = (np.arange(rows) + 0.5) * resolution_m
    xs, ys = np.meshgrid(cx, cy)
    occ = np.zeros((rows, cols), dtype=bool)
    for x0, y0, x1, y1 in rectangles_m:
        occ |= (xs >= min(x0, x1)) & (xs <= max(x0, x1)) & (ys >= min(y0, y1)) & (ys <= max(y0, y1))
    if wall_thickness_m > 0.0:
        t = wall_thickness_m
        occ |= (xs < t) | (xs > width_m - t) | (ys < t) | (ys > height_m - t)
    return OccupancyGrid(occ, ~occ, resolution_m, origin or Pose2D(0.0, 0.0, 0.0))


def load_map(yaml_path: str | Path) -> OccupancyGrid:
    """Load a ROS map_server map: the yaml, then the image it names (relative to the yaml's folder).

    Raises
    ------
    MapFormatError
        If the yaml is malformed or the image cannot be read.
    """
    path = Path(yaml_path)
    return _from_ros(read_map_server(path.read_text(), lambda name: (path.parent / name).read_bytes()))


def with_obstacles(grid: OccupancyGrid, rectangles_m: list[tuple[float, float, float, float]]
                   ) -> OccupancyGrid:
    """The grid with the axis-aligned map-frame rectangles ``(x0, y0, x1, y1)`` (metres) made occupied: a
    closed door, a box left in a corridor (``cloudnav agent robot --obstacle``). A cell is occupied when its
    centre lies in a rectangle; the rest of the grid is unchanged (a new grid, the old one untouched).

    Examples
    --------
    >>> g = grid_from_rectangles(1.0, 1.0, 0.25, [])
    >>> int(with_obstacles(g, [(0.0, 0.0, 0.5, 0.5)]).occupied.sum()), int(g.occupied.sum())
    (4, 0)
    >>> int(with_obstacles(g, []).occupied.sum())          # degenerate: nothing added
    0
    """
    if not rectangles_m:
        return grid
    rows, cols = grid.shape
    rr, cc = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    xs, ys = grid.cell_to_world(rr, cc)
    add = np.zeros(grid.shape, dtype=bool)
    for x0, y0, x1, y1 in rectangles_m:
        add |= (xs >= min(x0, x1)) & (xs <= max(x0, x1)) & (ys >= min(y0, y1)) & (ys <= max(y0, y1))
    occ = grid.occupied | add
    occupancy = None if grid.occupancy is None else np.where(add, 1.0, grid.occupancy)
    return OccupancyGrid(occ, grid.free & ~add, grid.resolution_m, grid.origin, occupancy)
