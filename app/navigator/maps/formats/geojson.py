"""GeoJSON reading with validation (RFC 7946, plus the legacy ``crs`` member used by GDAL exports)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import shapely
from shapely.geometry import shape
from shapely.geometry.base import BaseGeometry

from app.navigator.maps.formats.exceptions import MalformedGeoJSONError, MapDataError
from app.riskmap.exceptions import InvalidGeometryError
from app.riskmap.geometry import parse_crs
from app.riskmap.layers import AirspaceZone, VerticalLimit

__all__ = ["VectorFeature", "load_json", "parse_geojson", "read_geojson", "zones_from_geojson"]

_GEOMETRY_TYPES = frozenset(
    {"Point", "MultiPoint", "LineString", "MultiLineString", "Polygon", "MultiPolygon", "GeometryCollection"}
)
CRS84 = pyproj.CRS.from_user_input("OGC:CRS84")


@dataclass(frozen=True)
class VectorFeature:
    """One GeoJSON feature: shapely geometry in the document's CRS (x = lon/east) and its properties."""

    geometry: BaseGeometry
    properties: Mapping[str, Any] = field(default_factory=dict)


def load_json(source: str | Path | Mapping[str, Any], field_name: str | None = None) -> Any:
    """A parsed JSON document from a path, a JSON string or an already-parsed mapping.

    ``field_name`` names the document in errors (default: the path of a file, else ``document``).
    Every reader of this package decodes its text here.

    Raises
    ------
    MapDataError
        If a file is not UTF-8 text (RFC 8259 requires UTF-8), naming the file and the first bad byte.
    MalformedGeoJSONError
        If the text is not valid JSON.

    Examples
    --------
    >>> load_json('{"type": "FeatureCollection", "features": []}')["features"]
    []
    """
    if isinstance(source, Mapping):
        return source
    text: str
    if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith(("{", "["))):
        path = Path(source)
        field_name = str(path) if field_name is None else field_name
        raw = path.read_bytes()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MapDataError(
                field_name,
                f"is not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start} is invalid); "
                "JSON and GeoJSON files must be UTF-8 (RFC 8259): re-save the file as UTF-8",
            ) from exc
    else:
        text = source
    field_name = "document" if field_name is None else field_name
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise MalformedGeoJSONError(field_name, f"is not valid JSON: {exc.msg} at line {exc.lineno}") from exc


def _check_positions(coords: Any, where: str, depth: int) -> None:
    """Check nesting depth and that every position is 2-3 finite numbers."""
    if depth == 0:
        if not isinstance(coords, list | tuple) or not 2 <= len(coords) <= 4:
            raise MalformedGeoJSONError(where, "a position must be an array of 2 or 3 numbers")
        for v in coords:
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise MalformedGeoJSONError(where, f"position holds a non-finite or non-numeric value {v!r}")
        return
    if not isinstance(coords, list | tuple):
        raise MalformedGeoJSONError(where, "must be an array")
    for i, c in enumerate(coords):
        _check_positions(c, f"{where}[{i}]", depth - 1)


_DEPTH = {"Point": 0, "MultiPoint": 1, "LineString": 1, "MultiLineString": 2, "Polygon": 2, "MultiPolygon": 3}


