"""Space-time intents and separation (thesis §2.2: priority-based, distributed deconfliction).

Each vehicle plans to avoid only the planned trajectories, in space and time, of higher-priority vehicles
in its operational area. This module turns a :class:`~app.coordinator.timetable.Timetable` into

* ASTM F3548-21 operational-intent volumes (:func:`volumes_of`, ``uas_standards`` ``Volume4D``) and an
  ``OperationalIntent``-shaped document (:func:`intent_document`);
* a keep-out mask on a planner's grid (:func:`keep_out_mask`): the cells near what higher-priority
  vehicles are expected to fly while we fly;
* separation checks between flown tracks (:func:`track_separation`) and between timetables
  (:func:`timetables_conflict`).

Positions are WGS84 ``(lat_deg, lon_deg)``; altitudes metres above the take-off point; times Unix seconds
given by the caller. Horizontal geometry is computed in a transverse-Mercator plane tangent at the centre
of the points involved (:func:`app.coordinator.areas.local_frame`; within 3e-6 relative of the geodesic
within 15 km of that centre). Separation is horizontal: vertical separation is not credited (the vehicles
of a city fleet fly at similar altitudes, and ignoring it is conservative).

>>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=30.0, cruise_speed_mps=10.0,
...                          departure_unix_s=0.0)
>>> vols = volumes_of(tt, separation_m=20.0, separation_s=10.0)
>>> len(vols), vols[0].time_start.value, vols[-1].time_end.value    # climb, 2 pieces of cruise, descent
(4, '1969-12-31T23:59:50Z', '1970-01-01T00:01:58.8...Z')
"""

from __future__ import annotations

import datetime
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from implicitdict import StringBasedDateTime
from numpy.typing import NDArray
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from uas_standards.astm.f3548.v21.api import (
    Altitude,
    LatLngPoint,
    OperationalIntentState,
    Polygon,
    Time,
    Volume3D,
    Volume4D,
)

from app.coordinator.areas import bbox_centre, buffer_circumscribed, local_frame, wgs84_to_xy, xy_to_wgs84
from app.coordinator.timetable import Timetable
from app.navigation.frame import GridFrame

__all__ = [
    "AIRBORNE_ALT_M",
    "INTENT_STATES",
    "MANAGER",
    "expected_track",
    "intent_document",
    "keep_out_mask",
    "timetables_conflict",
    "track_separation",
    "unix_s_of",
    "volumes_of",
]

#: ``reference.manager`` of CloudNav's operational intents.
MANAGER = "cloudnav"
#: A track sample counts as airborne above this altitude over the take-off point [m].
AIRBORNE_ALT_M = 1.0
#: Segments per quarter circle of the volumes' outlines (vertices on a circumscribed circle: the outline
#: contains the exact buffer, and is at most 0.5 % wider).
_VOLUME_QUAD_SEGS = 8

_A = OperationalIntentState
#: Our mission states (and monitoring conditions) -> ASTM F3548 ``OperationalIntentState``. ``uploading``
#: is a mission not yet flying (an in-flight update is still ``active``); the ASTM names are accepted too.
INTENT_STATES: Mapping[str, OperationalIntentState] = MappingProxyType({
    "planned": _A.Accepted,
    "uploading": _A.Accepted,
    "active": _A.Activated,
    "deviating": _A.Nonconforming,
    "emergency": _A.Contingent,
    **{s.value: s for s in OperationalIntentState},
})


# ---------------------------------------------------------------------------------------------- volumes
def _time(t_unix_s: float) -> Time:
    dt = datetime.datetime.fromtimestamp(float(t_unix_s), tz=datetime.UTC)
    return Time(value=StringBasedDateTime(dt))


def unix_s_of(time: Mapping[str, Any]) -> float:
    """Unix seconds of a ``uas_standards`` ``Time`` (or its JSON dict).

    >>> unix_s_of({"value": "1970-01-01T00:01:00Z", "format": "RFC3339"})
    60.0
    """
    return float(StringBasedDateTime(str(time["value"])).datetime.timestamp())


