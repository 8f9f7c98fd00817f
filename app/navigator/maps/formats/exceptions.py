"""Typed exceptions of ``app.navigator.maps.formats`` (file formats). All name the failing ``field``
and ``reason``.

They subclass :class:`app.riskmap.exceptions.MapInputError`, so one ``except MapInputError`` catches
every map-input problem (geometry, CRS, limits, file content).
"""

from __future__ import annotations

from app.riskmap.exceptions import MapInputError

__all__ = [
    "MalformedED269Error",
    "MalformedGeoJSONError",
    "MapDataError",
    "RasterFormatError",
    "SourceOutsideAreaError",
]


class MapDataError(MapInputError):
    """A map-data file or document is malformed."""


class MalformedGeoJSONError(MapDataError):
    """A GeoJSON document does not follow RFC 7946 (wrong type, missing member, bad coordinates)."""


class MalformedED269Error(MapDataError):
    """A EUROCAE ED-269 (or ED-318) UAS geographical zone document is malformed."""


class RasterFormatError(MapDataError):
    """A raster file cannot be read or lacks a CRS / transform."""


class SourceOutsideAreaError(MapDataError):
    """A data source (census grid, raster, OSM extract) does not overlap the requested area.

    Usually a file whose coordinates are in another CRS than the one it declares; the reason gives
    the source's extent and the area's, both in the map's CRS.
    """
