"""MapGeometry: frame conventions, round trips, agreement with pyproj geodesics, validation."""

from __future__ import annotations

import numpy as np
import pyproj
import pytest
import shapely

from app.riskmap.exceptions import InvalidGeometryError, MapInputError, MapTooLargeError, UnknownCRSError
from app.riskmap.geometry import MapGeometry

GEOD = pyproj.Geod(ellps="WGS84")


@pytest.fixture(scope="module")
def turin() -> MapGeometry:
    # about the size of the thesis' Turin map (4.05 x 3.52 km), 10 m cells
    return MapGeometry(rows=352, cols=405, cell_size_m=10.0, anchor_lat_deg=45.0703, anchor_lon_deg=7.6869)


def test_anchor_is_enu_origin_and_map_centre(turin: MapGeometry) -> None:
    lat, lon = turin.enu_to_wgs84(0.0, 0.0)
    assert float(lat) == pytest.approx(turin.anchor_lat_deg, abs=1e-12)
    assert float(lon) == pytest.approx(turin.anchor_lon_deg, abs=1e-12)
    w, s, e, n = turin.bounds_enu_m
    assert (w + e, s + n) == (0.0, 0.0)


def test_row0_is_north_and_col0_is_west(turin: MapGeometry) -> None:
    lat_n, lon_w = turin.cell_to_wgs84(0, 0)
    lat_s, lon_e = turin.cell_to_wgs84(turin.rows - 1, turin.cols - 1)
    assert lat_n > lat_s and lon_w < lon_e


def test_cell_wgs84_cell_round_trip_every_cell(turin: MapGeometry) -> None:
    r, c = np.meshgrid(np.arange(turin.rows), np.arange(turin.cols), indexing="ij")
    lat, lon = turin.cell_to_wgs84(r, c)
    r2, c2 = turin.wgs84_to_cell(lat, lon)
    np.testing.assert_array_equal(r2, r)
    np.testing.assert_array_equal(c2, c)
    assert turin.contains_cell(r2, c2).all()
    assert not turin.contains_cell(-1, 0) and not turin.contains_cell(0, turin.cols)


def test_enu_wgs84_round_trip_submillimetre(turin: MapGeometry) -> None:
    rng = np.random.default_rng(3)
    e = rng.uniform(-2500, 2500, 1000)
    n = rng.uniform(-2500, 2500, 1000)
    e2, n2 = turin.wgs84_to_enu(*turin.enu_to_wgs84(e, n))
    assert np.max(np.hypot(e2 - e, n2 - n)) < 1e-6


@pytest.mark.parametrize("lat0", [-33.9, 0.0, 45.07, 60.17])
def test_local_distances_match_geodesic_over_km(lat0: float) -> None:
    g = MapGeometry(rows=400, cols=400, cell_size_m=10.0, anchor_lat_deg=lat0, anchor_lon_deg=7.0)
    rng = np.random.default_rng(7)
    r1, c1, r2, c2 = (rng.integers(0, 400, 200) for _ in range(4))
    e1, n1 = g.cell_to_enu(r1, c1)
    e2, n2 = g.cell_to_enu(r2, c2)
    local = np.hypot(e2 - e1, n2 - n1)
    la1, lo1 = g.cell_to_wgs84(r1, c1)
    la2, lo2 = g.cell_to_wgs84(r2, c2)
    _, _, geodesic = GEOD.inv(lo1, la1, lo2, la2)
    far = local > 1000.0
    assert far.sum() > 50
    assert np.max(np.abs(local - geodesic)) < 0.5
    # and the corner-to-corner diagonal (~5.7 km)
    la, lo = g.cell_to_wgs84([0, 399], [0, 399])
    _, _, d = GEOD.inv(lo[0], la[0], lo[1], la[1])
    assert abs(d - np.hypot(3990.0, 3990.0)) < 0.5


def test_north_is_true_north_along_anchor_meridian(turin: MapGeometry) -> None:
    lat, lon = turin.enu_to_wgs84(0.0, 1000.0)
    az, _, dist = GEOD.inv(turin.anchor_lon_deg, turin.anchor_lat_deg, lon, lat)
    assert abs(az) < 1e-6 and dist == pytest.approx(1000.0, abs=1e-3)


def test_to_and_from_projected_crs_agree_with_direct_pyproj(turin: MapGeometry) -> None:
    rng = np.random.default_rng(1)
    e = rng.uniform(-2000, 2000, 100)
    n = rng.uniform(-1700, 1700, 100)
    x, y = turin.to_crs(e, n, "EPSG:32632")
    lat, lon = turin.enu_to_wgs84(e, n)
    x_ref, y_ref = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32632", always_xy=True).transform(lon, lat)
    assert np.max(np.hypot(x - x_ref, y - y_ref)) < 1e-3
    e2, n2 = turin.from_crs(x, y, 32632)
    assert np.max(np.hypot(e2 - e, n2 - n)) < 1e-6


def test_geometry_to_enu_and_back(turin: MapGeometry) -> None:
    poly = shapely.Polygon([(7.68, 45.07), (7.69, 45.07), (7.69, 45.075), (7.68, 45.075)])
    enu = turin.geometry_to_enu(poly)
    back = turin.enu_geometry_to_crs(enu)
    assert shapely.equals_exact(back, poly, tolerance=1e-9)
    # area of a 0.01 x 0.005 deg box vs pyproj's geodesic area
    geod_area = abs(GEOD.geometry_area_perimeter(poly)[0])
    assert enu.area == pytest.approx(geod_area, rel=1e-5)


