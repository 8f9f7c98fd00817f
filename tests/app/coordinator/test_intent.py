"""Intents and separation against independent references: uas_standards parsing, point-in-volume
coverage of the timetable, geodesic distances (pyproj.Geod), brute-force pairwise separation."""

import itertools
import json
import math

import numpy as np
import pytest
import shapely
from implicitdict import ImplicitDict
from pyproj import Geod, Transformer
from shapely.geometry import LineString, Point, Polygon
from uas_standards.astm.f3548.v21.api import OperationalIntent, Volume4D

from app.coordinator.intent import (
    expected_track,
    intent_document,
    keep_out_mask,
    timetables_conflict,
    track_separation,
    unix_s_of,
    volumes_of,
)
from app.coordinator.timetable import Timetable
from app.navigation.frame import GridFrame

GEOD = Geod(ellps="WGS84")
DEP = 1_800_000_000.0
PATH = [(45.0700, 7.6800), (45.0900, 7.6800), (45.0900, 7.7000), (45.0850, 7.7100)]


def _dist(a, b):
    return GEOD.inv(a[1], a[0], b[1], b[0])[2]


def _fwd(p, az_deg, d_m):
    lon, lat, _ = GEOD.fwd(p[1], p[0], az_deg, d_m)
    return (lat, lon)


def _tt(path=PATH, dep=DEP, v=12.0):
    return Timetable.from_path(path, altitude_m=40.0, cruise_speed_mps=v, departure_unix_s=dep)


def _contains(vol, t, lat, lon, alt):
    """Independent point-in-volume: the outline as a lon-lat polygon, closed time and altitude ranges."""
    v = vol["volume"]
    poly = Polygon([(p["lng"], p["lat"]) for p in v["outline_polygon"]["vertices"]])
    return (unix_s_of(vol["time_start"]) <= t <= unix_s_of(vol["time_end"])
            and v["altitude_lower"]["value"] <= alt <= v["altitude_upper"]["value"]
            and poly.covers(Point(lon, lat)))


def _min_edge_distance(vol, lat, lon):
    """Geodesic distance from a point to the nearest vertex/edge of the outline (dense edge sampling)."""
    pts = [(p["lat"], p["lng"]) for p in vol["volume"]["outline_polygon"]["vertices"]]
    best = math.inf
    for a, b in itertools.pairwise([*pts, pts[0]]):
        for f in np.linspace(0, 1, 21):
            best = min(best, _dist((lat, lon), (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))))
    return best


@pytest.mark.parametrize(("sep_m", "sep_s", "seg_s"),
                         [(30.0, 10.0, 60.0), (10.0, 0.0, 25.0), (50.0, 30.0, 600.0)])
def test_volumes_cover_the_timetable(sep_m, sep_s, seg_s):
    tt = _tt()
    vols = volumes_of(tt, separation_m=sep_m, separation_s=sep_s, segment_s=seg_s)
    cruise_s = tt.length_m / tt.cruise_speed_mps
    assert len(vols) == 2 + math.ceil(cruise_s / seg_s)
    for v in vols:                                     # each cruise piece spans at most segment_s of flight
        span = unix_s_of(v["time_end"]) - unix_s_of(v["time_start"]) - 2 * sep_s
        assert span <= max(seg_s, 40 / 1.5) + 1e-3
    ts = np.concatenate([np.linspace(tt.departure_unix_s, tt.arrival_unix_s, 400),
                         [tt.climb_end_unix_s, tt.descent_start_unix_s]])
    for t in ts:
        lat, lon, alt = tt.expected_at(float(t))
        holding = [v for v in vols if _contains(v, float(t), lat, lon, alt)]
        assert holding, f"t={t - DEP:.1f}s not covered"
        # with separation_m of room horizontally (the outline contains the exact buffer)
        assert max(_min_edge_distance(v, lat, lon) for v in holding) >= sep_m * (1 - 1e-3)


