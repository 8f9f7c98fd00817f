"""Request validation (app.navigator.maps.schema.validation): every bad input names its field, limits, the
idempotency key."""

from __future__ import annotations

import copy

import numpy as np
import pyproj
import pytest
import shapely

from app.navigator.maps import InvalidJobRequest
from app.navigator.maps.build import build_layers
from app.navigator.maps.schema import JobLimits, request_key, validate_request, with_population
from tests.integration.test_riskmaps import BAD_CASES, SMALL


@pytest.mark.parametrize(("name", "body", "field"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_requests_name_the_field(name, body, field):
    with pytest.raises(InvalidJobRequest) as ei:
        validate_request(body)
    assert ei.value.field.startswith(field), (name, ei.value.field, ei.value.reason)
    assert ei.value.reason


def test_limits_are_configurable():
    spec = validate_request(SMALL)
    n = spec.geometry.rows * spec.geometry.cols
    validate_request(SMALL, JobLimits(max_cells=n))
    with pytest.raises(InvalidJobRequest) as ei:
        validate_request(SMALL, JobLimits(max_cells=n - 1))
    assert ei.value.field == "area.cell_count"
    lim = JobLimits(max_area_m2=0.1e6, max_samples=1000)
    with pytest.raises(InvalidJobRequest) as ei:
        validate_request(SMALL, lim)
    assert ei.value.field == "params.n_samples"
    with pytest.raises(InvalidJobRequest) as ei:
        validate_request({**SMALL, "params": {"n_samples": 500}}, lim)
    assert ei.value.field == "area.area_m2"


def test_same_inputs_same_key_any_change_new_key():
    a = validate_request(SMALL)
    same = copy.deepcopy(SMALL)
    same["label"] = "other words"
    same["cell_size_m"] = 10.0
    same["altitude_m"] = {"std": 5.0, "mean": 50}
    same["sources"] = dict(reversed(list(same["sources"].items())))
    assert validate_request(same).key == a.key
    # the canonical request validates to itself
    assert validate_request(a.request).key == a.key
    # defaults written out give the same key as defaults left out
    explicit = copy.deepcopy(SMALL)
    explicit["wind"] = {"speed_mps": {"mean": 5.0, "std": 1.0}, "direction_rad": {"mean": -0.52, "std": 0.0}}
    explicit["required_coverage"] = 4
    assert validate_request(explicit).key == a.key
    changes = [
        ("aircraft", "evo"),
        ("cell_size_m", 20),
        ("altitude_m", {"mean": 60, "std": 5}),
        ("params", {"n_samples": 5000, "seed": 4}),
        ("required_coverage", 5),
    ]
    keys = {a.key}
    for k, v in changes:
        b = copy.deepcopy(SMALL)
        b[k] = v
        keys.add(validate_request(b).key)
    assert len(keys) == len(changes) + 1
    assert request_key({"x": [1, 2]}) != request_key({"x": [2, 1]})


def test_polygon_in_utm_and_outside_cells_forbidden(datasets):
    # a triangle in UTM 32N (EPSG:32632) around the Duomo, ~600 m a side
    to_utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True)
    x0, y0 = to_utm.transform(9.19, 45.464)
    tri = [[x0 - 300, y0 - 250], [x0 + 300, y0 - 250], [x0, y0 + 300], [x0 - 300, y0 - 250]]
    body = copy.deepcopy(SMALL)
    body["area"] = {
        "polygon": {
            "type": "Polygon",
            "crs": {"type": "name", "properties": {"name": "EPSG:32632"}},
            "coordinates": [tri],
        }
    }
    body["sources"]["no_fly"] = []
    body["sources"]["coverage"] = {"kind": "uniform", "value": 10}
    spec = validate_request(body)
    g = spec.geometry
    assert g.width_m == pytest.approx(600, abs=g.cell_size_m + 1) and g.height_m == pytest.approx(
        550, abs=g.cell_size_m + 1
    )
    layers = build_layers(spec, datasets)
    # independent: cell centres to UTM through pyproj, tested against the UTM triangle
    e, n = g.cell_centres_enu()
    ux, uy = g.to_crs(e, n, "EPSG:32632")
    inside = shapely.contains_xy(shapely.Polygon(tri), ux, uy)
    np.testing.assert_array_equal(layers.no_fly == -1, ~inside)
    assert 0.3 < inside.mean() < 0.7


def test_population_update_request():
    spec = validate_request(SMALL)
    new = with_population(spec.request, {"kind": "uniform", "density_ppl_per_m2": 0.002}, spec.key)
    s2 = validate_request(new)
    assert s2.base_version == spec.key and s2.key != spec.key
    assert s2.geometry == spec.geometry
    with pytest.raises(InvalidJobRequest) as ei:
        with_population(spec.request, {"kind": "census", "bogus": 1}, spec.key)
    assert ei.value.field == "population.bogus"
    with pytest.raises(InvalidJobRequest) as ei:
        validate_request(with_population(spec.request, {"kind": "uniform"}, spec.key))
    assert ei.value.field == "sources.population.density_ppl_per_m2"


def test_inline_census_that_misses_the_area_is_refused(datasets):
    """An inline census grid whose coordinates are not in its declared CRS: refused naming the field."""
    import json

    doc = json.loads((datasets / "population" / "milan_istat2021_500m.geojson").read_text(encoding="utf-8"))
    doc["features"] = doc["features"][:50]
    doc["crs"]["properties"]["name"] = "EPSG:3857"
    body = {
        "area": {"bbox": [9.188, 45.463, 9.192, 45.466]},
        "aircraft": "evo",
        "cell_size_m": 20,
        "sources": {"population": {"kind": "census", "geojson": doc}},
    }
    with pytest.raises(InvalidJobRequest) as ei:
        validate_request(body)
    assert ei.value.field == "sources.population.geojson"
    assert ei.value.reason.startswith("the census grid does not overlap the requested area")
    assert "in EPSG:3857" in ei.value.reason and "the area's is E -160..160 m" in ei.value.reason