def _volume(frame: GridFrame, geom: BaseGeometry, radius_m: float, alt_lo: float, alt_hi: float,
            t0: float, t1: float) -> Volume4D:
    poly = orient(buffer_circumscribed(geom, radius_m, _VOLUME_QUAD_SEGS), 1.0)
    ring = xy_to_wgs84(frame, np.asarray(poly.exterior.coords)[:-1])  # ASTM: last vertex != first
    return Volume4D(
        volume=Volume3D(
            outline_polygon=Polygon(vertices=[LatLngPoint(lat=lat, lng=lon) for lat, lon in ring]),
            altitude_lower=Altitude(value=float(alt_lo), reference="W84", units="M"),
            altitude_upper=Altitude(value=float(alt_hi), reference="W84", units="M"),
        ),
        time_start=_time(t0),
        time_end=_time(t1),
    )


def volumes_of(tt: Timetable, *, separation_m: float, separation_s: float, segment_s: float = 60.0,
               altitude_datum_m: float = 0.0) -> list[Volume4D]:
    """The mission's 4D volumes (ASTM F3548 operational-intent extents), in flight order.

    * the vertical take-off: a disc of radius ``separation_m`` around ``path[0]``, altitude 0 to
      ``altitude_m + separation_m``, from ``departure - separation_s`` to ``climb end + separation_s``;
    * the path cut into pieces of at most ``segment_s`` of flight, each piece buffered by ``separation_m``,
      altitude ``altitude_m ± separation_m`` (lower bound at least 0), from the expected time at its start
      ``- separation_s`` to the expected time at its end ``+ separation_s``;
    * the vertical landing at ``path[-1]``, as the take-off.

    Every expected position of the timetable lies inside a volume whose time range holds its time, with
    ``separation_m`` of room horizontally and vertically and ``separation_s`` in time (outlines are
    polygons that contain the exact buffer).

    Altitudes: ``uas_standards``' ``Altitude`` only knows the ``W84`` reference and metres, so the values
    are metres above the take-off point (CloudNav's relative frame) plus ``altitude_datum_m``: leave it 0
    inside CloudNav, give the take-off point's WGS84 ellipsoidal height before sending the volumes to a
    DSS or another USS.

    Raises
    ------
    ValueError
        ``separation_m`` or ``segment_s`` <= 0, ``separation_s`` < 0.

    Examples
    --------
    >>> tt = Timetable.from_path([(45.0, 7.0)], altitude_m=10.0, cruise_speed_mps=5.0, departure_unix_s=0.0)
    >>> v = volumes_of(tt, separation_m=5.0, separation_s=0.0)        # degenerate: start == goal
    >>> len(v), v[0].volume.altitude_upper.value
    (2, 15.0)
    """
    if not (math.isfinite(separation_m) and separation_m > 0):
        raise ValueError(f"separation_m must be > 0, got {separation_m!r}")
    if not (math.isfinite(separation_s) and separation_s >= 0):
        raise ValueError(f"separation_s must be >= 0, got {separation_s!r}")
    if not (math.isfinite(segment_s) and segment_s > 0):
        raise ValueError(f"segment_s must be > 0, got {segment_s!r}")
    frame = tt.frame
    z0 = float(altitude_datum_m)
    sep, ss = float(separation_m), float(separation_s)
    top = tt.altitude_m + sep
    start = Point(wgs84_to_xy(frame, [tt.path_wgs84[0]])[0])
    goal = Point(wgs84_to_xy(frame, [tt.path_wgs84[-1]])[0])
    out = [_volume(frame, start, sep, z0, z0 + top, tt.departure_unix_s - ss, tt.climb_end_unix_s + ss)]
    L = tt.length_m
    if L > 0:
        n = max(1, math.ceil(L / (tt.cruise_speed_mps * float(segment_s)) - 1e-9))
        cuts = np.linspace(0.0, L, n + 1)
        lo = z0 + max(tt.altitude_m - sep, 0.0)
        for a, b in itertools.pairwise(cuts):
            xy = wgs84_to_xy(frame, tt.between(float(a), float(b)))
            geom: BaseGeometry = LineString(xy) if len(xy) >= 2 else Point(xy[0])
            out.append(_volume(frame, geom, sep, lo, z0 + top, tt.time_at(float(a)) - ss,
                               tt.time_at(float(b)) + ss))
    out.append(_volume(frame, goal, sep, z0, z0 + top, tt.descent_start_unix_s - ss, tt.arrival_unix_s + ss))
    return out