def test_from_bbox_covers_bbox_and_is_tight() -> None:
    g = MapGeometry.from_wgs84_bbox(24.93518, 60.16416, 24.95341, 60.17911, 10.0)
    corners_lat = np.array([60.16416, 60.16416, 60.17911, 60.17911])
    corners_lon = np.array([24.93518, 24.95341, 24.93518, 24.95341])
    r, c = g.wgs84_to_cell(corners_lat, corners_lon)
    assert g.contains_cell(r, c).all()
    _, _, w = GEOD.inv(24.93518, 60.16416, 24.95341, 60.16416)
    _, _, h = GEOD.inv(24.93518, 60.16416, 24.93518, 60.17911)
    assert w <= g.width_m < w + 2 * g.cell_size_m
    assert h <= g.height_m < h + 2 * g.cell_size_m


def test_from_polygon_covers_every_vertex() -> None:
    poly = shapely.Polygon([(9.15, 45.45), (9.22, 45.44), (9.24, 45.49), (9.17, 45.50)])
    g = MapGeometry.from_wgs84_polygon(poly, 50.0)
    xy = shapely.get_coordinates(poly)
    r, c = g.wgs84_to_cell(xy[:, 1], xy[:, 0])
    assert g.contains_cell(r, c).all()


def test_geotransform_maps_pixel_corners_to_cell_centres(turin: MapGeometry) -> None:
    a, b, c0, d, e, f = turin.geotransform()
    rows = np.array([0, 10, 351])
    cols = np.array([0, 200, 404])
    x = a * (cols + 0.5) + b * (rows + 0.5) + c0
    y = d * (cols + 0.5) + e * (rows + 0.5) + f
    ex, ny = turin.cell_to_enu(rows, cols)
    np.testing.assert_allclose(x, ex)
    np.testing.assert_allclose(y, ny)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rows": 0}, "rows"),
        ({"cols": 2.5}, "cols"),
        ({"cell_size_m": -1.0}, "cell_size_m"),
        ({"cell_size_m": float("nan")}, "cell_size_m"),
        ({"anchor_lat_deg": 91.0}, "anchor_lat_deg"),
        ({"anchor_lon_deg": 200.0}, "anchor_lon_deg"),
    ],
)
def test_invalid_fields_are_named(kwargs: dict[str, float], field: str) -> None:
    base = {"rows": 2, "cols": 2, "cell_size_m": 1.0, "anchor_lat_deg": 0.0, "anchor_lon_deg": 0.0}
    base.update(kwargs)
    with pytest.raises(MapInputError) as ei:
        MapGeometry(**base)  # type: ignore[arg-type]
    assert ei.value.field == field


def test_empty_bbox_and_bad_polygons() -> None:
    with pytest.raises(InvalidGeometryError, match="bbox"):
        MapGeometry.from_wgs84_bbox(7.0, 45.0, 7.0, 45.1, 10.0)
    bowtie = shapely.Polygon([(7.0, 45.0), (7.01, 45.01), (7.01, 45.0), (7.0, 45.01)])
    with pytest.raises(InvalidGeometryError) as ei:
        MapGeometry.from_wgs84_polygon(bowtie, 10.0)
    assert ei.value.field == "polygon" and "Self-intersection" in ei.value.reason
    with pytest.raises(InvalidGeometryError, match="empty"):
        MapGeometry.from_wgs84_polygon(shapely.Polygon(), 10.0)
    with pytest.raises(InvalidGeometryError):
        MapGeometry.from_wgs84_polygon(shapely.Point(7, 45), 10.0)  # type: ignore[arg-type]


def test_size_limits() -> None:
    with pytest.raises(MapTooLargeError) as ei:
        MapGeometry.from_wgs84_bbox(7.0, 45.0, 7.1, 45.1, 10.0, max_cells=10_000)
    assert ei.value.field == "cell_count"
    with pytest.raises(MapTooLargeError) as ei:
        MapGeometry.from_wgs84_bbox(7.0, 45.0, 7.1, 45.1, 10.0, max_area_m2=1e7)
    assert ei.value.field == "area_m2"
    g = MapGeometry.from_wgs84_bbox(7.0, 45.0, 7.1, 45.1, 100.0, max_cells=20_000, max_area_m2=2e8)
    assert g.rows * g.cols <= 20_000


def test_unknown_crs() -> None:
    g = MapGeometry(rows=2, cols=2, cell_size_m=1.0, anchor_lat_deg=0.0, anchor_lon_deg=0.0)
    with pytest.raises(UnknownCRSError) as ei:
        g.to_crs(0.0, 0.0, "EPSG:999999")
    assert ei.value.field == "crs"


def test_serialisation_round_trip(turin: MapGeometry) -> None:
    import pickle

    turin.cell_to_wgs84(0, 0)  # populate caches
    assert MapGeometry(**turin.to_dict()) == turin
    g2 = pickle.loads(pickle.dumps(turin))
    assert g2 == turin
    np.testing.assert_allclose(g2.cell_to_wgs84(5, 5), turin.cell_to_wgs84(5, 5))