def parse_geometry(obj: Any, where: str, *, validate: bool = True) -> BaseGeometry:
    """Validated shapely geometry from a GeoJSON geometry object (``where`` names it in errors)."""
    if not isinstance(obj, Mapping):
        raise MalformedGeoJSONError(where, "must be a GeoJSON geometry object")
    gtype = obj.get("type")
    if gtype not in _GEOMETRY_TYPES:
        raise MalformedGeoJSONError(f"{where}.type", f"unknown geometry type {gtype!r}")
    if gtype == "GeometryCollection":
        parts = obj.get("geometries")
        if not isinstance(parts, list):
            raise MalformedGeoJSONError(f"{where}.geometries", "must be an array")
        return shapely.GeometryCollection(
            [parse_geometry(p, f"{where}.geometries[{i}]", validate=validate) for i, p in enumerate(parts)]
        )
    if "coordinates" not in obj:
        raise MalformedGeoJSONError(f"{where}.coordinates", "is missing")
    coords = obj["coordinates"]
    _check_positions(coords, f"{where}.coordinates", _DEPTH[str(gtype)])
    if gtype in ("Polygon", "MultiPolygon"):
        rings = [coords] if gtype == "Polygon" else coords
        for p, poly in enumerate(rings):
            for r, ring in enumerate(poly):
                loc = f"{where}.coordinates[{r}]" if gtype == "Polygon" else f"{where}.coordinates[{p}][{r}]"
                if len(ring) < 4:
                    raise MalformedGeoJSONError(loc, f"a linear ring needs >= 4 positions, has {len(ring)}")
                if list(ring[0][:2]) != list(ring[-1][:2]):
                    raise MalformedGeoJSONError(loc, "a linear ring must be closed (first == last position)")
    try:
        geom = shape(obj)
    except (ValueError, TypeError, AttributeError, IndexError, shapely.errors.GEOSException) as exc:
        raise MalformedGeoJSONError(f"{where}.coordinates", f"cannot build geometry: {exc}") from exc
    if validate and geom.geom_type in ("Polygon", "MultiPolygon"):
        if geom.is_empty or (geom.area == 0.0 and geom.is_valid):
            raise InvalidGeometryError(where, "polygon is empty or has zero area")
        if not geom.is_valid:
            raise InvalidGeometryError(where, f"polygon is invalid: {shapely.is_valid_reason(geom)}")
    return geom


def _doc_crs(doc: Mapping[str, Any]) -> pyproj.CRS:
    crs = doc.get("crs")
    if crs is None:
        return CRS84
    if not isinstance(crs, Mapping) or not isinstance(crs.get("properties"), Mapping):
        raise MalformedGeoJSONError("crs", "must be {'type': 'name', 'properties': {'name': ...}}")
    name = crs["properties"].get("name")
    if not isinstance(name, str):
        raise MalformedGeoJSONError("crs.properties.name", "must be a string")
    if name.replace("::", ":").upper().endswith(("CRS84", "OGC:1.3:CRS84")):
        return CRS84
    return parse_crs(name, "crs.properties.name")


def parse_geojson(
    doc: Any, *, validate_polygons: bool = True, repair_polygons: bool = False
) -> tuple[list[VectorFeature], pyproj.CRS]:
    """Features and CRS of a GeoJSON FeatureCollection, Feature or bare geometry.

    Raises :class:`MalformedGeoJSONError` naming the failing member (``features[3].geometry.type``),
    :class:`InvalidGeometryError` for empty or self-intersecting polygons (unless
    ``repair_polygons``: they are then fixed with ``shapely.make_valid``), :class:`UnknownCRSError`.
    Features with a null geometry are skipped (RFC 7946 allows them).

    Examples
    --------
    >>> feats, crs = parse_geojson({"type": "Point", "coordinates": [7.0, 45.0]})
    >>> feats[0].geometry.wkt, crs.name
    ('POINT (7 45)', 'WGS 84 (CRS84)')
    """
    if not isinstance(doc, Mapping):
        raise MalformedGeoJSONError("document", "must be a JSON object")
    dtype = doc.get("type")
    crs = _doc_crs(doc)
    validate = validate_polygons and not repair_polygons
    if dtype in _GEOMETRY_TYPES:
        return [VectorFeature(parse_geometry(doc, "geometry", validate=validate), {})], crs
    if dtype == "Feature":
        items: list[Any] = [doc]
        prefix = "feature"
    elif dtype == "FeatureCollection":
        items = doc.get("features")  # type: ignore[assignment]
        if not isinstance(items, list):
            raise MalformedGeoJSONError("features", "must be an array")
        prefix = "features"
    else:
        raise MalformedGeoJSONError(
            "type", f"must be FeatureCollection, Feature or a geometry, got {dtype!r}"
        )
    out: list[VectorFeature] = []
    for i, f in enumerate(items):
        where = prefix if prefix == "feature" else f"features[{i}]"
        if not isinstance(f, Mapping) or f.get("type") != "Feature":
            raise MalformedGeoJSONError(f"{where}.type", "must be 'Feature'")
        if "geometry" not in f:
            raise MalformedGeoJSONError(f"{where}.geometry", "is missing")
        props = f.get("properties")
        if props is not None and not isinstance(props, Mapping):
            raise MalformedGeoJSONError(f"{where}.properties", "must be an object or null")
        if f["geometry"] is None:
            continue
        g = parse_geometry(f["geometry"], f"{where}.geometry", validate=validate)
        if repair_polygons and g.geom_type in ("Polygon", "MultiPolygon") and not g.is_valid:
            g = shapely.make_valid(g)
        out.append(VectorFeature(g, dict(props or {})))
    return out, crs


