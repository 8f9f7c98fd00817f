"""Population inputs: the ISTAT census grid (GeoJSON polygons) and WorldPop-style GeoTIFF rasters."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pyproj
import rasterio
import shapely
from numpy.typing import NDArray
from rasterio.errors import RasterioIOError

from app.navigator.maps.formats.exceptions import MalformedGeoJSONError, RasterFormatError
from app.navigator.maps.formats.geojson import load_json, parse_geojson
from app.riskmap.geometry import MapGeometry, parse_crs
from app.riskmap.layers import area_weighted_density, resample_raster

__all__ = [
    "CensusGrid",
    "Raster",
    "census_population_in",
    "population_from_census",
    "population_from_raster",
    "read_census_grid",
    "read_raster",
]


@dataclass(frozen=True)
class CensusGrid:
    """Census cells (polygons in ``crs``) with the number of people in each."""

    polygons: NDArray[Any]
    population: NDArray[np.float64]
    crs: pyproj.CRS


def read_census_grid(source: Any, *, population_field: str = "population") -> CensusGrid:
    """Read a census grid GeoJSON (e.g. ISTAT 2021 500 m, EPSG:32632, field ``population``).

    Raises :class:`MalformedGeoJSONError` naming ``features[i].properties.<field>`` when a count is
    missing, negative or not a number.
    """
    feats, crs = parse_geojson(load_json(source))
    pops = np.empty(len(feats))
    for i, f in enumerate(feats):
        v = f.properties.get(population_field)
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) or v < 0:
            raise MalformedGeoJSONError(
                f"features[{i}].properties.{population_field}", f"must be a number >= 0, got {v!r}"
            )
        if f.geometry.geom_type not in ("Polygon", "MultiPolygon"):
            raise MalformedGeoJSONError(f"features[{i}].geometry.type", "census cells must be polygons")
        pops[i] = float(v)
    polys = np.array([f.geometry for f in feats], dtype=object)
    return CensusGrid(polys, pops, crs)


def _subset_to_map(geometry: MapGeometry, polys: NDArray[Any], crs: pyproj.CRS) -> NDArray[np.int64]:
    outline = shapely.segmentize(geometry.footprint_enu(), max_segment_length=geometry.cell_size_m * 4)
    outline_src = geometry.enu_geometry_to_crs(outline, crs)
    tree = shapely.STRtree(polys)
    return np.asarray(tree.query(outline_src, predicate="intersects"), dtype=np.int64)


def population_from_census(geometry: MapGeometry, census: CensusGrid) -> NDArray[np.float64]:
    """Population density layer D [people/m2] by area-weighted resampling of a census grid (§3.2.2).

    Each census cell's people spread uniformly over its area (measured in the local ENU plane), so
    the people on the map equal the census people inside the map's outline.
    """
    idx = _subset_to_map(geometry, census.polygons, census.crs)
    if idx.size == 0:
        return np.zeros(geometry.shape)
    polys_enu = geometry.geometry_to_enu(census.polygons[idx], census.crs)
    dens = census.population[idx] / shapely.area(polys_enu)
    return area_weighted_density(geometry, polys_enu, dens)


def census_population_in(geometry: MapGeometry, census: CensusGrid) -> float:
    """People of the census inside the map outline (independent check of the resampling).

    Computed cell by cell as population x (area of the cell inside the outline / cell area), in the
    census' own CRS.
    """
    outline = shapely.segmentize(geometry.footprint_enu(), max_segment_length=geometry.cell_size_m)
    outline_src = geometry.enu_geometry_to_crs(outline, census.crs)
    inter = shapely.area(shapely.intersection(census.polygons, outline_src))
    return float(np.sum(census.population * inter / shapely.area(census.polygons)))


@dataclass(frozen=True)
class Raster:
    """A single-band georeferenced raster: values, GDAL/rasterio affine ``(a, b, c, d, e, f)``, CRS."""

    values: NDArray[np.float64]
    transform: tuple[float, float, float, float, float, float]
    crs: pyproj.CRS
    nodata: float | None


def read_raster(path: str | Path, band: int = 1) -> Raster:
    """Read one band of a GeoTIFF (or any GDAL raster) with rasterio."""
    try:
        with rasterio.open(path) as ds:
            if ds.crs is None:
                raise RasterFormatError(f"{path}.crs", "raster has no CRS")
            if band < 1 or band > ds.count:
                raise RasterFormatError("band", f"must be in 1..{ds.count}, got {band}")
            vals = ds.read(band).astype(np.float64)
            t = ds.transform
            crs = parse_crs(ds.crs.to_wkt(), f"{path}.crs")
            nodata = None if ds.nodata is None else float(ds.nodata)
    except RasterioIOError as exc:
        raise RasterFormatError(str(path), f"cannot open raster: {exc}") from exc
    return Raster(vals, (t.a, t.b, t.c, t.d, t.e, t.f), crs, nodata)


def population_from_raster(
    geometry: MapGeometry, raster: Raster, *, kind: Literal["count", "density"] = "count"
) -> NDArray[np.float64]:
    """Population density D [people/m2] from a people-per-pixel raster (WorldPop) or a density raster.

    ``kind="count"``: pixel values are people per pixel (conserved); ``"density"``: people/m2.
    """
    return resample_raster(
        geometry,
        raster.values,
        raster.transform,
        raster.crs,
        kind=kind,
        nodata=raster.nodata,
    )