def intent_document(mission_id: str, *, priority: int, state: str, volumes: list[Volume4D], version: int,
                    off_nominal_volumes: list[Volume4D] | None = None, uss_base_url: str = "",
                    subscription_id: str = "", ovn: str | None = None) -> dict[str, Any]:
    """An ASTM F3548 ``OperationalIntent``-shaped JSON dict for a mission (parse it back with
    ``ImplicitDict.parse(doc, OperationalIntent)``).

    ``reference``: ``id`` = ``mission_id``, ``manager`` ``"cloudnav"``, ``uss_availability`` ``"Normal"``,
    ``version``, ``state``, ``time_start`` / ``time_end`` = the earliest start and latest end of the volumes,
    ``uss_base_url``, ``subscription_id`` (empty unless given: CloudNav keeps no DSS subscription) and
    ``ovn`` if given. ``details``: ``volumes``, ``off_nominal_volumes``, ``priority``.

    States (:data:`INTENT_STATES`): ``planned`` (and ``uploading``) -> ``Accepted``, ``active`` ->
    ``Activated``, ``deviating`` (off its timetable, expected to recover) -> ``Nonconforming``,
    ``emergency`` -> ``Contingent``; the ASTM names themselves are accepted. As ASTM requires,
    ``Nonconforming`` keeps ``volumes`` and adds ``off_nominal_volumes`` (default: the same volumes),
    ``Contingent`` moves them to ``off_nominal_volumes``; ``Accepted`` / ``Activated`` have none.

    Raises
    ------
    ValueError
        A state with no operational intent (``requested``, ``planning``, terminal states), no volume, or
        off-nominal volumes for a nominal state.

    Examples
    --------
    >>> tt = Timetable.from_path([(45.0, 7.0)], altitude_m=10.0, cruise_speed_mps=5.0, departure_unix_s=0.0)
    >>> doc = intent_document("m1", priority=20, state="active", version=1,
    ...                       volumes=volumes_of(tt, separation_m=5.0, separation_s=0.0))
    >>> doc["reference"]["state"], doc["reference"]["time_end"]["value"], doc["details"]["priority"]
    ('Activated', '1970-01-01T00:00:10Z', 20)
    >>> intent_document("m1", priority=20, state="completed", version=2, volumes=[])   # degenerate
    Traceback (most recent call last):
    ...
    ValueError: mission state 'completed' has no operational intent (states with one: planned, ...)
    """
    key = str(state)
    if key not in INTENT_STATES:
        raise ValueError(f"mission state {key!r} has no operational intent (states with one: "
                         f"{', '.join(INTENT_STATES)})")
    astm = INTENT_STATES[key]
    vols = list(volumes)
    off = list(off_nominal_volumes or [])
    if not vols and not off:
        raise ValueError("an operational intent needs at least one volume")
    if astm in (_A.Accepted, _A.Activated):
        if off:
            raise ValueError(f"a {astm.value} operational intent has no off-nominal volumes")
        if not vols:
            raise ValueError(f"a {astm.value} operational intent needs at least one volume")
    elif astm == _A.Nonconforming:
        off = off or vols
    else:  # Contingent: ASTM forbids nominal volumes
        off, vols = off or vols, []
    every = vols + off
    t0 = min(every, key=lambda v: unix_s_of(v["time_start"]))["time_start"]
    t1 = max(every, key=lambda v: unix_s_of(v["time_end"]))["time_end"]
    reference: dict[str, Any] = {
        "id": str(mission_id),
        "manager": MANAGER,
        "uss_availability": "Normal",
        "version": int(version),
        "state": astm.value,
        "time_start": t0,
        "time_end": t1,
        "uss_base_url": str(uss_base_url),
        "subscription_id": str(subscription_id),
    }
    if ovn is not None:
        reference["ovn"] = str(ovn)
    doc = {"reference": reference,
           "details": {"volumes": vols, "off_nominal_volumes": off, "priority": int(priority)}}
    out: dict[str, Any] = json.loads(json.dumps(doc))
    return out


