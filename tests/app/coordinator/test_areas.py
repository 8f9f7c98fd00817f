"""Operational areas against independent references: geodesic distances and areas (pyproj.Geod) and the
analytic area of a stadium, 2 L m + pi m²."""

import math

import numpy as np
import pytest
from pyproj import Geod

from app.coordinator.areas import (
    OperationalArea,
    area_of_path,
    local_frame,
    operational_area,
    wgs84_to_xy,
    xy_to_wgs84,
)

GEOD = Geod(ellps="WGS84")
REL = 3e-6  # the documented bound on distances in the local plane (within 15 km of its centre)


def _dist(a, b):
    return GEOD.inv(a[1], a[0], b[1], b[0])[2]


def _fwd(p, az_deg, d_m):
    lon, lat, _ = GEOD.fwd(p[1], p[0], az_deg, d_m)
    return (lat, lon)


def _az(a, b):
    return GEOD.inv(a[1], a[0], b[1], b[0])[0]


@pytest.mark.parametrize(("start", "goal"), [
    ((45.07, 7.68), (45.12, 7.80)),      # Turin, ~11 km north-east
    ((45.46, 9.10), (45.46, 9.35)),      # Milan, ~20 km due east (the longest corridor)
    ((-33.9, 151.1), (-33.8, 151.2)),    # southern hemisphere
])
def test_local_plane_distances_within_the_documented_bound(start, goal):
    centre = ((start[0] + goal[0]) / 2, (start[1] + goal[1]) / 2)
    xy = wgs84_to_xy(local_frame(*centre), [start, goal])
    plane = float(np.hypot(*(xy[1] - xy[0])))
    assert plane == pytest.approx(_dist(start, goal), rel=REL)
    back = xy_to_wgs84(local_frame(*centre), xy)
    assert _dist(back[0], start) < 1e-6 and _dist(back[1], goal) < 1e-6


@pytest.mark.parametrize("margin", [25.0, 200.0, 1000.0])
@pytest.mark.parametrize(("start", "goal"), [((45.07, 7.68), (45.12, 7.80)), ((45.46, 9.10), (45.46, 9.35)),
                                             ((45.0, 7.0), (45.0, 7.0))])
def test_area_vs_analytic_and_geodesic(start, goal, margin):
    a = operational_area(start, goal, margin)
    L = _dist(start, goal)
    exact = 2 * L * margin + math.pi * margin ** 2
    # the polygon contains the exact buffer, its sides m' = m / cos(pi/64) out, its caps a 64-gon around
    # the circle of radius m
    outer = 2 * L * margin / math.cos(math.pi / 64) + 64 * math.tan(math.pi / 64) * margin ** 2
    assert exact * (1 - 2 * REL) <= a.area_m2 <= outer * (1 + 2 * REL)
    assert a.area_m2 == pytest.approx(outer, rel=2 * REL)
    assert a.area_m2 / exact - 1 < 0.0013
    lons = [p[1] for p in a.ring_wgs84]
    lats = [p[0] for p in a.ring_wgs84]
    geodesic_area, _ = GEOD.polygon_area_perimeter(lons, lats)
    assert geodesic_area > 0  # counter-clockwise
    assert a.area_m2 == pytest.approx(geodesic_area, rel=1e-5)


def test_points_at_known_offsets():
    start, goal, m = (45.07, 7.68), (45.12, 7.80), 150.0
    a = operational_area(start, goal, m)
    mid_az = _az(start, goal)
    for frac in (0.0, 0.3, 0.5, 1.0):
        d = frac * _dist(start, goal)
        on = _fwd(start, mid_az, d)
        assert a.contains(*on)
        for side in (+90.0, -90.0):
            az = _az(on, goal) if frac < 1 else _az(start, goal)
            assert a.contains(*_fwd(on, az + side, m - 1.0))
            assert not a.contains(*_fwd(on, az + side, m + 1.0))
    # rounded ends: the margin beyond the endpoints, in any direction
    for end, away in ((start, _az(goal, start)), (goal, _az(start, goal))):
        for turn in (0.0, 45.0, -60.0):
            assert a.contains(*_fwd(end, away + turn, m - 1.0))
            assert not a.contains(*_fwd(end, away + turn, m + 1.0))
    # a rectangle would contain the corner; the stadium does not
    corner = _fwd(_fwd(goal, _az(start, goal), m * 0.9), _az(start, goal) + 90, m * 0.9)
    assert not a.contains(*corner)


