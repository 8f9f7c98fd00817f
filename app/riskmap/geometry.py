"""Map geometry: the grid of square cells, its local ENU frame and its WGS84 anchor (thesis §3.2.1).

Conventions
-----------
* The map is ``rows x cols`` square cells of ``cell_size_m`` metres.
* Local frame: **ENU** metres (x = east, y = north), origin at the **centre of the map**, which is
  the WGS84 anchor ``(anchor_lat_deg, anchor_lon_deg)`` (the thesis puts the local frame at the map
  centre, §3.2.1; it uses NED, we use ENU: north = -NED down-rotated, i.e. ``north_m = x_NED``,
  ``east_m = y_NED``).
* The local plane is a transverse-Mercator projection centred on the anchor (scale 1 at the
  anchor, computed by PROJ through pyproj). Within 5 km of the anchor its scale error is below
  3e-7, so local distances equal geodesic distances to well under a millimetre per kilometre.
* Cell indices: **row 0 is the north edge, column 0 the west edge** (the GeoTIFF convention).
  Cell ``(r, c)`` has its centre at ``east_m = (c + 0.5) * cell_size_m - width_m / 2`` and
  ``north_m = height_m / 2 - (r + 0.5) * cell_size_m``.

The conversions between cells, local ENU metres and WGS84 are those of the map's
:attr:`MapGeometry.frame`, the :class:`~app.navigation.frame.GridFrame` every CloudNav map and planner
shares (origin at the centre, row 0 north, anchored at the centre); :attr:`MapGeometry.planning_frame`
is the same grid with the planning contract's origin (the south-west corner).

Everything here is pure array maths (numpy, pyproj, shapely): no file I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
import pyproj
import shapely
from numpy.typing import ArrayLike, NDArray
from pyproj.exceptions import CRSError
from shapely.geometry.base import BaseGeometry

from app.navigation.frame import GridFrame
from app.riskmap.exceptions import InvalidGeometryError, MapInputError, MapTooLargeError, UnknownCRSError

__all__ = ["MapGeometry", "parse_crs"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def parse_crs(crs: Any, field: str = "crs") -> pyproj.CRS:
    """Return a :class:`pyproj.CRS` for any pyproj-accepted input, else raise :class:`UnknownCRSError`.

    Examples
    --------
    >>> parse_crs("EPSG:32632").to_epsg()
    32632
    """
    if isinstance(crs, pyproj.CRS):
        return crs
    try:
        return pyproj.CRS.from_user_input(crs)
    except (CRSError, TypeError, ValueError) as exc:
        raise UnknownCRSError(field, f"unknown coordinate reference system {crs!r}") from exc


def _check_positive(value: float, field: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise MapInputError(field, f"must be a finite number > 0, got {value!r}")


def _check_limits(
    rows: int, cols: int, cell_size_m: float, max_cells: int | None, max_area_m2: float | None
) -> None:
    if max_cells is not None and rows * cols > max_cells:
        raise MapTooLargeError(
            "cell_count", f"{rows} x {cols} = {rows * cols} cells exceeds maximum {max_cells}"
        )
    area = rows * cols * cell_size_m**2
    if max_area_m2 is not None and area > max_area_m2:
        raise MapTooLargeError("area_m2", f"{area:.0f} m2 exceeds maximum {max_area_m2:.0f} m2")


@dataclass(frozen=True)
class MapGeometry:
    """Geometry of a risk map and of each of its layers.

    Parameters
    ----------
    rows, cols : int
        Number of cells north-south (rows) and east-west (cols); row 0 is the north edge.
    cell_size_m : float
        Side of the square cells [m].
    anchor_lat_deg, anchor_lon_deg : float
        WGS84 position of the map centre, which is the origin of the local ENU frame.

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=4, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=7.0)
    >>> [float(v) for v in g.cell_to_enu(0, 0)]
    [-15.0, 5.0]
    >>> [int(v) for v in g.enu_to_cell(-15.0, 5.0)]
    [0, 0]
    >>> g.contains_cell(2, 0)   # degenerate: just outside the south edge
    array(False)
    """

    rows: int
    cols: int
    cell_size_m: float
    anchor_lat_deg: float
    anchor_lon_deg: float

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            v = getattr(self, name)
            if not isinstance(v, int | np.integer) or isinstance(v, bool) or v < 1:
                raise MapInputError(name, f"must be an integer >= 1, got {v!r}")
        _check_positive(self.cell_size_m, "cell_size_m")
        if not (math.isfinite(self.anchor_lat_deg) and -85.0 <= self.anchor_lat_deg <= 85.0):
            raise MapInputError("anchor_lat_deg", f"must be in [-85, 85], got {self.anchor_lat_deg!r}")
        if not (math.isfinite(self.anchor_lon_deg) and -180.0 <= self.anchor_lon_deg <= 180.0):
            raise MapInputError("anchor_lon_deg", f"must be in [-180, 180], got {self.anchor_lon_deg!r}")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_wgs84_bbox(
        cls,
        min_lon_deg: float,
        min_lat_deg: float,
        max_lon_deg: float,
        max_lat_deg: float,
        cell_size_m: float,
        *,
        max_cells: int | None = None,
        max_area_m2: float | None = None,
    ) -> MapGeometry:
        """Smallest grid, centred on the bbox, that covers a WGS84 lon/lat bounding box.

        Raises :class:`InvalidGeometryError` for a degenerate bbox and :class:`MapTooLargeError`
        when the grid would exceed ``max_cells`` or ``max_area_m2``.

        Examples
        --------
        >>> g = MapGeometry.from_wgs84_bbox(7.0, 45.0, 7.01, 45.01, 100.0)
        >>> g.shape
        (12, 8)
        """
        if not all(math.isfinite(v) for v in (min_lon_deg, min_lat_deg, max_lon_deg, max_lat_deg)):
            raise InvalidGeometryError("bbox", "coordinates must be finite")
        if not (min_lon_deg < max_lon_deg and min_lat_deg < max_lat_deg):
            raise InvalidGeometryError("bbox", "min must be < max on both axes (empty bbox)")
        poly = shapely.box(min_lon_deg, min_lat_deg, max_lon_deg, max_lat_deg)
        return cls.from_wgs84_polygon(poly, cell_size_m, max_cells=max_cells, max_area_m2=max_area_m2)

    @classmethod
    def from_wgs84_polygon(
        cls,
        polygon_lonlat: BaseGeometry,
        cell_size_m: float,
        *,
        max_cells: int | None = None,
        max_area_m2: float | None = None,
    ) -> MapGeometry:
        """Smallest grid covering a WGS84 (lon, lat) polygon; the anchor is the centre of its extent.

        Raises :class:`InvalidGeometryError` for an empty, non-polygonal or self-intersecting polygon.
        """
        _check_positive(cell_size_m, "cell_size_m")
        if not isinstance(polygon_lonlat, BaseGeometry) or polygon_lonlat.geom_type not in (
            "Polygon",
            "MultiPolygon",
        ):
            raise InvalidGeometryError("polygon", "must be a shapely Polygon or MultiPolygon")
        if polygon_lonlat.is_empty:
            raise InvalidGeometryError("polygon", "is empty")
        if not polygon_lonlat.is_valid:
            raise InvalidGeometryError("polygon", f"is invalid: {shapely.is_valid_reason(polygon_lonlat)}")
        if polygon_lonlat.area == 0.0:
            raise InvalidGeometryError("polygon", "has zero area")
        lon0, lat0, lon1, lat1 = polygon_lonlat.bounds
        if lat0 < -85.0 or lat1 > 85.0 or lon0 < -180.0 or lon1 > 180.0:
            raise InvalidGeometryError("polygon", "coordinates must be lon in [-180,180], lat in [-85,85]")
        # densify so the projected extent includes curved edges, then centre the grid on that extent
        dense = shapely.segmentize(polygon_lonlat, max_segment_length=0.002)
        lonlat = shapely.get_coordinates(dense)
        anchor_lat, anchor_lon = 0.5 * (lat0 + lat1), 0.5 * (lon0 + lon1)
        for _ in range(2):
            probe = cls(1, 1, cell_size_m, anchor_lat, anchor_lon)
            e, n = probe.wgs84_to_enu(lonlat[:, 1], lonlat[:, 0])
            ce, cn = 0.5 * (e.min() + e.max()), 0.5 * (n.min() + n.max())
            lat_c, lon_c = probe.enu_to_wgs84(ce, cn)
            anchor_lat, anchor_lon = float(lat_c), float(lon_c)
        probe = cls(1, 1, cell_size_m, anchor_lat, anchor_lon)
        e, n = probe.wgs84_to_enu(lonlat[:, 1], lonlat[:, 0])
        half_w = float(np.max(np.abs(e)))
        half_h = float(np.max(np.abs(n)))
        cols = max(1, math.ceil(2.0 * half_w / cell_size_m - 1e-9))
        rows = max(1, math.ceil(2.0 * half_h / cell_size_m - 1e-9))
        _check_limits(rows, cols, cell_size_m, max_cells, max_area_m2)
        return cls(rows, cols, float(cell_size_m), anchor_lat, anchor_lon)

    def check_limits(self, *, max_cells: int | None = None, max_area_m2: float | None = None) -> None:
        """Raise :class:`MapTooLargeError` if the map exceeds ``max_cells`` or ``max_area_m2``."""
        _check_limits(self.rows, self.cols, self.cell_size_m, max_cells, max_area_m2)

    # ------------------------------------------------------------------ derived properties
    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``: the shape of every layer array."""
        return (self.rows, self.cols)

    @property
    def cell_area_m2(self) -> float:
        """Area of one cell [m2]."""
        return self.cell_size_m * self.cell_size_m

    @property
    def width_m(self) -> float:
        """East-west extent [m]."""
        return self.cols * self.cell_size_m

    @property
    def height_m(self) -> float:
        """North-south extent [m]."""
        return self.rows * self.cell_size_m

    @property
    def bounds_enu_m(self) -> tuple[float, float, float, float]:
        """``(west, south, east, north)`` edges in local ENU metres."""
        return (-self.width_m / 2, -self.height_m / 2, self.width_m / 2, self.height_m / 2)

    @cached_property
    def frame(self) -> GridFrame:
        """The map's grid frame: local ENU origin at the map centre, row 0 north, WGS84 anchor.

        >>> MapGeometry(2, 4, 10.0, 45.0, 7.0).frame.origin_x_m
        -20.0
        """
        return GridFrame.centred(int(self.rows), int(self.cols), float(self.cell_size_m),
                                 float(self.anchor_lat_deg), float(self.anchor_lon_deg))

    @cached_property
    def planning_frame(self) -> GridFrame:
        """The same grid in the planning contract's local frame (origin at the south-west corner, the
        anchor still at the centre): what :class:`app.navigation.contract.PlanningProblem` plans in.

        >>> f = MapGeometry(2, 4, 10.0, 45.0, 7.0).planning_frame
        >>> [float(v) for v in f.cell_to_local(0, 0)], f.local_xy_to_wgs84([[20.0, 10.0]]).tolist()
        ([5.0, 15.0], [[45.0, 7.0]])
        """
        return self.frame.with_origin_at_corner()

    @property
    def local_crs(self) -> pyproj.CRS:
        """The projected CRS of the local ENU plane (transverse Mercator on the anchor, WGS84)."""
        crs: pyproj.CRS = self.frame.local_crs
        return crs

    def geotransform(self) -> tuple[float, float, float, float, float, float]:
        """Affine transform ``(a, b, c, d, e, f)`` from (col, row) pixel corner to local-CRS metres.

        ``x = a*col + b*row + c``, ``y = d*col + e*row + f`` (rasterio ``Affine`` order), row 0 north.
        """
        w, _, _, n = self.bounds_enu_m
        return (self.cell_size_m, 0.0, w, 0.0, -self.cell_size_m, n)

    def footprint_enu(self) -> shapely.Polygon:
        """The map's outline as a shapely polygon in local ENU metres."""
        return shapely.box(*self.bounds_enu_m)

    # ------------------------------------------------------------------ conversions
    def cell_to_enu(self, row: ArrayLike, col: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Centre of cell(s) ``(row, col)`` in local ENU metres (fractional indices allowed)."""
        return self.frame.cell_to_local(row, col)

    def enu_to_cell_float(self, east_m: ArrayLike, north_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Continuous ``(row, col)`` of ENU points; cell centres are at integer values."""
        return self.frame.local_to_cell_float(east_m, north_m)

    def enu_to_cell(self, east_m: ArrayLike, north_m: ArrayLike) -> tuple[IntArray, IntArray]:
        """Index ``(row, col)`` of the cell holding ENU points (may be outside: see ``contains_cell``)."""
        return self.frame.local_to_cell(east_m, north_m)

    def contains_cell(self, row: ArrayLike, col: ArrayLike) -> NDArray[np.bool_]:
        """True where ``(row, col)`` is a cell of this map."""
        return self.frame.contains_cell(row, col)

    def enu_to_wgs84(self, east_m: ArrayLike, north_m: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local ENU metres to WGS84 ``(lat_deg, lon_deg)``."""
        return self.frame.tm_to_wgs84(east_m, north_m)

    def wgs84_to_enu(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """WGS84 ``(lat_deg, lon_deg)`` to local ENU metres."""
        return self.frame.wgs84_to_tm(lat_deg, lon_deg)

    def cell_to_wgs84(self, row: ArrayLike, col: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Centre of cell(s) as WGS84 ``(lat_deg, lon_deg)``."""
        return self.frame.cell_to_wgs84(row, col)

    def wgs84_to_cell(self, lat_deg: ArrayLike, lon_deg: ArrayLike) -> tuple[IntArray, IntArray]:
        """Cell ``(row, col)`` holding WGS84 points."""
        return self.frame.wgs84_to_cell(lat_deg, lon_deg)

    def to_crs(self, east_m: ArrayLike, north_m: ArrayLike, crs: Any) -> tuple[FloatArray, FloatArray]:
        """Local ENU metres to ``(x, y)`` of a CRS (axis order x=east/lon, y=north/lat).

        Raises :class:`UnknownCRSError` for a CRS PROJ does not know.
        """
        t = pyproj.Transformer.from_crs(self.local_crs, parse_crs(crs), always_xy=True)
        x, y = t.transform(np.asarray(east_m, float), np.asarray(north_m, float))
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)

    def from_crs(self, x: ArrayLike, y: ArrayLike, crs: Any) -> tuple[FloatArray, FloatArray]:
        """``(x, y)`` of a CRS (x=east/lon, y=north/lat) to local ENU metres."""
        t = pyproj.Transformer.from_crs(parse_crs(crs), self.local_crs, always_xy=True)
        e, n = t.transform(np.asarray(x, float), np.asarray(y, float))
        return np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)

    def geometry_to_enu(self, geom: Any, crs: Any = "EPSG:4326") -> Any:
        """Reproject shapely geometry (or an array of them) from ``crs`` (x=lon/east) to local ENU."""
        if isinstance(crs, str) and crs.upper() in ("EPSG:4326", "OGC:CRS84"):
            frame = self.frame

            def _lonlat(xy: FloatArray) -> FloatArray:
                return np.column_stack(frame.wgs84_to_tm(xy[:, 1], xy[:, 0]))

            return shapely.transform(geom, _lonlat)
        t = pyproj.Transformer.from_crs(parse_crs(crs), self.local_crs, always_xy=True)

        def _f(xy: FloatArray) -> FloatArray:
            x, y = t.transform(xy[:, 0], xy[:, 1])
            return np.column_stack([x, y])

        return shapely.transform(geom, _f)

    def enu_geometry_to_crs(self, geom: Any, crs: Any = "EPSG:4326") -> Any:
        """Reproject shapely geometry from local ENU to ``crs`` (x=lon/east)."""
        t = pyproj.Transformer.from_crs(self.local_crs, parse_crs(crs), always_xy=True)

        def _f(xy: FloatArray) -> FloatArray:
            x, y = t.transform(xy[:, 0], xy[:, 1])
            return np.column_stack([x, y])

        return shapely.transform(geom, _f)

    def cell_centres_enu(self) -> tuple[FloatArray, FloatArray]:
        """``(east_m, north_m)`` arrays of shape ``(rows, cols)`` with every cell centre."""
        r, c = np.meshgrid(np.arange(self.rows), np.arange(self.cols), indexing="ij")
        return self.cell_to_enu(r, c)

    def wgs84_bounds(self) -> tuple[float, float, float, float]:
        """``(min_lon, min_lat, max_lon, max_lat)`` of the map outline (edges densified)."""
        outline = shapely.segmentize(self.footprint_enu(), max_segment_length=max(self.cell_size_m, 10.0))
        xy = shapely.get_coordinates(outline)
        lat, lon = self.enu_to_wgs84(xy[:, 0], xy[:, 1])
        return float(lon.min()), float(lat.min()), float(lon.max()), float(lat.max())

    # ------------------------------------------------------------------ serialisation
    def to_dict(self) -> dict[str, float | int]:
        """Plain JSON-able dict of the defining fields (inverse: ``MapGeometry(**d)``)."""
        return {
            "rows": int(self.rows),
            "cols": int(self.cols),
            "cell_size_m": float(self.cell_size_m),
            "anchor_lat_deg": float(self.anchor_lat_deg),
            "anchor_lon_deg": float(self.anchor_lon_deg),
        }

    def __getstate__(self) -> dict[str, Any]:
        # drop cached pyproj objects: they are rebuilt on demand
        return {k: v for k, v in self.__dict__.items() if k in self.to_dict()}