# ---------------------------------------------------------------------------------------------- keep-out
def keep_out_mask(higher: Sequence[Timetable], window_unix_s: tuple[float, float], *, separation_m: float,
                  separation_s: float, frame: GridFrame) -> NDArray[np.bool_]:
    """Cells of a planner's grid to keep out of while flying during ``window_unix_s``.

    ``frame`` is the grid's :class:`~app.navigation.frame.GridFrame` with a WGS84 anchor (the risk map's
    ``MapGeometry.frame`` or ``planning_frame``: the same cells); the mask has ``frame.shape`` in the
    frame's row order (row 0 north for a risk grid), so it can be combined cell by cell with the risk
    grid (e.g. ``risk[mask] = FORBIDDEN``).

    A cell is marked when its centre is within ``separation_m`` of the part of a higher-priority path its
    vehicle is expected to fly (airborne: from take-off to landing) during
    ``[window_start - separation_s, window_end + separation_s]``.

    Why this separates: if our vehicle flies during ``[window_start, window_end]`` and stays out of the
    marked cells, then at any instant ``t`` of its flight every higher-priority vehicle that keeps its
    timetable within ``separation_s`` (ahead or behind) is at a point of its path expected during
    ``[t - separation_s, t + separation_s]``, which lies on the marked part: we are more than
    ``separation_m`` from it. The avoidance is purely spatial (the whole marked part is avoided for the
    whole window), hence conservative; a shorter window (plan in pieces) marks less. A planner that moves
    between cell centres along straight lines should add half a cell diagonal to ``separation_m``.

    Raises
    ------
    ValueError
        ``window_unix_s`` not ``(start, end)`` with start <= end, ``separation_m`` <= 0,
        ``separation_s`` < 0.

    Examples
    --------
    >>> f = GridFrame.centred(5, 5, 10.0, 45.0, 7.0)
    >>> north = Timetable.from_path([(44.99, 7.0), (45.01, 7.0)], altitude_m=30.0, cruise_speed_mps=10.0,
    ...                             departure_unix_s=0.0)
    >>> keep_out_mask([north], (0.0, 1e4), separation_m=12.0, separation_s=0.0, frame=f).sum(axis=0).tolist()
    [0, 5, 5, 5, 0]
    >>> keep_out_mask([north], (1e4, 2e4), separation_m=12.0, separation_s=0.0, frame=f).any()   # landed
    np.False_
    """
    w0, w1 = (float(v) for v in window_unix_s)
    if not (math.isfinite(w0) and math.isfinite(w1) and w0 <= w1):
        raise ValueError(f"window_unix_s must be (start, end) with start <= end, got {window_unix_s!r}")
    if not (math.isfinite(separation_m) and separation_m > 0):
        raise ValueError(f"separation_m must be > 0, got {separation_m!r}")
    if not (math.isfinite(separation_s) and separation_s >= 0):
        raise ValueError(f"separation_s must be >= 0, got {separation_s!r}")
    sep = float(separation_m)
    mask = np.zeros(frame.shape, dtype=bool)
    lo, hi = w0 - separation_s, w1 + separation_s
    for tt in higher:
        if hi < tt.departure_unix_s or lo > tt.arrival_unix_s:
            continue  # on the ground for the whole window
        part = tt.between(tt.progress_at(lo), tt.progress_at(hi))
        lat = np.array([p[0] for p in part])
        lon = np.array([p[1] for p in part])
        x, y = frame.wgs84_to_local(lat, lon)
        pts = np.column_stack([np.atleast_1d(x), np.atleast_1d(y)])
        segs = [(pts[0], pts[0])] if len(pts) == 1 else list(itertools.pairwise(pts))
        for a, b in segs:
            _mark_near_segment(mask, frame, a, b, sep)
    return mask