def read_geojson(path: str | Path, **kwargs: Any) -> tuple[list[VectorFeature], pyproj.CRS]:
    """:func:`parse_geojson` of a file."""
    return parse_geojson(load_json(Path(path), str(path)), **kwargs)


def _limit(props: Mapping[str, Any], key: str, default: float, where: str) -> float:
    v = props.get(key)
    if v is None:
        return default
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) or v == math.inf):
        raise MalformedGeoJSONError(f"{where}.properties.{key}", f"must be a number, got {v!r}")
    return float(v)


def zones_from_geojson(doc: Any, *, id_prefix: str = "zone") -> list[AirspaceZone]:
    """No-fly zones from GeoJSON polygons (e.g. operator-defined zones, §3.2.5).

    Optional feature properties: ``id``/``identifier``, ``name``, ``lower_m``/``upper_m`` (metres,
    default 0 and unlimited), ``reference`` (``AGL`` default, ``AMSL``), ``restriction``
    (``PROHIBITED`` default). Non-polygon features raise. Coordinates are reprojected to WGS84.
    """
    feats, crs = parse_geojson(load_json(doc))
    to_ll = pyproj.Transformer.from_crs(crs, CRS84, always_xy=True)

    def _f(xy: np.ndarray) -> np.ndarray:
        x, y = to_ll.transform(xy[:, 0], xy[:, 1])
        return np.column_stack([x, y])

    zones: list[AirspaceZone] = []
    for i, f in enumerate(feats):
        where = f"features[{i}]"
        if f.geometry.geom_type not in ("Polygon", "MultiPolygon"):
            raise InvalidGeometryError(
                f"{where}.geometry", f"a zone must be a polygon, got {f.geometry.geom_type}"
            )
        p = f.properties
        ref = str(p.get("reference", "AGL")).upper()
        if ref not in ("AGL", "AMSL", "WGS84"):
            raise MalformedGeoJSONError(
                f"{where}.properties.reference", f"must be AGL, AMSL or WGS84, got {ref!r}"
            )
        lo = _limit(p, "lower_m", 0.0, where)
        hi = _limit(p, "upper_m", math.inf, where)
        if hi < lo:
            raise MalformedGeoJSONError(f"{where}.properties.upper_m", f"upper {hi} is below lower {lo}")
        zones.append(
            AirspaceZone(
                identifier=str(p.get("identifier", p.get("id", f"{id_prefix}-{i}"))),
                polygon_lonlat=shapely.transform(f.geometry, _f) if not crs.equals(CRS84) else f.geometry,
                lower=VerticalLimit(lo, ref),  # type: ignore[arg-type]
                upper=VerticalLimit(hi, ref),  # type: ignore[arg-type]
                restriction=str(p.get("restriction", "PROHIBITED")),
                name=str(p.get("name", "")),
            )
        )
    return zones
