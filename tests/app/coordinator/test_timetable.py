"""Timetables against independent references: arrival from the flight model's formula, lengths and
offsets from pyproj.Geod (geodesic), deviations of points placed at known offsets."""

import math
import pickle

import numpy as np
import pytest
from pyproj import Geod

from app.coordinator.timetable import Deviation, Timetable, Tolerances, off_schedule

GEOD = Geod(ellps="WGS84")
REL = 3e-6


def _dist(a, b):
    return GEOD.inv(a[1], a[0], b[1], b[0])[2]


def _az(a, b):
    return GEOD.inv(a[1], a[0], b[1], b[0])[0]


def _fwd(p, az_deg, d_m):
    lon, lat, _ = GEOD.fwd(p[1], p[0], az_deg, d_m)
    return (lat, lon)


# an L-shaped path in Turin, ~2.2 km + ~1.6 km
PATH = [(45.0700, 7.6800), (45.0900, 7.6800), (45.0900, 7.7000)]
DEP = 1_800_000_000.0


def _tt(path=PATH, **kw):
    args = dict(altitude_m=40.0, cruise_speed_mps=12.0, departure_unix_s=DEP)
    args.update(kw)
    return Timetable.from_path(path, **args)


def test_length_vs_geodesic():
    tt = _tt()
    geodesic = _dist(PATH[0], PATH[1]) + _dist(PATH[1], PATH[2])
    assert tt.length_m == pytest.approx(geodesic, rel=REL)


def test_long_corridor_length_vs_geodesic():
    path = [(45.46, 9.10), (45.47, 9.20), (45.46, 9.35)]   # ~20 km across Milan
    tt = _tt(path)
    assert tt.length_m == pytest.approx(_dist(path[0], path[1]) + _dist(path[1], path[2]), rel=REL)


@pytest.mark.parametrize(("alt", "v", "climb", "descent"), [(40.0, 12.0, 3.0, 1.5), (120.0, 5.0, 2.0, 1.0)])
def test_arrival_formula(alt, v, climb, descent):
    tt = _tt(altitude_m=alt, cruise_speed_mps=v, climb_speed_mps=climb, descent_speed_mps=descent)
    assert tt.departure_unix_s == DEP
    assert tt.arrival_unix_s == pytest.approx(DEP + alt / climb + tt.length_m / v + alt / descent)
    assert tt.climb_end_unix_s == pytest.approx(DEP + alt / climb)
    assert tt.descent_start_unix_s == pytest.approx(tt.arrival_unix_s - alt / descent)
    assert tt.altitude_m == alt and tt.path_wgs84 == tuple(PATH)


def test_expected_positions_in_every_phase():
    tt = _tt()
    assert tt.expected_at(DEP - 100) == (*PATH[0], 0.0)
    assert tt.expected_at(DEP + 5) == (*PATH[0], pytest.approx(15.0))        # climbing at 3 m/s
    t_cruise = tt.climb_end_unix_s
    for s in (0.0, 500.0, 2000.0, _dist(PATH[0], PATH[1]) + 700.0, tt.length_m):
        lat, lon, alt = tt.expected_at(t_cruise + s / 12.0)
        assert alt == 40.0
        assert tt.progress_at(t_cruise + s / 12.0) == pytest.approx(s)
        # independent: walk s metres along the geodesic legs
        leg1 = _dist(PATH[0], PATH[1])
        ref = _fwd(PATH[0], _az(PATH[0], PATH[1]), s) if s <= leg1 else \
            _fwd(PATH[1], _az(PATH[1], PATH[2]), s - leg1)
        assert _dist((lat, lon), ref) < 0.05
    lat, lon, alt = tt.expected_at(tt.descent_start_unix_s + 10)
    assert (lat, lon) == PATH[-1] and alt == pytest.approx(25.0)             # descending at 1.5 m/s
    assert tt.expected_at(tt.arrival_unix_s + 1) == (*PATH[-1], 0.0)


def test_expected_many_matches_expected_at():
    tt = _tt()
    ts = np.linspace(DEP - 50, tt.arrival_unix_s + 50, 97)
    many = tt.expected_many(ts)
    for t, row in zip(ts, many, strict=True):
        one = tt.expected_at(float(t))
        assert _dist(one[:2], row[:2]) < 1e-6 and one[2] == pytest.approx(row[2], abs=1e-9)
    assert tt.expected_many([]).shape == (0, 3)


