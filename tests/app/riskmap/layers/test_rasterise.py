"""Rasterisation (app.riskmap.layers.rasterise) against the plain per-cell oracle and shapely areas; raster
resampling.
"""

from __future__ import annotations

import numpy as np
import pyproj
import pytest
import shapely

from app.riskmap.exceptions import InvalidGeometryError, MapInputError
from app.riskmap.geometry import MapGeometry
from app.riskmap.layers import (
    coverage_fraction,
    polygon_cell_overlaps,
    polygon_cell_overlaps_reference,
    resample_raster,
)
from tests.app.riskmap.layers.conftest import G, random_polygons


@pytest.mark.parametrize("method", ["compiled", "shapely"])
def test_overlaps_match_plain_reference(method: str) -> None:
    polys = random_polygons(np.random.default_rng(0), 25)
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
    polys = random_polygons(np.random.default_rng(1), 40)
    ov = polygon_cell_overlaps(G, polys, method=method)  # type: ignore[arg-type]
    per_poly = np.bincount(ov.poly_index, weights=ov.area_m2, minlength=len(polys))
    fp = G.footprint_enu()
    expected = np.array([p.intersection(fp).area for p in polys])
    np.testing.assert_allclose(per_poly, expected, rtol=1e-9, atol=1e-8)


def test_coverage_fraction_equals_union_area() -> None:
    polys = random_polygons(np.random.default_rng(2), 30)
    frac = coverage_fraction(G, polys)
    assert frac.min() >= 0 and frac.max() <= 1
    union = shapely.union_all(polys).intersection(G.footprint_enu())
    assert frac.sum() * G.cell_area_m2 == pytest.approx(union.area, rel=1e-9)


def test_rasterisers_reject_non_polygons() -> None:
    with pytest.raises(InvalidGeometryError, match=r"polygons\[1\]"):
        coverage_fraction(G, [shapely.box(0, 0, 1, 1), shapely.Point(0, 0)])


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
