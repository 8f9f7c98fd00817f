"""Layers (§3.2): rasterisation against the plain per-cell oracle and shapely areas, conservation,
tag parsing, vertical limits, coverage model, validation, differential map (4.10)."""

from __future__ import annotations

import math

import numpy as np
import pyproj
import pytest
import shapely
from shapely import affinity

from app.riskmap.exceptions import InvalidGeometryError, LayerShapeError, MapInputError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers import (
    AirspaceZone,
    AntennaSite,
    CoverageModel,
    DasymetricParams,
    Layers,
    VerticalLimit,
    area_weighted_density,
    building_height_from_tags,
    building_use,
    coverage_fraction,
    coverage_from_antennas,
    dasymetric_population,
    differential_map,
    map_version_id,
    no_fly_layer,
    obstacle_layer,
    polygon_cell_overlaps,
    polygon_cell_overlaps_reference,
    population_at_hour,
    resample_raster,
    sheltering_layer,
    sheltering_value_for_tags,
    update_coverage,
)

G = MapGeometry(rows=12, cols=15, cell_size_m=7.0, anchor_lat_deg=45.07, anchor_lon_deg=7.68)


def _random_polygons(rng: np.random.Generator, n: int) -> list[shapely.Polygon | shapely.MultiPolygon]:
    w, s, e, nn = G.bounds_enu_m
    out: list[shapely.Polygon | shapely.MultiPolygon] = []
    for _ in range(n):
        cx, cy = rng.uniform(w - 10, e + 10), rng.uniform(s - 10, nn + 10)
        r = shapely.box(cx - rng.uniform(1, 25), cy - rng.uniform(1, 15), cx + rng.uniform(1, 25), cy + 3)
        out.append(affinity.rotate(r, rng.uniform(0, 180)))
    out.append(shapely.Polygon([(-40, -30), (30, -35), (0, 40)], holes=[[(-5, -5), (5, -5), (0, 5)]]))
    out.append(shapely.MultiPolygon([shapely.box(-52, -41, -45, -30), shapely.box(40, 30, 60, 50)]))
    return out


@pytest.mark.parametrize("method", ["compiled", "shapely"])
def test_overlaps_match_plain_reference(method: str) -> None:
    polys = _random_polygons(np.random.default_rng(0), 25)
    # a concave polygon (a U) with a hole in one arm, and a polygon larger than the map
    u = shapely.Polygon(
        [(-40, -30), (40, -30), (40, 30), (20, 30), (20, -10), (-20, -10), (-20, 30), (-40, 30)],
        holes=[[(-35, 0), (-25, 0), (-25, 20), (-35, 20)]],
    )
    polys += [u, shapely.box(-500, -500, 500, 500)]
    ov = polygon_cell_overlaps(G, polys, method=method)  # type: ignore[arg-type]
    ref = polygon_cell_overlaps_reference(G, polys)
    rows = zip(ov.poly_index, ov.row, ov.col, ov.area_m2, strict=True)
    got = {(int(p), int(r), int(c)): float(a) for p, r, c, a in rows}
    assert got.keys() == ref.keys()
    for k, a in ref.items():
        assert got[k] == pytest.approx(a, rel=1e-9, abs=1e-9)


@pytest.mark.parametrize("method", ["compiled", "shapely"])
def test_overlaps_sum_to_clipped_polygon_area(method: str) -> None:
    polys = _random_polygons(np.random.default_rng(1), 40)
    ov = polygon_cell_overlaps(G, polys, method=method)  # type: ignore[arg-type]
    per_poly = np.bincount(ov.poly_index, weights=ov.area_m2, minlength=len(polys))
    fp = G.footprint_enu()
    expected = np.array([p.intersection(fp).area for p in polys])
    np.testing.assert_allclose(per_poly, expected, rtol=1e-9, atol=1e-8)


def test_coverage_fraction_equals_union_area() -> None:
    polys = _random_polygons(np.random.default_rng(2), 30)
    frac = coverage_fraction(G, polys)
    assert frac.min() >= 0 and frac.max() <= 1
    union = shapely.union_all(polys).intersection(G.footprint_enu())
    assert frac.sum() * G.cell_area_m2 == pytest.approx(union.area, rel=1e-9)


def test_area_weighted_density_conserves_people() -> None:
    # a 20 m census grid shifted and rotated against the 7 m map grid
    rng = np.random.default_rng(3)
    cells = [
        affinity.rotate(shapely.box(x, y, x + 20, y + 20), 17, origin=(0, 0))
        for x in range(-80, 80, 20)
        for y in range(-80, 80, 20)
    ]
    dens = rng.uniform(0, 0.05, len(cells))
    D = area_weighted_density(G, cells, dens)
    fp = G.footprint_enu()
    expected = sum(d * c.intersection(fp).area for d, c in zip(dens, cells, strict=True))
    assert (D * G.cell_area_m2).sum() == pytest.approx(expected, rel=1e-9)
    with pytest.raises(LayerShapeError, match="density_per_m2"):
        area_weighted_density(G, cells, dens[:-1])