def test_bbox_centre_and_geojson():
    a = operational_area((45.0, 7.0), (45.01, 7.02), 100.0)
    min_lon, min_lat, max_lon, max_lat = a.bbox_lonlat
    assert min_lon < 7.0 < 7.02 < max_lon and min_lat < 45.0 < 45.01 < max_lat
    assert min_lon == pytest.approx(7.0 - 100 / 78_850, rel=1e-3 / 7)   # 100 m of longitude at 45°
    assert max_lat == pytest.approx(45.01 + 100 / 111_130, rel=1e-3 / 45)
    assert a.centre == pytest.approx(((min_lat + max_lat) / 2, (min_lon + max_lon) / 2))
    g = a.geojson()
    assert g["type"] == "Polygon" and len(g["coordinates"]) == 1
    ring = g["coordinates"][0]
    assert ring[0] == ring[-1]
    assert [(lat, lon) for lon, lat in ring] == list(a.ring_wgs84)
    # RFC 7946: exterior counter-clockwise (shoelace in lon-lat > 0)
    x = np.array([p[0] for p in ring])
    y = np.array([p[1] for p in ring])
    assert float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1])) > 0


def test_overlaps():
    a = operational_area((45.0, 7.0), (45.0, 7.02), 100.0)
    crossing = operational_area((44.99, 7.01), (45.01, 7.01), 50.0)
    parallel_near = operational_area((45.0017, 7.0), (45.0017, 7.02), 100.0)   # ~189 m north: < 200 m
    parallel_far = operational_area((45.0020, 7.0), (45.0020, 7.02), 100.0)    # ~222 m north: > 200 m
    assert a.overlaps(crossing) and crossing.overlaps(a)
    assert a.overlaps(parallel_near)
    assert not a.overlaps(parallel_far) and not parallel_far.overlaps(a)
    assert a.overlaps(a)


def test_area_of_path_follows_the_path():
    path = [(45.0, 7.0), (45.01, 7.0), (45.01, 7.01)]   # north, then east: an L
    a = area_of_path(path, 30.0)
    assert a.contains(45.005, 7.0) and a.contains(45.01, 7.005)
    assert not a.contains(45.0, 7.01)                    # the corner the L cuts off
    L = _dist(path[0], path[1]) + _dist(path[1], path[2])
    # an L buffered: 2 L m + pi m² minus the overlap inside the corner, plus the round outer corner;
    # for a right angle that is 2 L m + pi m² - m² + pi m²/4 - ... ; bound it loosely by the straight case
    assert 2 * L * 30 < a.area_m2 < 2 * L * 30 + math.pi * 30 ** 2 * 1.01
    single = area_of_path([(45.0, 7.0)], 10.0)
    assert single.area_m2 == pytest.approx(math.pi * 100, rel=1e-3)
    repeated = area_of_path([(45.0, 7.0), (45.0, 7.0), (45.001, 7.0)], 10.0)
    assert repeated.area_m2 == pytest.approx(operational_area((45.0, 7.0), (45.001, 7.0), 10.0).area_m2)


@pytest.mark.parametrize("margin", [0.0, -5.0, math.nan, math.inf])
def test_bad_margin(margin):
    with pytest.raises(ValueError, match="margin_m"):
        operational_area((45.0, 7.0), (45.01, 7.0), margin)


@pytest.mark.parametrize("path", [[], [(math.nan, 7.0)], [(95.0, 7.0)], [(45.0, 190.0)]])
def test_bad_path(path):
    with pytest.raises(ValueError):
        area_of_path(path, 10.0)


def test_ring_must_be_closed():
    with pytest.raises(ValueError, match="closed"):
        OperationalArea(((45.0, 7.0), (45.0, 7.1), (45.1, 7.1), (45.1, 7.0)), 10.0)


def test_is_a_value_hashable_and_picklable():
    import pickle

    a = operational_area((45.0, 7.0), (45.01, 7.0), 50.0)
    assert a.contains(45.005, 7.0)                        # fills the cached frame
    b = pickle.loads(pickle.dumps(a))
    assert a == b and hash(a) == hash(b) and b.contains(45.005, 7.0)