def _mark_near_segment(mask: NDArray[np.bool_], frame: GridFrame, a: NDArray[np.float64],
                       b: NDArray[np.float64], sep: float) -> None:
    """Mark the cells whose centre is within ``sep`` of segment ``ab`` (local metres), in place."""
    xs = [min(a[0], b[0]) - sep, max(a[0], b[0]) + sep]
    ys = [min(a[1], b[1]) - sep, max(a[1], b[1]) + sep]
    cx, cy = np.meshgrid(xs, ys)
    r, c = frame.local_to_cell_float(cx.ravel(), cy.ravel())  # the bbox corners, in cells
    r0, r1 = max(int(np.floor(r.min())), 0), min(int(np.ceil(r.max())), frame.rows - 1)
    c0, c1 = max(int(np.floor(c.min())), 0), min(int(np.ceil(c.max())), frame.cols - 1)
    if r0 > r1 or c0 > c1:
        return
    rr, cc = np.mgrid[r0:r1 + 1, c0:c1 + 1]
    px, py = frame.cell_to_local(rr, cc)
    d = b - a
    dd = float(d @ d)
    if dd == 0.0:
        dist2 = (px - a[0]) ** 2 + (py - a[1]) ** 2
    else:
        t = np.clip(((px - a[0]) * d[0] + (py - a[1]) * d[1]) / dd, 0.0, 1.0)
        dist2 = (px - a[0] - t * d[0]) ** 2 + (py - a[1] - t * d[1]) ** 2
    mask[r0:r1 + 1, c0:c1 + 1] |= dist2 <= sep * sep


# ---------------------------------------------------------------------------------------------- separation
def _airborne(track: Sequence[Sequence[float]], name: str) -> NDArray[np.float64]:
    a = np.asarray(track, dtype=np.float64).reshape(-1, 4) if len(track) else np.zeros((0, 4))
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must hold finite (t_unix_s, lat_deg, lon_deg, alt_rel_m) samples")
    a = a[a[:, 3] > AIRBORNE_ALT_M]
    return a[np.argsort(a[:, 0], kind="stable")]


def track_separation(track_a: Sequence[Sequence[float]], track_b: Sequence[Sequence[float]], *,
                     separation_s: float) -> float:
    """Minimum horizontal distance [m] between two vehicles over pairs of airborne samples whose times
    differ by at most ``separation_s``; ``inf`` if no such pair exists.

    Tracks are sequences of ``(t_unix_s, lat_deg, lon_deg, alt_rel_m)`` samples (any order); a sample is
    airborne when ``alt_rel_m > 1 m`` (:data:`AIRBORNE_ALT_M`). Distances are computed in the plane tangent
    at the centre of all airborne samples.

    >>> a = [(0.0, 45.0, 7.0, 30.0), (10.0, 45.0, 7.001, 30.0)]
    >>> b = [(0.0, 45.0005, 7.0, 30.0), (30.0, 45.0, 7.0, 30.0)]
    >>> round(track_separation(a, b, separation_s=5.0), 1)
    55.6
    >>> track_separation(a, [(0.0, 45.0, 7.0, 0.0)], separation_s=5.0)    # degenerate: b on the ground
    inf
    """
    if not (math.isfinite(separation_s) and separation_s >= 0):
        raise ValueError(f"separation_s must be >= 0, got {separation_s!r}")
    a, b = _airborne(track_a, "track_a"), _airborne(track_b, "track_b")
    if len(a) == 0 or len(b) == 0:
        return math.inf
    frame = local_frame(*bbox_centre(np.concatenate([a[:, 1:3], b[:, 1:3]])))
    xa, xb = wgs84_to_xy(frame, a[:, 1:3]), wgs84_to_xy(frame, b[:, 1:3])
    ta, tb = a[:, 0], b[:, 0]
    lo = np.searchsorted(tb, ta - separation_s, side="left")
    hi = np.searchsorted(tb, ta + separation_s, side="right")
    best = math.inf
    chunk = 256
    for i in range(0, len(ta), chunk):
        j0, j1 = int(lo[i:i + chunk].min()), int(hi[i:i + chunk].max())
        for k in range(j0, j1, 8192):  # bounded blocks: memory stays small for long windows
            k1 = min(k + 8192, j1)
            dt = np.abs(ta[i:i + chunk, None] - tb[None, k:k1])
            d2 = ((xa[i:i + chunk, None, :] - xb[None, k:k1, :]) ** 2).sum(axis=2)
            d2 = np.where(dt <= separation_s, d2, np.inf)
            if d2.size:
                best = min(best, float(d2.min()))
    return math.sqrt(best) if math.isfinite(best) else math.inf