@pytest.mark.parametrize(
    ("tags", "expected"),
    [
        ({"height": "12.13 m"}, (12.13, "height")),
        ({"height": "39", "building:levels": "5"}, (39.0, "height")),
        ({"height": "12,5"}, (12.5, "height")),
        ({"height": "40 ft"}, (12.192, "height")),
        ({"height": "tall", "building:levels": "3.5"}, (10.5, "levels")),
        ({"building:levels": "4", "roof:levels": "1"}, (15.0, "levels")),
        ({"building:levels": "-1"}, (10.0, "default")),
        ({"height": None, "building:levels": None}, (10.0, "default")),
    ],
)
def test_building_height_from_tags(tags: dict[str, str | None], expected: tuple[float, str]) -> None:
    h, src = building_height_from_tags(tags)
    assert src == expected[1] and h == pytest.approx(expected[0])


def test_obstacle_layer_is_max_over_touching_buildings() -> None:
    polys = _random_polygons(np.random.default_rng(4), 20)
    heights = np.arange(1.0, len(polys) + 1.0)
    O = obstacle_layer(G, polys, heights)
    ref = polygon_cell_overlaps_reference(G, polys)
    expected = np.zeros(G.shape)
    for (k, r, c), _ in ref.items():
        expected[r, c] = max(expected[r, c], heights[k])
    np.testing.assert_array_equal(O, expected)


def test_dasymetric_population_conserves_building_people() -> None:
    b1 = shapely.box(-30, -20, -10, 0)  # 400 m2
    b2 = affinity.rotate(shapely.box(0, 0, 20, 10), 30)  # 200 m2
    b3 = shapely.box(10, -30, 15, -25)  # roof: no people
    tags = [
        {"building": "apartments", "building:levels": "5"},
        {"building": "office", "height": "12"},
        {"building": "roof"},
    ]
    p = DasymetricParams()
    res, work = dasymetric_population(G, [b1, b2, b3], tags, p)
    assert (res * G.cell_area_m2).sum() == pytest.approx(400 * 5 / 40.0)
    assert (work * G.cell_area_m2).sum() == pytest.approx(200 * 4 / 25.0)
    assert building_use({"building": "yes"}) == "mixed" and building_use({"building": "shed"}) == "none"


def test_population_at_hour_interpolates_profile() -> None:
    res = np.full((2, 2), 0.01)
    work = np.full((2, 2), 0.02)
    night = population_at_hour(res, work, 3.0)
    noon = population_at_hour(res, work, 10.0)
    half = population_at_hour(res, work, 9.5)
    np.testing.assert_allclose(half, 0.5 * (population_at_hour(res, work, 9.0) + noon))
    assert noon.sum() > night.sum()  # workplaces dominate in the day
    with pytest.raises(MapInputError, match="hour"):
        population_at_hour(res, work, 24.0)


def test_sheltering_priority_painting_and_tag_table() -> None:
    park = shapely.box(-52.5, -42, 0, 42)
    building = shapely.box(-21, -7, 0, 7)
    S = sheltering_layer(G, [park, building], [2.5, 7.5], default=0.0)
    frac_b = coverage_fraction(G, [building])
    frac_p = coverage_fraction(G, [park])
    np.testing.assert_array_equal(S == 7.5, frac_b >= 0.5)
    np.testing.assert_array_equal(S == 2.5, (frac_p >= 0.5) & (frac_b < 0.5))
    assert sheltering_value_for_tags({"natural": "tree"}) == 2.5
    assert sheltering_value_for_tags({"landuse": "grass"}) == 0.0
    with pytest.raises(LayerShapeError):
        sheltering_layer(G, [park], [11.0])


