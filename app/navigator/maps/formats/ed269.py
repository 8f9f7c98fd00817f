"""EUROCAE ED-269 UAS geographical zone files (and their ED-318 GeoJSON successor) -> AirspaceZone.

ED-269 (JSON): ``{"UASZoneList": [{"identifier", "restriction", "geometry": [{"uomDimensions": "M"|"FT",
"lowerLimit", "lowerVerticalReference": "AGL"|"AMSL"|"WGS84", "upperLimit", "upperVerticalReference",
"horizontalProjection": GeoJSON Polygon | {"type": "Circle", "center": [lon, lat], "radius": m}}]}]}``.
A ``null`` lower limit means the ground (0 AGL), a ``null`` upper limit means unlimited. Every
``geometry`` item becomes one :class:`AirspaceZone` (identifier suffixed ``#k`` when a zone has
several volumes).

ED-318 (GeoJSON FeatureCollection): each feature's ``geometry`` carries a ``layer`` member
``{"upper", "upperReference", "lower", "lowerReference", "uom": "m"|"ft"}`` and the zone attributes
sit in ``properties``.

The zone's time applicability (``applicability``) is kept in no field: every zone is treated as
permanently active (the conservative reading).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import shapely

from app.navigator.maps.formats.exceptions import MalformedED269Error, MalformedGeoJSONError
from app.navigator.maps.formats.geojson import load_json, parse_geometry
from app.riskmap.exceptions import InvalidGeometryError
from app.riskmap.layers import AirspaceZone, VerticalLimit

__all__ = ["parse_ed269", "read_ed269"]

_RESTRICTIONS = frozenset({"PROHIBITED", "REQ_AUTHORISATION", "CONDITIONAL", "NO_RESTRICTION"})
_REFS = frozenset({"AGL", "AMSL", "WGS84"})


def _number(v: Any, where: str, *, allow_null: bool) -> float | None:
    if v is None:
        if allow_null:
            return None
        raise MalformedED269Error(where, "is missing")
    if isinstance(v, bool):
        raise MalformedED269Error(where, f"must be a number, got {v!r}")
    if isinstance(v, str):
        try:
            v = float(v.strip())
        except ValueError as exc:
            raise MalformedED269Error(where, f"must be a number, got {v!r}") from exc
    if not isinstance(v, int | float) or not math.isfinite(v):
        raise MalformedED269Error(where, f"must be a finite number, got {v!r}")
    if v < -1000.0:
        raise MalformedED269Error(where, f"implausible vertical limit {v!r}")
    return float(v)


def _ref(v: Any, where: str) -> str:
    if not isinstance(v, str) or v.upper() not in _REFS:
        raise MalformedED269Error(where, f"must be one of AGL, AMSL, WGS84, got {v!r}")
    return v.upper()


def _unit(v: Any, where: str) -> str:
    if not isinstance(v, str) or v.upper() not in ("M", "FT"):
        raise MalformedED269Error(where, f"must be 'M' or 'FT', got {v!r}")
    return v.upper()


def _circle(proj: Mapping[str, Any], where: str) -> shapely.Polygon:
    center = proj.get("center")
    if (
        not isinstance(center, list | tuple)
        or len(center) < 2
        or not all(isinstance(c, int | float) and math.isfinite(c) for c in center[:2])
    ):
        raise MalformedED269Error(f"{where}.center", "must be [lon, lat]")
    radius = proj.get("radius")
    if isinstance(radius, bool) or not isinstance(radius, int | float) or not radius > 0:
        raise MalformedED269Error(f"{where}.radius", f"must be a number > 0 (metres), got {radius!r}")
    lon, lat = float(center[0]), float(center[1])
    if not (-180 <= lon <= 180 and -90 <= lat <= 90):
        raise MalformedED269Error(f"{where}.center", "lon/lat out of range")
    aeqd = pyproj.CRS.from_proj4(f"+proj=aeqd +lat_0={lat} +lon_0={lon} +ellps=WGS84 +units=m +type=crs")
    t = pyproj.Transformer.from_crs(aeqd, "OGC:CRS84", always_xy=True)
    disk = shapely.Point(0.0, 0.0).buffer(float(radius), quad_segs=32)
    return shapely.transform(disk, lambda xy: np.column_stack(t.transform(xy[:, 0], xy[:, 1])))


def _horizontal(proj: Any, where: str) -> Any:
    if not isinstance(proj, Mapping):
        raise MalformedED269Error(where, "is missing or not an object")
    if proj.get("type") == "Circle":
        return _circle(proj, where)
    try:
        g = parse_geometry(proj, where)
    except MalformedGeoJSONError as exc:
        raise MalformedED269Error(exc.field, exc.reason) from exc
    if g.geom_type not in ("Polygon", "MultiPolygon"):
        raise InvalidGeometryError(
            f"{where}.type", f"must be Polygon, MultiPolygon or Circle, got {g.geom_type}"
        )
    return g


def _restriction(v: Any, where: str) -> str:
    if v is None:
        return "PROHIBITED"
    if not isinstance(v, str) or v.upper() not in _RESTRICTIONS:
        raise MalformedED269Error(where, f"must be one of {sorted(_RESTRICTIONS)}, got {v!r}")
    return v.upper()


def _check_order(lo: VerticalLimit, hi: VerticalLimit, where: str) -> None:
    if lo.reference == hi.reference and hi.to_agl_m() < lo.to_agl_m():
        raise MalformedED269Error(where, f"upper limit {hi.value} is below lower limit {lo.value}")


def _parse_ed269(doc: Mapping[str, Any]) -> list[AirspaceZone]:
    zl = doc.get("UASZoneList")
    if not isinstance(zl, list):
        raise MalformedED269Error("UASZoneList", "must be an array")
    zones: list[AirspaceZone] = []
    for i, z in enumerate(zl):
        zw = f"UASZoneList[{i}]"
        if not isinstance(z, Mapping):
            raise MalformedED269Error(zw, "must be an object")
        ident = z.get("identifier")
        if not isinstance(ident, str) or not ident:
            raise MalformedED269Error(f"{zw}.identifier", "must be a non-empty string")
        restriction = _restriction(z.get("restriction"), f"{zw}.restriction")
        geoms = z.get("geometry")
        if not isinstance(geoms, list) or not geoms:
            raise MalformedED269Error(f"{zw}.geometry", "must be a non-empty array")
        for k, g in enumerate(geoms):
            gw = f"{zw}.geometry[{k}]"
            if not isinstance(g, Mapping):
                raise MalformedED269Error(gw, "must be an object")
            unit = _unit(g.get("uomDimensions", "M"), f"{gw}.uomDimensions")
            lo_v = _number(g.get("lowerLimit"), f"{gw}.lowerLimit", allow_null=True)
            hi_v = _number(g.get("upperLimit"), f"{gw}.upperLimit", allow_null=True)
            lo = VerticalLimit(
                0.0 if lo_v is None else lo_v,
                "AGL"
                if lo_v is None
                else _ref(g.get("lowerVerticalReference"), f"{gw}.lowerVerticalReference"),  # type: ignore[arg-type]
                unit,  # type: ignore[arg-type]
            )
            hi = VerticalLimit(
                math.inf if hi_v is None else hi_v,
                _ref(g.get("upperVerticalReference", "AGL"), f"{gw}.upperVerticalReference"),  # type: ignore[arg-type]
                unit,  # type: ignore[arg-type]
            )
            _check_order(lo, hi, f"{gw}.upperLimit")
            poly = _horizontal(g.get("horizontalProjection"), f"{gw}.horizontalProjection")
            zones.append(
                AirspaceZone(
                    identifier=ident if len(geoms) == 1 else f"{ident}#{k}",
                    polygon_lonlat=poly,
                    lower=lo,
                    upper=hi,
                    restriction=restriction,
                    name=str(z.get("name") or ""),
                )
            )
    return zones


def _parse_ed318(doc: Mapping[str, Any]) -> list[AirspaceZone]:
    feats = doc.get("features")
    if not isinstance(feats, list):
        raise MalformedED269Error("features", "must be an array")
    zones: list[AirspaceZone] = []
    for i, f in enumerate(feats):
        fw = f"features[{i}]"
        if not isinstance(f, Mapping):
            raise MalformedED269Error(fw, "must be an object")
        props = f.get("properties") or {}
        if not isinstance(props, Mapping):
            raise MalformedED269Error(f"{fw}.properties", "must be an object")
        geom = f.get("geometry")
        if not isinstance(geom, Mapping):
            raise MalformedED269Error(f"{fw}.geometry", "is missing or not an object")
        layer = geom.get("layer")
        lw = f"{fw}.geometry.layer"
        if layer is None:
            lo, hi = VerticalLimit(0.0), VerticalLimit(math.inf)
        elif not isinstance(layer, Mapping):
            raise MalformedED269Error(lw, "must be an object")
        else:
            unit = _unit(str(layer.get("uom", "m")), f"{lw}.uom")
            lo_v = _number(layer.get("lower", layer.get("lowerLimit")), f"{lw}.lower", allow_null=True)
            hi_v = _number(layer.get("upper", layer.get("upperLimit")), f"{lw}.upper", allow_null=True)
            lo_ref = layer.get("lowerReference", layer.get("lowerVerticalReference", "AGL"))
            hi_ref = layer.get("upperReference", layer.get("upperVerticalReference", "AGL"))
            lo = VerticalLimit(0.0 if lo_v is None else lo_v, _ref(lo_ref, f"{lw}.lowerReference"), unit)  # type: ignore[arg-type]
            hi = VerticalLimit(math.inf if hi_v is None else hi_v, _ref(hi_ref, f"{lw}.upperReference"), unit)  # type: ignore[arg-type]
            _check_order(lo, hi, f"{lw}.upper")
        plain = {k: v for k, v in geom.items() if k not in ("layer", "extent")}
        extent = geom.get("extent")
        if plain.get("type") == "Point" and isinstance(extent, Mapping):
            poly = _circle(
                {"center": plain.get("coordinates"), "radius": extent.get("radius")}, f"{fw}.geometry"
            )
        else:
            poly = _horizontal(plain, f"{fw}.geometry")
        ident = props.get("identifier", f.get("id", f"zone-{i}"))
        zones.append(
            AirspaceZone(
                identifier=str(ident),
                polygon_lonlat=poly,
                lower=lo,
                upper=hi,
                restriction=_restriction(props.get("restriction"), f"{fw}.properties.restriction"),
                name=str(props.get("name") or ""),
            )
        )
    return zones


def parse_ed269(doc: Any) -> list[AirspaceZone]:
    """Zones of an ED-269 document (``UASZoneList``) or an ED-318 GeoJSON FeatureCollection.

    Raises :class:`MalformedED269Error` naming the failing field, e.g.
    ``UASZoneList[0].geometry[0].upperLimit`` or ``features[0].geometry.layer.upper``, and
    :class:`InvalidGeometryError` for empty or self-intersecting projections.
    """
    d = load_json(doc)
    if not isinstance(d, Mapping):
        raise MalformedED269Error("document", "must be a JSON object")
    if "UASZoneList" in d:
        return _parse_ed269(d)
    if d.get("type") == "FeatureCollection" or "features" in d:
        return _parse_ed318(d)
    raise MalformedED269Error("UASZoneList", "is missing (neither ED-269 UASZoneList nor ED-318 features)")


def read_ed269(path: str | Path) -> list[AirspaceZone]:
    """:func:`parse_ed269` of a file."""
    return parse_ed269(load_json(Path(path), str(path)))