def test_volumes_parse_as_uas_standards_types():
    tt = _tt()
    vols = volumes_of(tt, separation_m=20.0, separation_s=5.0)
    for v in vols:
        assert isinstance(v, Volume4D)
        doc = json.loads(json.dumps(v))
        back = ImplicitDict.parse(doc, Volume4D)
        assert back == v
        assert back.time_start.value.endswith("Z") and back.time_end.value.endswith("Z")
        assert back.time_start.value.datetime < back.time_end.value.datetime
        assert back.volume.altitude_lower.units == "M" and back.volume.altitude_lower.reference == "W84"
        verts = back.volume.outline_polygon.vertices
        assert (verts[0].lat, verts[0].lng) != (verts[-1].lat, verts[-1].lng)   # ASTM: not closed
        assert len({(p.lat, p.lng) for p in verts}) == len(verts)               # no duplicate vertex
        assert "outline_circle" not in back.volume
    climb, cruise, land = vols[0], vols[1], vols[-1]
    assert (climb.volume.altitude_lower.value, climb.volume.altitude_upper.value) == (0.0, 60.0)
    assert (cruise.volume.altitude_lower.value, cruise.volume.altitude_upper.value) == (20.0, 60.0)
    assert (land.volume.altitude_lower.value, land.volume.altitude_upper.value) == (0.0, 60.0)
    assert unix_s_of(climb.time_start) == pytest.approx(DEP - 5.0, abs=1e-5)
    assert unix_s_of(land.time_end) == pytest.approx(tt.arrival_unix_s + 5.0, abs=1e-5)


def test_volume_altitudes_with_a_datum_and_a_wide_separation():
    tt = _tt()
    vols = volumes_of(tt, separation_m=60.0, separation_s=0.0, altitude_datum_m=250.0)
    assert vols[1].volume.altitude_lower.value == 250.0          # 40 - 60 clipped at the ground
    assert vols[1].volume.altitude_upper.value == 350.0


@pytest.mark.parametrize("kw", [dict(separation_m=0.0, separation_s=1.0),
                                dict(separation_m=5.0, separation_s=-1.0),
                                dict(separation_m=5.0, separation_s=1.0, segment_s=0.0)])
def test_volumes_bad_parameters(kw):
    with pytest.raises(ValueError):
        volumes_of(_tt(), **kw)


@pytest.mark.parametrize(("state", "astm"), [("planned", "Accepted"), ("uploading", "Accepted"),
                                             ("active", "Activated"), ("deviating", "Nonconforming"),
                                             ("emergency", "Contingent"), ("Activated", "Activated")])
def test_intent_document(state, astm):
    tt = _tt()
    vols = volumes_of(tt, separation_m=20.0, separation_s=5.0)
    doc = intent_document("mission-42", priority=70, state=state, volumes=vols, version=3)
    json.dumps(doc)                                               # plain JSON
    parsed = ImplicitDict.parse(doc, OperationalIntent)
    ref, det = parsed.reference, parsed.details
    assert ref.id == "mission-42" and ref.manager == "cloudnav" and ref.version == 3
    assert ref.state == astm and ref.uss_availability == "Normal"
    assert unix_s_of(ref.time_start) == pytest.approx(DEP - 5.0, abs=1e-5)
    assert unix_s_of(ref.time_end) == pytest.approx(tt.arrival_unix_s + 5.0, abs=1e-5)
    assert det.priority == 70
    if astm in ("Accepted", "Activated"):
        assert len(det.volumes) == len(vols) and det.off_nominal_volumes == []
    elif astm == "Nonconforming":
        assert len(det.volumes) == len(vols) and len(det.off_nominal_volumes) == len(vols)
    else:                                                          # Contingent: no nominal volumes
        assert det.volumes == [] and len(det.off_nominal_volumes) == len(vols)
    assert "ovn" not in doc["reference"]


def test_intent_document_refusals_and_options():
    vols = volumes_of(_tt(), separation_m=20.0, separation_s=5.0)
    for state in ("requested", "planning", "completed", "aborted", "failed", "nonsense"):
        with pytest.raises(ValueError, match="no operational intent"):
            intent_document("m", priority=1, state=state, volumes=vols, version=1)
    with pytest.raises(ValueError, match="at least one volume"):
        intent_document("m", priority=1, state="active", volumes=[], version=1)
    with pytest.raises(ValueError, match="off-nominal"):
        intent_document("m", priority=1, state="active", volumes=vols, version=1,
                        off_nominal_volumes=vols[:1])
    doc = intent_document("m", priority=1, state="deviating", volumes=vols, version=1,
                          off_nominal_volumes=vols[:1], ovn="abc", uss_base_url="https://cloudnav.example")
    assert len(doc["details"]["off_nominal_volumes"]) == 1 and doc["reference"]["ovn"] == "abc"
    ImplicitDict.parse(doc, OperationalIntent)