def expected_track(tt: Timetable, *, step_s: float, start_unix_s: float | None = None,
                   end_unix_s: float | None = None) -> list[tuple[float, float, float, float]]:
    """The timetable sampled every ``step_s`` from departure to arrival (or over the part of that span
    within ``[start_unix_s, end_unix_s]``), the phase boundaries included: ``(t_unix_s, lat_deg, lon_deg,
    alt_rel_m)`` samples, as :func:`track_separation` takes.

    >>> tt = Timetable.from_path([(45.0, 7.0)], altitude_m=3.0, cruise_speed_mps=1.0, departure_unix_s=0.0)
    >>> [s[0] for s in expected_track(tt, step_s=1.0)]
    [0.0, 1.0, 2.0, 3.0]
    >>> expected_track(tt, step_s=1.0, start_unix_s=10.0)              # degenerate: after arrival
    []
    """
    if not (math.isfinite(step_s) and step_s > 0):
        raise ValueError(f"step_s must be > 0, got {step_s!r}")
    t0 = tt.departure_unix_s if start_unix_s is None else max(tt.departure_unix_s, float(start_unix_s))
    t1 = tt.arrival_unix_s if end_unix_s is None else min(tt.arrival_unix_s, float(end_unix_s))
    if t1 < t0:
        return []
    n = max(1, math.ceil((t1 - t0) / step_s))
    times = np.concatenate([np.linspace(t0, t1, n + 1), [tt.climb_end_unix_s, tt.descent_start_unix_s]])
    times = np.unique(times[(times >= t0) & (times <= t1)])
    rows = tt.expected_many(times)
    return [(float(t), float(r[0]), float(r[1]), float(r[2])) for t, r in zip(times, rows, strict=True)]


def timetables_conflict(a: Timetable, b: Timetable, *, separation_m: float, separation_s: float) -> bool:
    """True if the two timetables bring their vehicles closer than ``separation_m`` horizontally at times
    at most ``separation_s`` apart, both airborne (as :func:`track_separation` judges flown tracks).

    Both timetables are sampled, over the span where both may be airborne, with a step ``dt`` in which the
    two vehicles together cruise 10 % of ``separation_m``; sample pairs up to ``separation_s + dt`` apart
    are compared and a sampled distance below ``1.1 separation_m`` counts as a conflict. Conservative: no
    conflict is missed (sampling moves a distance by at most 5 %), and a true minimum up to 10 % above
    ``separation_m`` may be reported as one.

    >>> a = Timetable.from_path([(44.995, 7.0), (45.005, 7.0)], altitude_m=30.0, cruise_speed_mps=10.0,
    ...                         departure_unix_s=0.0)
    >>> b = Timetable.from_path([(45.0, 6.993), (45.0, 7.007)], altitude_m=30.0, cruise_speed_mps=10.0,
    ...                         departure_unix_s=0.0)                  # crossing at the same time
    >>> timetables_conflict(a, b, separation_m=50.0, separation_s=5.0)
    True
    >>> timetables_conflict(a, b.shifted(600.0), separation_m=50.0, separation_s=5.0)
    False
    """
    if not (math.isfinite(separation_m) and separation_m > 0):
        raise ValueError(f"separation_m must be > 0, got {separation_m!r}")
    if not (math.isfinite(separation_s) and separation_s >= 0):
        raise ValueError(f"separation_s must be >= 0, got {separation_s!r}")
    step = 0.1 * separation_m / (a.cruise_speed_mps + b.cruise_speed_mps)
    slack = separation_s + step
    t0 = max(a.departure_unix_s, b.departure_unix_s) - slack
    t1 = min(a.arrival_unix_s, b.arrival_unix_s) + slack
    if t1 < t0:
        return False
    d = track_separation(expected_track(a, step_s=step, start_unix_s=t0, end_unix_s=t1),
                         expected_track(b, step_s=step, start_unix_s=t0, end_unix_s=t1), separation_s=slack)
    return d < 1.1 * separation_m
