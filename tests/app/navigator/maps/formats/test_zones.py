"""ED-269 / ED-318 / GeoJSON zone parsing: the real InterUSS sample, vertical limits, field-named errors."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pyproj
import pytest
import shapely

from app.navigator.maps.formats.ed269 import parse_ed269, read_ed269
from app.navigator.maps.formats.exceptions import MalformedED269Error, MalformedGeoJSONError
from app.navigator.maps.formats.geojson import parse_geojson, zones_from_geojson
from app.riskmap.exceptions import InvalidGeometryError, UnknownCRSError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers import no_fly_layer

GEOD = pyproj.Geod(ellps="WGS84")


@pytest.fixture(scope="module")
def ed269_doc(datasets: Path) -> dict[str, Any]:
    return json.loads((datasets / "geozones" / "interuss_cis_source_sample_ed269.json").read_text())


def _with(doc: dict[str, Any], **geom_fields: Any) -> dict[str, Any]:
    d = copy.deepcopy(doc)
    d["UASZoneList"][0]["geometry"][0].update(geom_fields)
    return d


def test_sample_parses_with_its_vertical_limits(datasets: Path, ed269_doc: dict[str, Any]) -> None:
    zones = read_ed269(datasets / "geozones" / "interuss_cis_source_sample_ed269.json")
    assert len(zones) == 1
    z = zones[0]
    assert z.identifier == "LSXX" and z.restriction == "REQ_AUTHORISATION"
    assert (z.lower.value, z.lower.reference, z.lower.unit) == (0.0, "AGL", "M")
    assert math.isinf(z.upper.value)  # upperLimit null: unlimited
    coords = ed269_doc["UASZoneList"][0]["geometry"][0]["horizontalProjection"]["coordinates"][0]
    np.testing.assert_allclose(shapely.get_coordinates(z.polygon_lonlat.exterior), coords)
    assert z.is_active(0.0) and z.is_active(500.0) and not z.is_active(-1.0)


def test_no_fly_layer_over_geneva_follows_vertical_limits(ed269_doc: dict[str, Any]) -> None:
    poly = parse_ed269(ed269_doc)[0].polygon_lonlat
    g = MapGeometry.from_wgs84_bbox(6.163, 46.210, 6.174, 46.221, 10.0)
    cases = [
        ({"upperLimit": 100, "upperVerticalReference": "AGL"}, 50.0, 0.0, True),
        ({"upperLimit": 100, "upperVerticalReference": "AGL"}, 150.0, 0.0, False),
        ({"uomDimensions": "FT", "upperLimit": 100}, 50.0, 0.0, False),  # 100 ft = 30.5 m
        ({"uomDimensions": "FT", "upperLimit": 200}, 50.0, 0.0, True),  # 61 m
        (
            {
                "lowerLimit": 400,
                "lowerVerticalReference": "AMSL",
                "upperLimit": 600,
                "upperVerticalReference": "AMSL",
            },
            50.0,
            375.0,
            True,
        ),  # 425 m AMSL
        (
            {
                "lowerLimit": 400,
                "lowerVerticalReference": "AMSL",
                "upperLimit": 600,
                "upperVerticalReference": "AMSL",
            },
            10.0,
            375.0,
            False,
        ),  # 385 m AMSL
    ]
    geod_area = abs(GEOD.geometry_area_perimeter(poly)[0])
    perimeter = abs(GEOD.geometry_area_perimeter(poly)[1])
    for fields, alt, ground, active in cases:
        z = parse_ed269(_with(ed269_doc, **fields))
        F = no_fly_layer(g, z, alt, ground_elevation_m=ground)
        n = int((F == -1).sum())
        if active:
            area = n * g.cell_area_m2
            # every touched cell is forbidden: at least the zone area, at most area + a cell-wide rim
            assert geod_area <= area <= geod_area + perimeter * 2 * g.cell_size_m, fields
        else:
            assert n == 0, fields


def test_circle_projection_area(ed269_doc: dict[str, Any]) -> None:
    doc = _with(ed269_doc, horizontalProjection={"type": "Circle", "center": [6.17, 46.215], "radius": 500})
    z = parse_ed269(doc)[0]
    area = abs(GEOD.geometry_area_perimeter(z.polygon_lonlat)[0])
    assert area == pytest.approx(math.pi * 500**2, rel=5e-3)


@pytest.mark.parametrize(
    ("fields", "field", "exc"),
    [
        ({"upperLimit": "abc"}, "UASZoneList[0].geometry[0].upperLimit", MalformedED269Error),
        ({"upperLimit": True}, "UASZoneList[0].geometry[0].upperLimit", MalformedED269Error),
        (
            {"lowerLimit": 200, "upperLimit": 100},
            "UASZoneList[0].geometry[0].upperLimit",
            MalformedED269Error,
        ),
        (
            {"lowerVerticalReference": "SEA"},
            "UASZoneList[0].geometry[0].lowerVerticalReference",
            MalformedED269Error,
        ),
        ({"uomDimensions": "KM"}, "UASZoneList[0].geometry[0].uomDimensions", MalformedED269Error),
        (
            {"horizontalProjection": None},
            "UASZoneList[0].geometry[0].horizontalProjection",
            MalformedED269Error,
        ),
        (
            {
                "horizontalProjection": {
                    "type": "Polygon",
                    "coordinates": [[[6.1, 46.2], [6.2, 46.2], [6.2, 46.3]]],
                }
            },
            "UASZoneList[0].geometry[0].horizontalProjection.coordinates[0]",
            MalformedED269Error,
        ),
        (
            {
                "horizontalProjection": {
                    "type": "Polygon",
                    "coordinates": [[[6.1, 46.2], [6.2, 46.3], [6.2, 46.2], [6.1, 46.3], [6.1, 46.2]]],
                }
            },
            "UASZoneList[0].geometry[0].horizontalProjection",
            InvalidGeometryError,
        ),
        (
            {"horizontalProjection": {"type": "Circle", "center": [6.1, 46.2], "radius": -5}},
            "UASZoneList[0].geometry[0].horizontalProjection.radius",
            MalformedED269Error,
        ),
        (
            {"horizontalProjection": {"type": "Point", "coordinates": [6.1, 46.2]}},
            "UASZoneList[0].geometry[0].horizontalProjection.type",
            InvalidGeometryError,
        ),
    ],
)
def test_malformed_ed269_names_field(
    ed269_doc: dict[str, Any], fields: dict[str, Any], field: str, exc: type[Exception]
) -> None:
    with pytest.raises(exc) as ei:
        parse_ed269(_with(ed269_doc, **fields))
    assert ei.value.field == field  # type: ignore[attr-defined]


def test_malformed_ed269_top_level(ed269_doc: dict[str, Any]) -> None:
    with pytest.raises(MalformedED269Error) as ei:
        parse_ed269({"formatVersion": "1.0.0"})
    assert ei.value.field == "UASZoneList"
    d = copy.deepcopy(ed269_doc)
    d["UASZoneList"][0]["restriction"] = "MAYBE"
    with pytest.raises(MalformedED269Error) as ei:
        parse_ed269(d)
    assert ei.value.field == "UASZoneList[0].restriction"
    d = copy.deepcopy(ed269_doc)
    del d["UASZoneList"][0]["identifier"]
    with pytest.raises(MalformedED269Error, match=r"UASZoneList\[0\]\.identifier"):
        parse_ed269(d)


def _ed318(layer: dict[str, Any]) -> dict[str, Any]:
    return {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {"identifier": "X1", "restriction": "PROHIBITED"},
                "geometry": {
                    "type": "Polygon",
                    "layer": layer,
                    "coordinates": [
                        [[6.16, 46.21], [6.17, 46.21], [6.17, 46.22], [6.16, 46.22], [6.16, 46.21]]
                    ],
                },
            }
        ],
    }


def test_ed318_layer() -> None:
    z = parse_ed269(
        _ed318({"upper": 120, "upperReference": "AGL", "lower": 0, "lowerReference": "AGL", "uom": "m"})
    )
    assert z[0].identifier == "X1" and z[0].is_active(100.0) and not z[0].is_active(130.0)
    with pytest.raises(MalformedED269Error) as ei:
        parse_ed269(_ed318({"upper": "high", "upperReference": "AGL", "lower": 0, "lowerReference": "AGL"}))
    assert ei.value.field == "features[0].geometry.layer.upper"
    with pytest.raises(MalformedED269Error) as ei:
        parse_ed269(_ed318({"upper": 10, "upperReference": "AGL", "lower": 0, "lowerReference": "XX"}))
    assert ei.value.field == "features[0].geometry.layer.lowerReference"


def test_geojson_zones_and_crs() -> None:
    doc = {
        "type": "FeatureCollection",
        "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32632"}},
        "features": [
            {
                "type": "Feature",
                "properties": {"id": "op-1", "upper_m": 60},
                "geometry": {
                    "type": "Polygon",
                    "coordinates": [
                        [[514000, 5034000], [514500, 5034000], [514500, 5034500], [514000, 5034000]]
                    ],
                },
            }
        ],
    }
    z = zones_from_geojson(doc)[0]
    assert z.identifier == "op-1" and z.is_active(50.0) and not z.is_active(70.0)
    lon, lat = z.polygon_lonlat.exterior.coords[0]
    x, y = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True).transform(lon, lat)
    assert (x, y) == pytest.approx((514000, 5034000), abs=1e-6)


@pytest.mark.parametrize(
    ("doc", "field", "exc"),
    [
        ("{not json", "document", MalformedGeoJSONError),
        ({"type": "Topology"}, "type", MalformedGeoJSONError),
        ({"type": "FeatureCollection", "features": {}}, "features", MalformedGeoJSONError),
        (
            {"type": "FeatureCollection", "features": [{"type": "Feature", "properties": {}}]},
            "features[0].geometry",
            MalformedGeoJSONError,
        ),
        (
            {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "Blob"}}]},
            "features[0].geometry.type",
            MalformedGeoJSONError,
        ),
        (
            {"type": "FeatureCollection", "features": [{"type": "Feature", "geometry": {"type": "Point"}}]},
            "features[0].geometry.coordinates",
            MalformedGeoJSONError,
        ),
        (
            {"type": "Feature", "geometry": {"type": "Point", "coordinates": [1, "x"]}},
            "feature.geometry.coordinates",
            MalformedGeoJSONError,
        ),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]},
            "geometry",
            InvalidGeometryError,
        ),
        (
            {"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [0, 0]]]},
            "geometry.coordinates[0]",
            MalformedGeoJSONError,
        ),
        (
            {
                "type": "FeatureCollection",
                "crs": {"type": "name", "properties": {"name": "EPSG:999999"}},
                "features": [],
            },
            "crs.properties.name",
            UnknownCRSError,
        ),
    ],
)
def test_malformed_geojson_names_field(doc: Any, field: str, exc: type[Exception]) -> None:
    from app.navigator.maps.formats.geojson import load_json

    with pytest.raises(exc) as ei:
        parse_geojson(load_json(doc))
    assert ei.value.field == field  # type: ignore[attr-defined]