# ------------------------------------------------------------------------------------------ keep-out mask
def _frame():
    # 3 km x 3 km at 20 m cells around (45.0, 7.0)
    return GridFrame.centred(150, 150, 20.0, 45.0, 7.0)


def _cell_centres_wgs84(f):
    rr, cc = np.mgrid[0:f.rows, 0:f.cols]
    lat, lon = f.cell_to_wgs84(rr, cc)
    return lat, lon


def test_keep_out_mask_marks_cells_within_separation_of_a_crossing_path():
    f = _frame()
    # a higher-priority vehicle crossing the grid from south-west to north-east
    a, b = (44.99, 6.99), (45.01, 7.012)
    tt = _tt([a, b], dep=DEP)
    sep = 75.0
    mask = keep_out_mask([tt], (DEP, tt.arrival_unix_s), separation_m=sep, separation_s=0.0, frame=f)
    assert mask.shape == f.shape and mask.dtype == bool
    lat, lon = _cell_centres_wgs84(f)
    # independent distance from each cell centre to the geodesic a-b: an azimuthal equidistant projection
    # (not the transverse Mercator the code uses) at the grid centre, the geodesic densely sampled
    aeqd = Transformer.from_crs("EPSG:4326", "+proj=aeqd +lat_0=45 +lon_0=7 +ellps=WGS84", always_xy=True)
    lons, lats = zip(*GEOD.npts(a[1], a[0], b[1], b[0], 2000), strict=True)
    line = LineString(np.column_stack(aeqd.transform(np.array([a[1], *lons, b[1]]),
                                                     np.array([a[0], *lats, b[0]]))))
    x, y = aeqd.transform(lon.ravel(), lat.ravel())
    d = shapely.distance(shapely.points(x, y), line).reshape(f.shape)
    assert mask.sum() > 0
    assert np.all(d[mask] <= sep + 0.05)                         # none beyond separation
    assert np.all(mask[d <= sep - 0.05])                         # every cell within it
    # row 0 is north: the north-east end b is in the top half, right of the centre; a bottom-left
    rb, cb = f.wgs84_to_cell(*b)
    ra, ca = f.wgs84_to_cell(*a)
    assert rb < f.rows // 2 < ra and ca < f.cols // 2 < cb
    assert mask[rb, cb] and mask[ra, ca]
    assert not mask[:20, :20].any() and not mask[-20:, -20:].any()