def test_no_fly_vertical_limits_and_restrictions() -> None:
    lat, lon = G.cell_to_wgs84(5, 5)
    poly = shapely.Point(float(lon), float(lat)).buffer(1e-4)
    z = AirspaceZone("Z1", poly, lower=VerticalLimit(30.0), upper=VerticalLimit(400.0, "AGL", "FT"))
    assert z.is_active(50.0) and z.is_active(30.0) and z.is_active(121.9)
    assert not z.is_active(29.9) and not z.is_active(122.0)
    F = no_fly_layer(G, [z], 50.0)
    assert set(np.unique(F)) == {0.0, -1.0} and F[5, 5] == -1
    assert (no_fly_layer(G, [z], 150.0) == 0).all()
    assert (no_fly_layer(G, [z], 50.0, authorised_zone_ids=frozenset({"Z1"})) == 0).all()
    z_amsl = AirspaceZone("Z2", poly, lower=VerticalLimit(300.0, "AMSL"), upper=VerticalLimit(500.0, "AMSL"))
    assert z_amsl.is_active(50.0, ground_elevation_m=260.0) and not z_amsl.is_active(50.0)
    free = AirspaceZone("Z3", poly, restriction="NO_RESTRICTION")
    assert (no_fly_layer(G, [free], 50.0) == 0).all()
    # forbidden cells are exactly the cells the zone overlaps
    frac = coverage_fraction(G, [G.geometry_to_enu(poly)])
    np.testing.assert_array_equal(F == -1, frac > 0)


def test_coverage_model_against_hand_formula() -> None:
    lat, lon = G.cell_to_wgs84(0, 0)
    site = AntennaSite(float(lat), float(lon), height_m=30.0, eirp_dbm=30.0)
    C = coverage_from_antennas(G, [site], 30.0)
    e, n = G.cell_centres_enu()
    e0, n0 = G.cell_to_enu(0, 0)
    d = np.maximum(np.hypot(e - e0, n - n0), 1.0)
    pl = 20 * math.log10(4 * math.pi * 1.8e9 / 299_792_458.0) + 27.0 * np.log10(d)
    expected = np.clip(10 * (30.0 - pl + 120.0) / 40.0, 0, 10)
    np.testing.assert_allclose(C, expected, atol=1e-6)
    far = CoverageModel(path_loss_exponent=4.0)
    assert (coverage_from_antennas(G, [site], 30.0, far) <= C + 1e-12).all()


def test_update_coverage_blends_reports() -> None:
    C = np.full((3, 3), 8.0)
    C2 = update_coverage(C, [1, 1, 2], [1, 1, 0], [2.0, 4.0, 0.0], weight=0.5)
    assert C2[1, 1] == pytest.approx(0.5 * 8 + 0.5 * 3) and C2[2, 0] == 4.0 and C2[0, 0] == 8.0
    assert C[1, 1] == 8.0  # input untouched
    with pytest.raises(LayerShapeError, match="rows"):
        update_coverage(C, [3], [0], [1.0])


def test_layers_validation_names_field() -> None:
    z = np.zeros(G.shape)
    ok = Layers(G, z, z, z + 2.5, z, z + 5)
    assert set(ok.arrays()) == {
        "population_density_ppl_per_m2",
        "obstacle_height_m",
        "sheltering",
        "no_fly",
        "coverage",
    }
    for name, bad in [
        ("sheltering", z + 11),
        ("no_fly", z + 1),
        ("coverage", z - 1),
        ("population_density_ppl_per_m2", np.zeros((2, 2))),
        ("obstacle_height_m", z * np.nan),
    ]:
        kw = ok.arrays() | {name: bad}
        with pytest.raises(LayerShapeError) as ei:
            Layers(G, **kw)
        assert ei.value.field == name
    assert ok.with_population(z + 0.1, "x").population_density_ppl_per_m2[0, 0] == 0.1


def test_rasterisers_reject_non_polygons() -> None:
    with pytest.raises(InvalidGeometryError, match=r"polygons\[1\]"):
        coverage_fraction(G, [shapely.box(0, 0, 1, 1), shapely.Point(0, 0)])


def test_differential_map_4_10() -> None:
    rng = np.random.default_rng(5)
    prev = rng.uniform(0, 1e-6, (20, 20))
    cur = prev.copy()
    cur[2:5, 3:6] *= 2.0  # risk up
    cur[10, 10] = -1.0  # became forbidden
    cur[11, 11] *= 0.5  # risk down
    prev[0, 0] = cur[0, 0] = -1.0  # stays forbidden
    diff = differential_map(prev, cur)
    expected = np.zeros((20, 20), np.uint8)
    expected[2:5, 3:6] = 1
    expected[10, 10] = 1
    np.testing.assert_array_equal(diff, expected)


def test_map_version_id_changes_with_any_input() -> None:
    a = {"D": np.zeros((3, 3)), "S": np.full((3, 3), 2.5)}
    base = map_version_id(a, {"altitude_m": 50})
    assert base == map_version_id({"S": a["S"], "D": a["D"]}, {"altitude_m": 50})
    b = {"D": a["D"].copy(), "S": a["S"]}
    b["D"][1, 1] = 1e-9
    ids = {
        base,
        map_version_id(b, {"altitude_m": 50}),
        map_version_id(a, {"altitude_m": 51}),
        map_version_id({"D": a["D"].astype(np.float32), "S": a["S"]}, {"altitude_m": 50}),
    }
    assert len(ids) == 4