def test_single_point_path():
    tt = _tt([(45.0, 7.0)])
    assert tt.length_m == 0.0
    assert tt.arrival_unix_s == pytest.approx(DEP + 40 / 3 + 40 / 1.5)
    d = tt.deviation(DEP + 20, *_fwd((45.0, 7.0), 90.0, 30.0))
    assert d.cross_track_m == pytest.approx(30.0, rel=1e-5) and d.along_track_m == 0.0
    assert tt.remaining_from(0.0) == [(45.0, 7.0)]


@pytest.mark.parametrize("s", [300.0, 1500.0, 2900.0])
@pytest.mark.parametrize("offset", [0.0, 25.0, -60.0])
@pytest.mark.parametrize("lag", [0.0, 150.0, -400.0])
def test_deviation_of_points_at_known_offsets(s, offset, lag):
    """A point ``offset`` metres to the side of the path at progress ``s``, while the timetable expects
    ``s - lag``: cross-track |offset|, along-track +lag."""
    tt = _tt()
    leg1 = _dist(PATH[0], PATH[1])
    if s <= leg1:
        on, az = _fwd(PATH[0], _az(PATH[0], PATH[1]), s), _az(PATH[0], PATH[1])
    else:
        on, az = _fwd(PATH[1], _az(PATH[1], PATH[2]), s - leg1), _az(PATH[1], PATH[2])
    p = _fwd(on, az + 90.0, offset) if offset >= 0 else _fwd(on, az - 90.0, -offset)
    t = tt.climb_end_unix_s + (s - lag) / 12.0
    d = tt.deviation(t, *p)
    assert d.cross_track_m == pytest.approx(abs(offset), abs=0.05)
    assert d.along_track_m == pytest.approx(lag, abs=0.05)
    assert d.progress_m == pytest.approx(s, abs=0.05)
    assert d.expected_progress_m == pytest.approx(s - lag, abs=1e-6)
    assert d.cruise_speed_mps == 12.0 and d.along_track_s == pytest.approx(lag / 12.0, abs=0.01)


def test_inner_corner_of_the_l_is_projected_on_the_nearest_leg():
    tt = _tt()
    corner = PATH[1]
    p = _fwd(_fwd(corner, 180.0, 100.0), 90.0, 30.0)   # 100 m before the corner, 30 m toward the 2nd leg
    d = tt.deviation(tt.time_at(_dist(PATH[0], PATH[1]) - 100.0), *p)
    assert d.cross_track_m == pytest.approx(30.0, abs=0.05)


def test_out_and_back_path_prefers_the_expected_leg():
    a = (45.0, 7.0)
    b = _fwd(a, 90.0, 1500.0)
    back = _fwd(a, 0.0, 20.0)            # the return leg runs 20 m north of the outbound one
    b2 = _fwd(b, 0.0, 20.0)
    path = [a, b, b2, back]
    tt = _tt(path, cruise_speed_mps=10.0)
    # a vehicle 12 m north of the outbound leg at its 700 m mark (8 m south of the return leg)
    p = _fwd(_fwd(a, 90.0, 700.0), 0.0, 12.0)
    out = tt.deviation(tt.time_at(700.0), *p)              # expected on the outbound leg
    assert out.progress_m == pytest.approx(700.0, abs=0.1)
    assert out.cross_track_m == pytest.approx(12.0, abs=0.05)
    ret_s = 1500.0 + 20.0 + 800.0                          # the same spot on the return leg
    ret = tt.deviation(tt.time_at(ret_s), *p)              # expected on the return leg
    assert ret.progress_m == pytest.approx(ret_s, abs=0.1)
    assert ret.cross_track_m == pytest.approx(8.0, abs=0.05)
    # far ahead of schedule on a plain path: projected where it is, not at the edge of the window
    tt2 = _tt([a, _fwd(a, 90.0, 8000.0)], cruise_speed_mps=10.0)
    far = tt2.deviation(tt2.time_at(1000.0), *_fwd(a, 90.0, 5000.0))
    assert far.along_track_m == pytest.approx(4000.0, abs=0.1) and far.cross_track_m < 0.05