def test_keep_out_mask_respects_time():
    f = _frame()
    a, b = (44.99, 7.0), (45.01, 7.0)                           # south to north through the centre
    tt = _tt([a, b], dep=DEP, v=10.0)
    t_mid = tt.time_at(tt.length_m / 2)
    # the window when it flies the northern half: only cells north of the centre
    mask = keep_out_mask([tt], (t_mid + 10, tt.arrival_unix_s), separation_m=30.0, separation_s=0.0, frame=f)
    rows = np.nonzero(mask.any(axis=1))[0]
    assert rows.max() < f.rows // 2 and rows.min() <= int(f.wgs84_to_cell(*b)[0]) <= rows.min() + 2
    # separation_s widens the window: 100 s earlier = 1 km further south
    wide = keep_out_mask([tt], (t_mid + 10, tt.arrival_unix_s), separation_m=30.0, separation_s=100.0,
                         frame=f)
    assert wide.sum() > mask.sum() and np.all(wide[mask])
    assert wide[f.rows // 2 + 40].any() and not mask[f.rows // 2 + 40].any()
    # before departure and after arrival: on the ground, nothing to avoid
    for w in ((DEP - 500, DEP - 1), (tt.arrival_unix_s + 1, tt.arrival_unix_s + 500)):
        assert not keep_out_mask([tt], w, separation_m=30.0, separation_s=0.0, frame=f).any()
    # no higher-priority vehicle: nothing
    assert not keep_out_mask([], (DEP, DEP + 1), separation_m=30.0, separation_s=0.0, frame=f).any()
    # a hovering window during the climb marks the take-off point only
    climb = keep_out_mask([_tt([(45.0, 7.0), (45.01, 7.0)])], (DEP + 1, DEP + 2), separation_m=30.0,
                          separation_s=0.0, frame=f)
    r, c = f.wgs84_to_cell(45.0, 7.0)
    assert climb[r, c] and climb.sum() <= 12


def test_keep_out_mask_south_row_order():
    f = _frame()
    tt = _tt([(44.99, 7.0), (45.01, 7.0)])
    north = keep_out_mask([tt], (DEP, tt.arrival_unix_s), separation_m=30.0, separation_s=0.0, frame=f)
    south = keep_out_mask([tt], (DEP, tt.arrival_unix_s), separation_m=30.0, separation_s=0.0,
                          frame=f.with_row0("south"))
    assert np.array_equal(north[::-1], south)


def test_keep_out_mask_guarantees_separation_along_an_expected_track():
    """The promise of the docstring: a track that stays out of the mask during the window is separated."""
    f = _frame()
    hi = _tt([(44.99, 6.995), (45.01, 7.005)], v=10.0)
    sep = 60.0
    lo_path = [(45.0, 6.985), (45.0, 7.015)]                   # crosses hi's path
    window = (hi.time_at(1600.0), hi.time_at(1600.0) + 300.0)
    mask = keep_out_mask([hi], window, separation_m=sep, separation_s=0.0, frame=f)
    lo = Timetable.from_path(lo_path, altitude_m=40.0, cruise_speed_mps=8.0, departure_unix_s=window[0] - 5.0)
    samples = [s for s in expected_track(lo, step_s=1.0) if window[0] <= s[0] <= window[1]]
    r, c = f.wgs84_to_cell(np.array([s[1] for s in samples]), np.array([s[2] for s in samples]))
    inside = f.contains_cell(r, c)
    if np.any(mask[r[inside], c[inside]]):
        pytest.skip("this track enters the mask: not the case under test")
    hi_track = expected_track(hi, step_s=1.0)
    assert track_separation(samples, hi_track, separation_s=0.0) > sep - 1.0


def test_keep_out_mask_bad_window():
    with pytest.raises(ValueError):
        keep_out_mask([], (10.0, 5.0), separation_m=30.0, separation_s=0.0, frame=_frame())


# ------------------------------------------------------------------------------------------ separation
def _brute(track_a, track_b, sep_s):
    best = math.inf
    for ta, la, loa, aa in track_a:
        for tb, lb, lob, ab in track_b:
            if aa > 1.0 and ab > 1.0 and abs(ta - tb) <= sep_s:
                best = min(best, GEOD.inv(loa, la, lob, lb)[2])
    return best


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("sep_s", [0.0, 2.5, 40.0])
def test_track_separation_vs_brute_force(seed, sep_s):
    rng = np.random.default_rng(seed)

    def track(n):
        t = np.sort(rng.uniform(0, 300, n)).round(1)          # repeated times happen
        lat = 45.0 + np.cumsum(rng.normal(0, 2e-4, n))
        lon = 7.0 + np.cumsum(rng.normal(0, 2e-4, n))
        alt = rng.choice([0.0, 0.5, 1.0, 30.0, 35.0], n)     # some on the ground / not airborne
        rows = list(zip(t, lat, lon, alt, strict=True))
        rng.shuffle(rows)                                      # any order
        return rows

    a, b = track(120), track(90)
    ref = _brute(a, b, sep_s)
    got = track_separation(a, b, separation_s=sep_s)
    if math.isinf(ref):
        assert math.isinf(got)
    else:
        assert got == pytest.approx(ref, rel=3e-6, abs=1e-3)


def test_track_separation_degenerate():
    a = [(0.0, 45.0, 7.0, 30.0)]
    assert track_separation([], a, separation_s=10.0) == math.inf
    assert track_separation(a, [(100.0, 45.0, 7.0, 30.0)], separation_s=10.0) == math.inf
    assert track_separation(a, [(0.0, 45.0, 7.0, 1.0)], separation_s=10.0) == math.inf   # 1 m: on the ground
    assert track_separation(a, a, separation_s=0.0) == 0.0
    with pytest.raises(ValueError):
        track_separation(a, a, separation_s=-1.0)


def test_track_separation_long_tracks_stay_fast():
    n = 20_000
    t = np.arange(n) * 0.1
    a = np.column_stack([t, 45.0 + t * 1e-6, np.full(n, 7.0), np.full(n, 30.0)])
    b = np.column_stack([t, 45.0 + t * 1e-6, np.full(n, 7.001), np.full(n, 30.0)])
    d = track_separation(a, b, separation_s=30.0)
    assert d == pytest.approx(_dist((45.0, 7.0), (45.0, 7.001)), rel=1e-4)


def _dense_min(a, b, sep_s, dt=0.05):
    """Brute force on the timetables: expected positions every dt, pairs within sep_s."""
    ts = np.arange(min(a.departure_unix_s, b.departure_unix_s), max(a.arrival_unix_s, b.arrival_unix_s), dt)
    ea, eb = a.expected_many(ts), b.expected_many(ts)
    k = round(sep_s / dt)
    best = math.inf
    for shift in range(-k, k + 1):
        if shift >= 0:
            pa, pb = ea[: len(ts) - shift], eb[shift:]
        else:
            pa, pb = ea[-shift:], eb[: len(ts) + shift]
        ok = (pa[:, 2] > 1.0) & (pb[:, 2] > 1.0)
        if ok.any():
            _, _, d = GEOD.inv(pa[ok, 1], pa[ok, 0], pb[ok, 1], pb[ok, 0])
            best = min(best, float(d.min()))
    return best


@pytest.mark.parametrize("offset_m", [0.0, 30.0, 60.0, 120.0])
@pytest.mark.parametrize("delay_s", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 8.0, 300.0])   # true minima 2.6 m to inf
def test_timetables_conflict_vs_dense_brute_force(offset_m, delay_s):
    sep_m, sep_s = 50.0, 5.0
    c = (45.0, 7.0)
    a = _tt([_fwd(c, 180.0, 800.0), _fwd(c, 0.0, 800.0)], v=10.0)            # south -> north through c
    east = _fwd(c, 90.0, offset_m)
    b = _tt([_fwd(east, 270.0, 800.0), _fwd(east, 90.0, 800.0)], v=12.0).shifted(delay_s)
    # b's path runs west -> east through a point offset_m east of c: a and b's paths cross anyway;
    # what matters is whether they are there at the same time
    true_min = _dense_min(a, b, sep_s)
    got = timetables_conflict(a, b, separation_m=sep_m, separation_s=sep_s)
    CASES.append((true_min, got))
    if true_min < sep_m:
        assert got                                    # never missed
    elif true_min > 1.1 * sep_m:
        assert not got                                # conservative only within the documented 10 %
    assert timetables_conflict(b, a, separation_m=sep_m, separation_s=sep_s) == got


