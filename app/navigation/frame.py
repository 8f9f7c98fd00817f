"""The grid frame every CloudNav map and planner shares: cells <-> local metres <-> WGS84 (thesis §3.2.1).

One frozen type, :class:`GridFrame`, places a ``rows x cols`` grid of square cells in a local metric frame
and, when it has a WGS84 anchor, on the Earth. The risk map (:class:`app.riskmap.geometry.MapGeometry`),
the drone planners' contract (:mod:`app.navigation.contract`) and their compiled kernels, the plan
service's WGS84 requests and the robot maps (ROS map_server, :mod:`app.navigation.rosmap`) are all frames
of this type; they differ only in where the local origin is and which edge row 0 is on.

Frames and conventions
----------------------
* **Local frame**: metres, x right (east), y up (north), ENU for drones; a robot's map frame.
* **Grid-aligned frame**: metres ``(u_m, v_m)`` from the outer corner of the grid's bottom-left
  (south-west) cell, u along the columns, v along the rows. The local pose of that corner is
  ``(origin_x_m, origin_y_m, yaw_rad)``, as the ``origin`` of a ROS map_server yaml:
  ``x = origin_x_m + cos(yaw) u - sin(yaw) v``, ``y = origin_y_m + sin(yaw) u + cos(yaw) v``.
* **Row order** ``row0``: ``"north"`` = row 0 is the top (+y) edge (image and GeoTIFF order: the risk
  map, the planning contract); ``"south"`` = row 0 is the bottom edge (ROS occupancy grids, the sampling
  planners' kernels). Column 0 is always the left (west) edge.
* **Cell coordinates** ``(row, col)``: floats with cell centres at integers; cell ``(r, c)`` is the
  square ``[r - 0.5, r + 0.5) x [c - 0.5, c + 0.5)``, half-open in the direction the indices grow.
  :meth:`GridFrame.local_to_cell` gives the integer cell holding a point.
* **WGS84**: with ``anchor_lat_deg`` / ``anchor_lon_deg``, the anchor is the WGS84 position of the
  **grid centre**, the tangent point of a transverse-Mercator plane (scale 1 at the anchor, PROJ through
  pyproj) whose axes are the local axes; within 5 km of the anchor its scale error is below 3e-7. Robot
  maps have no anchor: their WGS84 methods raise :class:`~app.navigation.exceptions.InvalidParameter`.
* **Forbidden cells**: a risk grid on a frame holds :data:`FORBIDDEN` (-1) where flight is forbidden
  ((3.1), (3.16)); planners also treat any negative value and NaN as forbidden
  (:meth:`GridFrame.forbidden_mask`).

Everything here is array maths: no I/O; pyproj is imported only by the WGS84 methods.

Examples
--------
>>> f = GridFrame(rows=2, cols=3, cell_size_m=10.0, row0="north")
>>> [float(v) for v in f.cell_to_local(0, 0)]           # top-left cell centre
[5.0, 15.0]
>>> [int(v) for v in f.local_to_cell(5.0, 15.0)]                     # the same point, other row order
[0, 0]
>>> [int(v) for v in f.with_row0("south").local_to_cell(5.0, 15.0)]
[1, 0]
>>> bool(f.contains_cell(2, 0))                          # degenerate: just past the bottom edge
False
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from app.navigation.exceptions import InvalidParameter

__all__ = ["FORBIDDEN", "GridFrame", "Row0"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Which edge row 0 of an array on the frame is on (module docstring).
Row0 = Literal["north", "south"]

#: The value of a forbidden cell in a risk grid ((3.1), (3.16)).
FORBIDDEN = -1.0

_FIELDS = ("rows", "cols", "cell_size_m", "row0", "origin_x_m", "origin_y_m", "yaw_rad", "anchor_lat_deg",
           "anchor_lon_deg")


def _finite(v: Any) -> bool:
    number = isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool)
    return number and math.isfinite(v)


@dataclass(frozen=True)
class GridFrame:
    """Placement of a ``rows x cols`` grid of square cells (module docstring for the conventions).

    Parameters
    ----------
    rows, cols : int
        Grid shape (>= 1).
    cell_size_m : float
        Side of a cell [m] (> 0).
    row0 : {"north", "south"}
        The edge row 0 is on.
    origin_x_m, origin_y_m, yaw_rad : float
        Local pose of the outer corner of the bottom-left cell (the ROS map_server ``origin``).
    anchor_lat_deg, anchor_lon_deg : float or None
        WGS84 position of the grid centre (both or neither).

    Examples
    --------
    >>> f = GridFrame.centred(2, 4, 10.0, 45.0, 7.0)       # origin at the centre, as the risk map
    >>> [float(v) for v in f.cell_to_local(0, 0)]
    [-15.0, 5.0]
    >>> lat, lon = f.local_to_wgs84(0.0, 0.0)
    >>> float(lat), float(lon)
    (45.0, 7.0)
    >>> r, c = f.wgs84_to_cell(*f.cell_to_wgs84(1, 3))
    >>> int(r), int(c)
    (1, 3)
    >>> GridFrame(1, 1, 1.0).local_to_wgs84(0.0, 0.0)      # degenerate: a robot map has no anchor
    Traceback (most recent call last):
    ...
    app.navigation.exceptions.InvalidParameter: invalid parameter 'anchor_lat_deg': this frame has no WGS84...
    """

    rows: int
    cols: int
    cell_size_m: float
    row0: Row0 = "north"
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    yaw_rad: float = 0.0
    anchor_lat_deg: float | None = None
    anchor_lon_deg: float | None = None

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < 1:
                raise InvalidParameter(name, f"must be an integer >= 1, got {v!r}")
        if not (_finite(self.cell_size_m) and self.cell_size_m > 0):
            raise InvalidParameter("cell_size_m", f"must be a finite number > 0, got {self.cell_size_m!r}")
        if self.row0 not in ("north", "south"):
            raise InvalidParameter("row0", f"must be 'north' or 'south', got {self.row0!r}")
        for name in ("origin_x_m", "origin_y_m", "yaw_rad"):
            if not _finite(getattr(self, name)):
                raise InvalidParameter(name, f"must be finite, got {getattr(self, name)!r}")
        lat, lon = self.anchor_lat_deg, self.anchor_lon_deg
        if (lat is None) != (lon is None):
            raise InvalidParameter("anchor_lat_deg", "give both anchor_lat_deg and anchor_lon_deg or neither")
        if lat is not None and not (_finite(lat) and -85.0 <= lat <= 85.0):
            raise InvalidParameter("anchor_lat_deg", f"must be in [-85, 85], got {lat!r}")
        if lon is not None and not (_finite(lon) and -180.0 <= lon <= 180.0):
            raise InvalidParameter("anchor_lon_deg", f"must be in [-180, 180], got {lon!r}")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def centred(cls, rows: int, cols: int, cell_size_m: float, anchor_lat_deg: float | None = None,
                anchor_lon_deg: float | None = None, row0: Row0 = "north") -> GridFrame:
        """A frame whose local origin is the grid centre (the risk map's ENU frame, thesis §3.2.1).

        >>> GridFrame.centred(2, 4, 10.0).origin_x_m, GridFrame.centred(2, 4, 10.0).origin_y_m
        (-20.0, -10.0)
        """
        return cls(rows, cols, cell_size_m, row0, -cols * cell_size_m / 2.0, -rows * cell_size_m / 2.0, 0.0,
                   anchor_lat_deg, anchor_lon_deg)

    def with_row0(self, row0: Row0) -> GridFrame:
        """The same placement indexed from the other edge (for a kernel that counts rows the other way).

        >>> GridFrame(3, 1, 1.0).with_row0("south").row0
        'south'
        """
        return self if row0 == self.row0 else replace(self, row0=row0)

    def with_origin_at_corner(self) -> GridFrame:
        """The same grid with the local origin at its bottom-left corner (the planning contract's frame);
        the anchor stays at the grid centre.

        >>> GridFrame.centred(2, 4, 10.0).with_origin_at_corner().cell_to_local(1, 0)[0].item()
        5.0
        """
        return replace(self, origin_x_m=0.0, origin_y_m=0.0, yaw_rad=0.0)

    def rows_to(self, other: GridFrame, values: NDArray[Any]) -> NDArray[Any]:
        """``values`` indexed as on this frame, re-indexed as on ``other`` (the same grid, maybe the other
        row order): a view, flipped upside down when the row orders differ.

        >>> GridFrame(2, 1, 1.0).rows_to(GridFrame(2, 1, 1.0, "south"), np.array([[1], [2]])).tolist()
        [[2], [1]]
        """
        a = np.asarray(values)
        if a.shape[:2] != self.shape or other.shape != self.shape:
            raise InvalidParameter("values", f"shape {a.shape[:2]} is not the frames' {self.shape}")
        return a if other.row0 == self.row0 else a[::-1]

    # ------------------------------------------------------------------ derived properties
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``: the shape of every array on this frame."""
        return (int(self.rows), int(self.cols))

    @property
    def width_m(self) -> float:
        """Extent along the columns [m]."""
        return self.cols * self.cell_size_m

    @property
    def height_m(self) -> float:
        """Extent along the rows [m]."""
        return self.rows * self.cell_size_m

    @property
    def has_wgs84(self) -> bool:
        """True if the frame has a WGS84 anchor."""
        return self.anchor_lat_deg is not None

    @cached_property
    def _rotation(self) -> tuple[float, float]:
        return math.cos(self.yaw_rad), math.sin(self.yaw_rad)

    @cached_property
    def centre_local_m(self) -> tuple[float, float]:
        """Local ``(x, y)`` of the grid centre (the WGS84 anchor, if any)."""
        x, y = self.grid_m_to_local(self.width_m / 2.0, self.height_m / 2.0)
        return float(x), float(y)

    def forbidden_mask(self, values: ArrayLike) -> BoolArray:
        """True where a risk grid on this frame forbids flight: :data:`FORBIDDEN`, any negative value, NaN.

        >>> GridFrame(1, 3, 1.0).forbidden_mask([[FORBIDDEN, 0.0, np.nan]]).tolist()
        [[True, False, True]]
        """
        a = np.asarray(values, dtype=np.float64)
        if a.shape != self.shape:
            raise InvalidParameter("values", f"shape {a.shape} is not the frame's {self.shape}")
        return np.asarray(~(a >= 0.0))

    # ------------------------------------------------------------------ local <-> grid-aligned
    def local_to_grid_m(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local points to grid-aligned metres ``(u_m, v_m)`` from the bottom-left corner."""
        dx = np.asarray(x_m, dtype=np.float64) - self.origin_x_m
        dy = np.asarray(y_m, dtype=np.float64) - self.origin_y_m
        if self.yaw_rad == 0.0:
            return dx, dy
        c, s = self._rotation
        return c * dx + s * dy, -s * dx + c * dy

    def grid_m_to_local(self, u_m: ArrayLike, v_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Inverse of :meth:`local_to_grid_m`."""
        u = np.asarray(u_m, dtype=np.float64)
        v = np.asarray(v_m, dtype=np.float64)
        if self.yaw_rad == 0.0:
            return self.origin_x_m + u, self.origin_y_m + v
        c, s = self._rotation
        return self.origin_x_m + c * u - s * v, self.origin_y_m + s * u + c * v

    def local_to_grid_cells(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local points to grid-aligned coordinates in cells ``(u, v)``: the bottom-left cell is
        ``[0, 1) x [0, 1)``, whatever the row order (what the robot planners' kernels walk)."""
        u, v = self.local_to_grid_m(x_m, y_m)
        return u / self.cell_size_m, v / self.cell_size_m

    def grid_cells_fn(self) -> Callable[[float, float], tuple[float, float]]:
        """A scalar :meth:`local_to_grid_cells` for per-call hooks (OMPL validity and cost callbacks):
        no arrays, the same arithmetic.

        >>> GridFrame(2, 2, 0.5, "south", 1.0, 1.0).grid_cells_fn()(1.25, 1.75)
        (0.5, 1.5)
        """
        ox, oy, res = float(self.origin_x_m), float(self.origin_y_m), float(self.cell_size_m)
        if self.yaw_rad == 0.0:
            def shifted(x: float, y: float) -> tuple[float, float]:
                return (x - ox) / res, (y - oy) / res

            return shifted
        c, s = self._rotation

        def rotated(x: float, y: float) -> tuple[float, float]:
            dx, dy = x - ox, y - oy
            return (c * dx + s * dy) / res, (-s * dx + c * dy) / res

        return rotated

    # ------------------------------------------------------------------ local <-> cells
    def cell_to_local(self, row: ArrayLike, col: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local ``(x, y)`` of cell coordinates (cell centres for integers; fractions allowed)."""
        r = np.asarray(row, dtype=np.float64)
        u = (np.asarray(col, dtype=np.float64) + 0.5) * self.cell_size_m
        v = (r + 0.5) * self.cell_size_m if self.row0 == "south" else (self.rows - r - 0.5) * self.cell_size_m
        return self.grid_m_to_local(u, v)

    def local_to_cell_float(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Cell coordinates ``(row, col)`` of local points (cell centres at integers)."""
        u, v = self.local_to_grid_m(x_m, y_m)
        col = u / self.cell_size_m - 0.5
        row = v / self.cell_size_m - 0.5 if self.row0 == "south" else self.rows - v / self.cell_size_m - 0.5
        return row, col

    def local_to_cell(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[IntArray, IntArray]:
        """Integer ``(row, col)`` of the cell holding each local point (may be outside the grid: see
        :meth:`contains_cell`); a point on a border belongs to the cell of the higher index."""
        u, v = self.local_to_grid_m(x_m, y_m)
        col = np.floor(u / self.cell_size_m)
        v_cells = v / self.cell_size_m
        row = np.floor(v_cells) if self.row0 == "south" else np.floor(self.rows - v_cells)
        return row.astype(np.int64), col.astype(np.int64)

    def contains_cell(self, row: ArrayLike, col: ArrayLike) -> BoolArray:
        """True where ``(row, col)`` is a cell of the grid."""
        r = np.asarray(row)
        c = np.asarray(col)
        return np.asarray((r >= 0) & (r < self.rows) & (c >= 0) & (c < self.cols))

    def cells_to_local_xy(self, cells: NDArray[Any]) -> FloatArray:
        """``(N, 2)`` cell coordinates ``[row, col]`` to ``(N, 2)`` local ``[x_m, y_m]``.

        >>> GridFrame(4, 4, 2.0).cells_to_local_xy(np.zeros((0, 2))).shape     # an empty path
        (0, 2)
        """
        c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        x, y = self.cell_to_local(c[:, 0], c[:, 1])
        return np.column_stack([x, y])

    def local_xy_to_cells(self, xy_m: NDArray[Any]) -> FloatArray:
        """``(N, 2)`` local ``[x_m, y_m]`` to ``(N, 2)`` cell coordinates ``[row, col]`` (floats).

        >>> GridFrame(4, 4, 2.0).local_xy_to_cells(np.array([[1.0, 7.0]])).tolist()
        [[0.0, 0.0]]
        """
        p = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        r, c = self.local_to_cell_float(p[:, 0], p[:, 1])
        return np.column_stack([r, c])

    # ------------------------------------------------------------------ WGS84
    def _require_anchor(self) -> tuple[float, float]:
        if self.anchor_lat_deg is None or self.anchor_lon_deg is None:
            raise InvalidParameter("anchor_lat_deg", "this frame has no WGS84 anchor")
        return float(self.anchor_lat_deg), float(self.anchor_lon_deg)

    @cached_property
    def local_crs(self) -> Any:
        """The ``pyproj.CRS`` of the transverse-Mercator plane tangent at the anchor (axes: the local
        axes, origin: the anchor)."""
        import pyproj
        from pyproj.crs import ProjectedCRS
        from pyproj.crs.coordinate_operation import TransverseMercatorConversion

        lat, lon = self._require_anchor()
        conv = TransverseMercatorConversion(
            latitude_natural_origin=lat,
            longitude_natural_origin=lon,
            false_easting=0.0,
            false_northing=0.0,
            scale_factor_natural_origin=1.0,
        )
        return ProjectedCRS(conversion=conv, geodetic_crs=pyproj.CRS.from_epsg(4326),
                            name=f"CloudNav local TM {lat:.7f} {lon:.7f}")

    @cached_property
    def _to_wgs84(self) -> Any:
        import pyproj

        return pyproj.Transformer.from_crs(self.local_crs, "EPSG:4326", always_xy=True)

    @cached_property
    def _from_wgs84(self) -> Any:
        import pyproj

        return pyproj.Transformer.from_crs("EPSG:4326", self.local_crs, always_xy=True)

    def tm_to_wgs84(self, east_m: ArrayLike, north_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Metres of the anchor's transverse-Mercator plane (origin: the anchor) to ``(lat_deg, lon_deg)``."""
        self._require_anchor()
        lon, lat = self._to_wgs84.transform(np.asarray(east_m, float), np.asarray(north_m, float))
        return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)

    def wgs84_to_tm(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Inverse of :meth:`tm_to_wgs84`."""
        self._require_anchor()
        e, n = self._from_wgs84.transform(np.asarray(lon_deg, float), np.asarray(lat_deg, float))
        return np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)

    def local_to_wgs84(self, x_m: ArrayLike, y_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local points to WGS84 ``(lat_deg, lon_deg)``."""
        self._require_anchor()
        cx, cy = self.centre_local_m
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        return self.tm_to_wgs84(x - cx, y - cy)

    def wgs84_to_local(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """WGS84 ``(lat_deg, lon_deg)`` to local ``(x, y)``."""
        self._require_anchor()
        cx, cy = self.centre_local_m
        e, n = self.wgs84_to_tm(lat_deg, lon_deg)
        return e + cx, n + cy

    def cell_to_wgs84(self, row: ArrayLike, col: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """WGS84 ``(lat_deg, lon_deg)`` of cell coordinates."""
        return self.local_to_wgs84(*self.cell_to_local(row, col))

    def wgs84_to_cell_float(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Cell coordinates ``(row, col)`` of WGS84 points (cell centres at integers)."""
        return self.local_to_cell_float(*self.wgs84_to_local(lat_deg, lon_deg))

    def wgs84_to_cell(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[IntArray, IntArray]:
        """Integer ``(row, col)`` of the cell holding WGS84 points."""
        return self.local_to_cell(*self.wgs84_to_local(lat_deg, lon_deg))

    def local_xy_to_wgs84(self, xy_m: NDArray[Any]) -> FloatArray:
        """``(N, 2)`` local ``[x_m, y_m]`` to ``(N, 2)`` ``[lat_deg, lon_deg]`` (the planning contract's
        ``to_wgs84``; a bound method of a frame pickles with the frame).

        >>> GridFrame.centred(2, 2, 10.0, 45.0, 7.0).local_xy_to_wgs84(np.zeros((1, 2))).tolist()
        [[45.0, 7.0]]
        """
        xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
        lat, lon = self.local_to_wgs84(xy[:, 0], xy[:, 1])
        return np.column_stack([np.atleast_1d(lat), np.atleast_1d(lon)])

    # ------------------------------------------------------------------ serialisation
    def __getstate__(self) -> dict[str, Any]:
        # the cached rotation and pyproj objects are rebuilt on demand
        return {k: v for k, v in self.__dict__.items() if k in _FIELDS}