def test_before_departure_and_after_arrival():
    tt = _tt()
    d = tt.deviation(DEP - 60, *PATH[0])
    assert d.along_track_m == 0.0 and d.cross_track_m < 1e-6
    d = tt.deviation(tt.arrival_unix_s + 60, *PATH[-1])
    assert abs(d.along_track_m) < 1e-6 and d.progress_m == pytest.approx(tt.length_m)


def test_shifted():
    tt = _tt()
    later = tt.shifted(90.0)
    assert later.departure_unix_s == DEP + 90
    assert later.arrival_unix_s == pytest.approx(tt.arrival_unix_s + 90)
    assert later.expected_at(DEP + 90 + 400) == tt.expected_at(DEP + 400)
    assert later.path_wgs84 == tt.path_wgs84


def test_remaining_from():
    tt = _tt()
    leg1 = _dist(PATH[0], PATH[1])
    rest = tt.remaining_from(1000.0)
    assert len(rest) == 3 and rest[1:] == PATH[1:]
    assert _dist(rest[0], _fwd(PATH[0], _az(PATH[0], PATH[1]), 1000.0)) < 0.05
    assert tt.remaining_from(0.0) == PATH
    assert tt.remaining_from(-5.0) == PATH
    assert tt.remaining_from(tt.length_m) == [PATH[-1]]
    assert tt.remaining_from(1e9) == [PATH[-1]]
    at_corner = tt.remaining_from(tt._vertices[1][1])      # exactly at the corner: no duplicate
    assert at_corner == PATH[1:]
    rest2 = tt.remaining_from(leg1 + 200.0)
    assert len(rest2) == 2 and rest2[-1] == PATH[-1]
    # the remaining path is the rest of the original: its length + the progress = the total
    r = _tt(rest2)
    assert r.length_m + leg1 + 200.0 == pytest.approx(tt.length_m, abs=0.05)


def test_tolerances_and_off_schedule_sentences():
    tol = Tolerances()
    assert (tol.along_track_m, tol.cross_track_m) == (200.0, 40.0)
    assert off_schedule(Deviation(199.0, 39.9, 0.0, 0.0, 12.0), tol) is None
    msg = off_schedule(Deviation(0.0, 42.0, 100.0, 100.0, 12.0), tol)
    assert msg == "42 m off the planned path (tolerance 40 m)"
    msg = off_schedule(Deviation(-1140.0, 3.0, 0.0, 1140.0, 12.0), tol)
    assert msg is not None and msg.startswith("95 s behind schedule") and "1140 m" in msg and "12 m/s" in msg
    msg = off_schedule(Deviation(600.0, 3.0, 600.0, 0.0, 12.0), tol)
    assert msg is not None and msg.startswith("50 s ahead of schedule")
    both = off_schedule(Deviation(-300.0, 80.0, 0.0, 300.0, 10.0), tol)
    assert both is not None and "80 m off the planned path" in both and "30 s behind schedule" in both
    with pytest.raises(ValueError):
        Tolerances(along_track_m=0.0)


def test_real_timetable_reports_a_late_vehicle():
    tt = _tt()
    t = tt.climb_end_unix_s + 200.0                         # expected 2400 m along (on the second leg)
    d = tt.deviation(t, *_fwd(PATH[0], 0.0, 1200.0))         # still 1200 m up the first leg
    msg = off_schedule(d, Tolerances())
    assert msg is not None and msg.startswith("100 s behind schedule")


@pytest.mark.parametrize("kw", [dict(altitude_m=0.0), dict(cruise_speed_mps=-1.0), dict(climb_speed_mps=0.0),
                                dict(departure_unix_s=math.nan)])
def test_bad_parameters(kw):
    with pytest.raises(ValueError):
        _tt(**kw)


def test_empty_path_refused():
    with pytest.raises(ValueError):
        _tt([])


def test_value_semantics():
    tt = _tt()
    assert tt.length_m > 0                                   # fills the caches
    copy = pickle.loads(pickle.dumps(tt))
    assert copy == tt and hash(copy) == hash(tt) and copy.length_m == tt.length_m
