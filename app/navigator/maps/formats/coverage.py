"""How much of a map a data source covers, and the refusal of a source that misses the map.

A source whose coordinates are in another CRS than the one it declares (the Milan census, in UTM
metres, relabelled EPSG:4326 or EPSG:3857) reads without error but lands far from the map, and the
layer it gives is zero everywhere: a map that says "safe everywhere". So every source's coverage,
the share of the map's cells whose centre holds data of the source, is measured, stored in the
map's statistics, and a source that covers no cell is refused. A census or raster *file* must also hold
the whole area inside its extent (:func:`require_cover`): beyond its edge it knows no one.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pyproj
import shapely
import shapely.errors

from app.navigator.maps.formats.exceptions import SourceOutsideAreaError
from app.navigator.maps.formats.osm import OsmFeatures
from app.navigator.maps.formats.population import CensusGrid, Raster
from app.riskmap.geometry import MapGeometry

__all__ = [
    "census_coverage",
    "extent_coverage",
    "osm_coverage",
    "raster_coverage",
    "require_cover",
    "require_overlap",
]

CRS84 = pyproj.CRS.from_user_input("OGC:CRS84")


def _centres_in(geometry: MapGeometry, crs: pyproj.CRS) -> tuple[np.ndarray, np.ndarray]:
    e, n = geometry.cell_centres_enu()
    with np.errstate(invalid="ignore"):
        x, y = geometry.to_crs(e.ravel(), n.ravel(), crs)
    return x, y


def census_coverage(geometry: MapGeometry, census: CensusGrid) -> float:
    """Share of the map's cells whose centre lies in a census cell (0 to 1).

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> east_half = shapely.box(9.0, 44.9, 9.1, 45.1)
    >>> census_coverage(g, CensusGrid(np.array([east_half]), np.array([5.0]), CRS84))
    0.5
    >>> census_coverage(g, CensusGrid(np.array([], dtype=object), np.array([]), CRS84))  # empty grid
    0.0
    """
    n_cells = geometry.rows * geometry.cols
    if census.polygons.size == 0:
        return 0.0
    x, y = _centres_in(geometry, census.crs)
    ok = np.isfinite(x) & np.isfinite(y)
    tree = shapely.STRtree(census.polygons)
    hit = tree.query(shapely.points(x[ok], y[ok]), predicate="intersects")
    return float(np.unique(hit[0]).size) / n_cells


def raster_coverage(geometry: MapGeometry, raster: Raster) -> float:
    """Share of the map's cells whose centre falls on a pixel of the raster holding data (0 to 1).

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> r = Raster(np.array([[1.0, -1.0]]), (0.1, 0.0, 8.9, 0.0, -0.2, 45.1), CRS84, -1.0)
    >>> raster_coverage(g, r)   # the west pixel holds data, the east one is nodata
    0.5
    """
    a, b, c, d, e, f = raster.transform
    x, y = _centres_in(geometry, raster.crs)
    det = a * e - b * d
    col = (e * (x - c) - b * (y - f)) / det
    row = (-d * (x - c) + a * (y - f)) / det
    ok = np.isfinite(col) & np.isfinite(row)
    rows, cols = raster.values.shape
    ok &= (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    ri, ci = np.floor(row[ok]).astype(np.int64), np.floor(col[ok]).astype(np.int64)
    v = raster.values[ri, ci]
    data = np.isfinite(v) if raster.nodata is None else np.isfinite(v) & (v != raster.nodata)
    return float(np.count_nonzero(data)) / (geometry.rows * geometry.cols)


def _osm_bounds(features: OsmFeatures) -> tuple[float, float, float, float] | None:
    geoms = [g for g, _ in features.buildings] + [g for g, _ in features.landcover]
    geoms += [g for g, _ in features.trees]
    if not geoms:
        return None
    x0, y0, x1, y1 = shapely.total_bounds(np.array(geoms, dtype=object))
    return float(x0), float(y0), float(x1), float(y1)


def osm_coverage(geometry: MapGeometry, features: OsmFeatures) -> float:
    """Share of the map's cells whose centre lies in the extent (bounding box) of the OSM features.

    An extract tells only where it has features, so its extent is their bounding box.

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> osm_coverage(g, OsmFeatures(buildings=[(shapely.box(8.9, 44.9, 9.1, 45.1), {})]))
    1.0
    >>> osm_coverage(g, OsmFeatures())   # nothing in the extract
    0.0
    """
    bounds = _osm_bounds(features)
    if bounds is None:
        return 0.0
    x, y = _centres_in(geometry, CRS84)
    inside = (x >= bounds[0]) & (x <= bounds[2]) & (y >= bounds[1]) & (y <= bounds[3])
    return float(np.count_nonzero(inside)) / (geometry.rows * geometry.cols)


def source_bounds(source: CensusGrid | Raster | OsmFeatures) -> tuple[tuple[float, ...] | None, pyproj.CRS]:
    """``((min_x, min_y, max_x, max_y) or None if empty, crs)`` of a source, in its own CRS."""
    if isinstance(source, CensusGrid):
        if source.polygons.size == 0:
            return None, source.crs
        return tuple(float(v) for v in shapely.total_bounds(source.polygons)), source.crs
    if isinstance(source, Raster):
        a, b, c, d, e, f = source.transform
        rows, cols = source.values.shape
        xs = [c + a * i + b * j for i in (0, cols) for j in (0, rows)]
        ys = [f + d * i + e * j for i in (0, cols) for j in (0, rows)]
        return (min(xs), min(ys), max(xs), max(ys)), source.crs
    return _osm_bounds(source), CRS84


def extent_coverage(geometry: MapGeometry, source: CensusGrid | Raster) -> float:
    """Share of the map's cells whose centre lies inside the extent of a census grid or raster file (0 to 1).

    The extent is the bounding box of the grid's cells or the raster's pixels, in the file's own CRS: a
    cell inside it without data (a nodata pixel, a gap between census cells) is the file's statement about
    that place; a cell outside it is a place the file says nothing about.

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> east_half = shapely.box(9.0, 44.9, 9.1, 45.1)
    >>> extent_coverage(g, CensusGrid(np.array([east_half]), np.array([5.0]), CRS84))
    0.5
    >>> extent_coverage(g, CensusGrid(np.array([], dtype=object), np.array([]), CRS84))  # empty grid
    0.0
    """
    bounds, crs = source_bounds(source)
    if bounds is None:
        return 0.0
    x, y = _centres_in(geometry, crs)
    with np.errstate(invalid="ignore"):
        inside = (x >= bounds[0]) & (x <= bounds[2]) & (y >= bounds[1]) & (y <= bounds[3])
    return float(np.count_nonzero(inside)) / (geometry.rows * geometry.cols)


def _area_bounds(geometry: MapGeometry) -> str:
    w, s, e, n = geometry.bounds_enu_m
    lon0, lat0, lon1, lat1 = geometry.wgs84_bounds()
    return (
        f"the area's is E {w:.0f}..{e:.0f} m, N {s:.0f}..{n:.0f} m "
        f"(lon {lon0:.5f}..{lon1:.5f}, lat {lat0:.5f}..{lat1:.5f})"
    )


def require_cover(
    geometry: MapGeometry, source: CensusGrid | Raster, coverage: float, *, field: str, label: str
) -> None:
    """Raise :class:`SourceOutsideAreaError` unless the file's extent holds every cell of the map.

    ``coverage`` is :func:`extent_coverage`. A census or raster file that covers only part of the area
    would give a layer of zero people beyond its edge — a map that says "safe" where nothing is known —
    so a job with such a file fails, naming the file's extent and the area's (in the map's CRS and in
    WGS84) and how much of the area lies outside the file. A file that covers none of it is refused by
    :func:`require_overlap`'s reason (the usual cause: a wrong declared CRS).

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> half = CensusGrid(np.array([shapely.box(9.0, 44.9, 9.1, 45.1)]), np.ones(1), CRS84)
    >>> require_cover(g, half, 0.5, field="sources.population", label="census x.geojson")
    Traceback (most recent call last):
    ...
    app.navigator.maps.formats.exceptions.SourceOutsideAreaError: sources.population: census x.geojson ...
    >>> require_cover(g, half, 1.0, field="sources.population", label="census x.geojson")  # covers all
    """
    if coverage >= 1.0:
        return
    if coverage <= 0.0:
        require_overlap(geometry, source, 0.0, field=field, label=label)
    bounds, crs = source_bounds(source)
    assert bounds is not None  # coverage > 0
    raise SourceOutsideAreaError(
        field,
        f"{label} does not cover the requested area ({100.0 * (1.0 - coverage):.0f} % of its cells lie "
        f"outside the file): {_extent_in_map(geometry, bounds, crs)}; {_area_bounds(geometry)}. "
        "Request an area inside the file's extent, or use a file that covers the whole area.",
    )


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _extent_in_map(geometry: MapGeometry, bounds: tuple[float, ...], crs: pyproj.CRS) -> str:
    box = shapely.segmentize(shapely.box(*bounds), max_segment_length=max(bounds[2] - bounds[0], 1e-9) / 16)
    try:
        with np.errstate(invalid="ignore", over="ignore"):
            enu: Any = geometry.geometry_to_enu(box, crs)
        w, s, e, n = (float(v) for v in shapely.bounds(enu))
    except (pyproj.exceptions.ProjError, shapely.errors.GEOSException):  # PROJ refuses the points
        w = s = e = n = float("nan")
    name = crs.to_string()
    src = f"x {_fmt(bounds[0])}..{_fmt(bounds[2])}, y {_fmt(bounds[1])}..{_fmt(bounds[3])} in {name}"
    if not all(np.isfinite(v) for v in (w, s, e, n)):
        return f"its extent ({src}) has no position in the map's CRS: outside the valid range of {name}"
    return f"its extent in the map's CRS is E {w:.0f}..{e:.0f} m, N {s:.0f}..{n:.0f} m ({src})"


def require_overlap(
    geometry: MapGeometry,
    source: CensusGrid | Raster | OsmFeatures,
    coverage: float,
    *,
    field: str,
    label: str,
) -> None:
    """Raise :class:`SourceOutsideAreaError` if ``coverage`` is 0: the source misses the map.

    The reason names the source, its extent in the map's CRS (local ENU metres from the map's
    centre, the CRS of the map's GeoTIFF) and the area's bounds, in that CRS and in WGS84.

    Examples
    --------
    >>> g = MapGeometry(rows=2, cols=2, cell_size_m=10.0, anchor_lat_deg=45.0, anchor_lon_deg=9.0)
    >>> far = CensusGrid(np.array([shapely.box(477000.0, 5042500.0, 477500.0, 5043000.0)]), np.ones(1), CRS84)
    >>> require_overlap(g, far, 0.0, field="sources.population", label="census x.geojson")
    Traceback (most recent call last):
    ...
    app.navigator.maps.formats.exceptions.SourceOutsideAreaError: sources.population: census x.geojson ...
    >>> require_overlap(g, far, 0.25, field="sources.population", label="census x.geojson")  # overlaps
    """
    if coverage > 0.0:
        return
    bounds, crs = source_bounds(source)
    area = _area_bounds(geometry)
    extent = "it holds no features" if bounds is None else _extent_in_map(geometry, bounds, crs)
    raise SourceOutsideAreaError(
        field,
        f"{label} does not overlap the requested area (it covers none of its cells): {extent}; {area}. "
        "Is the file's declared CRS the one its coordinates are in?",
    )
