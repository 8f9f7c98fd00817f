"""app.navigator.maps.formats: readers and writers of map data (adapter package: file I/O allowed).

Readers: GeoJSON (:mod:`.geojson`), ED-269 / ED-318 zones (:mod:`.ed269`), OSM PBF / GeoJSON
(:mod:`.osm`), census grids and population rasters (:mod:`.population`). Writers: GeoTIFF, PNG,
JSON statistics (:mod:`.outputs`). Ready-made demo areas: :mod:`.demo`.
The array maths lives in the pure core :mod:`app.riskmap.layers` / :mod:`app.riskmap.geometry`.
"""

from __future__ import annotations

from app.navigator.maps.formats.ed269 import parse_ed269, read_ed269
from app.navigator.maps.formats.exceptions import (
    MalformedED269Error,
    MalformedGeoJSONError,
    MapDataError,
    RasterFormatError,
    SourceOutsideAreaError,
)
from app.navigator.maps.formats.geojson import VectorFeature, parse_geojson, read_geojson, zones_from_geojson
from app.navigator.maps.formats.osm import (
    OsmFeatures,
    OsmLayers,
    osm_layers,
    read_osm_geojson_dir,
    read_osm_pbf,
)
from app.navigator.maps.formats.outputs import (
    ELOS_PER_H,
    MapBundle,
    compute_statistics,
    differential_map,
    map_version_id,
    render_preview,
    write_geotiff,
    write_map_bundle,
    write_png_preview,
    write_statistics_json,
)
from app.navigator.maps.formats.population import (
    CensusGrid,
    Raster,
    census_population_in,
    population_from_census,
    population_from_raster,
    read_census_grid,
    read_raster,
)

__all__ = [
    "ELOS_PER_H",
    "CensusGrid",
    "MalformedED269Error",
    "MalformedGeoJSONError",
    "MapBundle",
    "MapDataError",
    "OsmFeatures",
    "OsmLayers",
    "Raster",
    "RasterFormatError",
    "SourceOutsideAreaError",
    "VectorFeature",
    "census_population_in",
    "compute_statistics",
    "differential_map",
    "map_version_id",
    "osm_layers",
    "parse_ed269",
    "parse_geojson",
    "population_from_census",
    "population_from_raster",
    "read_census_grid",
    "read_ed269",
    "read_geojson",
    "read_osm_geojson_dir",
    "read_osm_pbf",
    "read_raster",
    "render_preview",
    "write_geotiff",
    "write_map_bundle",
    "write_png_preview",
    "write_statistics_json",
    "zones_from_geojson",
]