def test_layers_feed_the_assessment_input() -> None:
    rng = np.random.default_rng(8)
    z = np.zeros(G.shape)
    L = Layers(G, rng.uniform(0, 0.01, G.shape), z, z + 2.5, z, z + 5)
    R = L.as_risk_layers()
    assert R.cell_size_m == G.cell_size_m
    np.testing.assert_array_equal(R.population_per_m2, L.population_density_ppl_per_m2)


def test_sheltering_groups_claim_cells_together() -> None:
    # two buildings covering 40% + 30% of a cell: alone neither claims it, as a group they do
    cs = G.cell_size_m
    w, _, _, n = G.bounds_enu_m
    a = shapely.box(w, n - cs, w + 0.4 * cs, n)
    b = shapely.box(w + 0.4 * cs, n - cs, w + 0.7 * cs, n)
    alone = sheltering_layer(G, [a, b], [7.5, 5.0])
    grouped = sheltering_layer(G, [a, b], [7.5, 5.0], priorities=[1, 1])
    assert alone[0, 0] == 2.5 and grouped[0, 0] == 7.5  # value of the larger overlap
    assert (grouped[1:, :] == 2.5).all() and (grouped[0, 1:] == 2.5).all()
    with pytest.raises(LayerShapeError, match="priorities"):
        sheltering_layer(G, [a, b], [7.5, 5.0], priorities=[1])


def _utm_raster(values: np.ndarray, x0: float, y0: float, px: float) -> tuple[np.ndarray, tuple[float, ...]]:
    return values, (px, 0.0, x0, 0.0, -px, y0)


def test_resample_raster_kinds() -> None:
    # a 30 m UTM-32N raster under the map, values known in closed form
    g = MapGeometry(rows=20, cols=25, cell_size_m=12.0, anchor_lat_deg=45.07, anchor_lon_deg=7.68)
    cx, cy = g.to_crs(0.0, 0.0, "EPSG:32632")
    H = W = 30
    x0, y0 = float(cx) - 450.0, float(cy) + 450.0
    const, tr = _utm_raster(np.full((H, W), 7.0), x0, y0, 30.0)
    mean = resample_raster(g, const, tr, "EPSG:32632", kind="mean")
    np.testing.assert_allclose(mean, 7.0)
    # densities (per m2) resample to the same density; counts conserve the people
    dens = resample_raster(g, np.full((H, W), 0.004), tr, "EPSG:32632", kind="density")
    np.testing.assert_allclose(dens, 0.004, rtol=1e-9)
    counts = resample_raster(g, np.full((H, W), 0.004 * 900.0), tr, "EPSG:32632", kind="count")
    # a 30 x 30 m UTM pixel covers 900 / areal_scale m2 of ground (UTM scale ~0.9996 off-meridian)
    lat, lon = g.enu_to_wgs84(0.0, 0.0)
    areal = pyproj.Proj("EPSG:32632").get_factors(float(lon), float(lat)).areal_scale
    np.testing.assert_allclose(counts, 0.004 * areal, rtol=2e-6)
    assert abs(areal - 1.0) > 1e-4  # the correction matters here
    # nodata pixels carry nothing; outside the raster the mean is NaN
    holes = np.full((H, W), 5.0)
    holes[:, : W // 2] = -9999.0
    m = resample_raster(g, holes, tr, "EPSG:32632", kind="mean", nodata=-9999.0)
    assert np.nanmax(np.abs(m - 5.0)) < 1e-9
    assert np.isnan(m[:, 0]).all() and not np.isnan(m[:, -1]).any()
    with pytest.raises(MapInputError, match="transform"):
        resample_raster(g, const, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), "EPSG:32632")


def test_layers_content_id() -> None:
    z = np.zeros(G.shape)
    a = Layers(G, z + 0.01, z, z + 2.5, z, z + 5)
    assert a.content_id({"aircraft": "bebop"}) == Layers(G, z + 0.01, z, z + 2.5, z, z + 5).content_id(
        {"aircraft": "bebop"}
    )
    others = {
        a.content_id({"aircraft": "bebop"}),
        a.content_id({"aircraft": "evo"}),
        a.with_population(z + 0.02).content_id({"aircraft": "bebop"}),
        Layers(G, z + 0.01, z, z + 2.5, z, z + 5, altitude_agl_m=60.0).content_id({"aircraft": "bebop"}),
    }
    assert len(others) == 4