CASES: list[tuple[float, bool]] = []


def test_timetables_conflict_cases_span_the_threshold():
    """The brute-force cases above reach both sides of separation_m, close to it (run after them)."""
    if len(CASES) < 32:
        pytest.skip("run with the parametrised cases")
    mins = sorted(m for m, _ in CASES)
    assert any(40.0 < m < 50.0 for m in mins) and any(50.0 < m < 60.0 for m in mins)
    assert any(got for _, got in CASES) and not all(got for _, got in CASES)


def test_timetables_conflict_parallel_and_disjoint():
    a = _tt([(45.0, 7.0), (45.0, 7.02)])
    side = _tt([_fwd((45.0, 7.0), 0.0, 40.0), _fwd((45.0, 7.02), 0.0, 40.0)])
    assert timetables_conflict(a, side, separation_m=50.0, separation_s=0.0)
    assert not timetables_conflict(a, side, separation_m=30.0, separation_s=0.0)
    later = side.shifted(a.arrival_unix_s - DEP + 60)
    assert not timetables_conflict(a, later, separation_m=50.0, separation_s=30.0)
    assert timetables_conflict(a, later, separation_m=50.0, separation_s=1e5)


def test_expected_track():
    tt = _tt()
    tr = expected_track(tt, step_s=2.0)
    ts = [s[0] for s in tr]
    assert ts[0] == tt.departure_unix_s and ts[-1] == tt.arrival_unix_s and ts == sorted(ts)
    assert tt.climb_end_unix_s in ts and tt.descent_start_unix_s in ts
    assert max(np.diff(ts)) <= 2.0 + 1e-9
    part = expected_track(tt, step_s=1.0, start_unix_s=DEP + 100, end_unix_s=DEP + 110)
    assert part[0][0] == DEP + 100 and part[-1][0] == DEP + 110
    with pytest.raises(ValueError):
        expected_track(tt, step_s=0.0)
