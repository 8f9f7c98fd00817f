"""The timetable of a mission: where its vehicle is expected to be and when (thesis §2.2.1, SPEC §4).

The Coordination Manager monitors each active mission against its timetable and reports a vehicle that
leaves its path or its schedule. The flight model is the MAVLink mission CloudNav uploads
(:mod:`app.navigator.uav.mission_items`): a vertical take-off at ``path[0]`` to ``altitude_m`` at
``climb_speed_mps``, the path flown at a constant ``cruise_speed_mps`` (vertices passed without stopping),
a vertical landing at ``path[-1]`` at ``descent_speed_mps``::

    arrival = departure + altitude / climb + length / cruise + altitude / descent

Positions are WGS84 ``(lat_deg, lon_deg)``; altitudes are metres above the take-off point; times are Unix
seconds given by the caller (no clock here). Geometry is computed in the transverse-Mercator plane tangent
at the centre of the path's bounding box (:func:`app.coordinator.areas.local_frame`): lengths and
distances within 3e-6 relative of the geodesic for paths up to 20 km long.

>>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=30.0, cruise_speed_mps=10.0,
...                          departure_unix_s=1000.0)
>>> round(tt.length_m, 1), round(tt.arrival_unix_s - tt.departure_unix_s, 1)    # 10 + 78.9 + 20 s
(788.5, 108.8)
>>> [round(v, 3) for v in tt.expected_at(1050.0)]
[45.0, 7.005, 30.0]
>>> off_schedule(tt.deviation(1050.0, 45.0, 7.0), Tolerances())
'40 s behind schedule (400 m behind the expected position at 10 m/s; tolerance 200 m)'
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from app.coordinator.areas import bbox_centre, check_latlon, local_frame, wgs84_to_xy, xy_to_wgs84
from app.navigation.frame import GridFrame

__all__ = ["DEFAULT_WINDOW_M", "Deviation", "Timetable", "Tolerances", "off_schedule"]

LatLon = tuple[float, float]

#: Least half-width of the progress window :meth:`Timetable.deviation` prefers [m].
DEFAULT_WINDOW_M = 500.0
#: Weight of the distance from the expected progress when choosing a projection (metres per metre).
_PROGRESS_WEIGHT = 0.5


def _positive(name: str, v: float) -> float:
    if not (isinstance(v, int | float | np.floating | np.integer) and math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Deviation:
    """How far a vehicle is from its timetable at one instant.

    Attributes
    ----------
    along_track_m
        Projected progress minus expected progress [m]: + ahead of schedule, − behind.
    cross_track_m
        Distance from the path polyline [m] (>= 0).
    progress_m
        The vehicle's progress along the path (its projection) [m].
    expected_progress_m
        Where the timetable expected it [m] (NaN if unknown).
    cruise_speed_mps
        The planned cruise speed, to state the along-track deviation in seconds (NaN if unknown).
    """

    along_track_m: float
    cross_track_m: float
    progress_m: float
    expected_progress_m: float = math.nan
    cruise_speed_mps: float = math.nan

    @property
    def along_track_s(self) -> float:
        """``along_track_m`` in seconds of flight at the cruise speed (NaN if the speed is unknown)."""
        v = self.cruise_speed_mps
        return self.along_track_m / v if math.isfinite(v) and v > 0 else math.nan


@dataclass(frozen=True)
class Tolerances:
    """How far a vehicle may be from its timetable before it is reported [m]."""

    along_track_m: float = 200.0
    cross_track_m: float = 40.0

    def __post_init__(self) -> None:
        _positive("along_track_m", self.along_track_m)
        _positive("cross_track_m", self.cross_track_m)


def off_schedule(dev: Deviation, tol: Tolerances) -> str | None:
    """``None`` if ``dev`` is within ``tol`` (limits included), else a sentence saying what is wrong.

    >>> print(off_schedule(Deviation(-950.0, 42.0, 50.0, 1000.0, 10.0), Tolerances()))
    42 m off the planned path (tolerance 40 m); 95 s behind schedule (950 m behind the expected position
    at 10 m/s; tolerance 200 m)
    >>> off_schedule(Deviation(250.0, 0.0, 250.0), Tolerances()) # degenerate: speed unknown
    '250 m ahead of schedule (tolerance 200 m)'
    >>> off_schedule(Deviation(0.0, 40.0, 0.0), Tolerances()) is None
    True
    """
    parts = []
    if dev.cross_track_m > tol.cross_track_m:
        parts.append(f"{dev.cross_track_m:.0f} m off the planned path (tolerance {tol.cross_track_m:.0f} m)")
    a = dev.along_track_m
    if abs(a) > tol.along_track_m:
        side = "ahead of" if a > 0 else "behind"
        secs = dev.along_track_s
        if math.isfinite(secs):
            parts.append(f"{abs(secs):.0f} s {side} schedule ({abs(a):.0f} m {side} the expected position "
                         f"at {dev.cruise_speed_mps:g} m/s; tolerance {tol.along_track_m:.0f} m)")
        else:
            parts.append(f"{abs(a):.0f} m {side} schedule (tolerance {tol.along_track_m:.0f} m)")
    return "; ".join(parts) if parts else None


@dataclass(frozen=True)
class Timetable:
    """The expected schedule of a mission (module docstring for the flight model).

    Build it with :meth:`from_path`. Attributes: ``path_wgs84`` (``(lat_deg, lon_deg)`` vertices),
    ``altitude_m`` (above take-off), ``cruise_speed_mps``, ``departure_unix_s`` (take-off starts),
    ``climb_speed_mps``, ``descent_speed_mps``; derived: :attr:`length_m`, :attr:`arrival_unix_s`.

    Examples
    --------
    >>> tt = Timetable.from_path([(45.0, 7.0)], altitude_m=15.0, cruise_speed_mps=5.0,
    ...                          departure_unix_s=0.0)                     # degenerate: start == goal
    >>> tt.length_m, tt.arrival_unix_s, tt.expected_at(5.0)
    (0.0, 15.0, (45.0, 7.0, 15.0))
    """

    path_wgs84: tuple[tuple[float, float], ...]
    altitude_m: float
    cruise_speed_mps: float
    departure_unix_s: float
    climb_speed_mps: float = 3.0
    descent_speed_mps: float = 1.5

    def __post_init__(self) -> None:
        path = tuple((float(a), float(b)) for a, b in check_latlon(self.path_wgs84, "path_wgs84"))
        object.__setattr__(self, "path_wgs84", path)
        for name in ("altitude_m", "cruise_speed_mps", "climb_speed_mps", "descent_speed_mps"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))
        if not math.isfinite(self.departure_unix_s):
            raise ValueError(f"departure_unix_s must be finite, got {self.departure_unix_s!r}")
        object.__setattr__(self, "departure_unix_s", float(self.departure_unix_s))

    @classmethod
    def from_path(cls, path_wgs84: Sequence[tuple[float, float]], *, altitude_m: float,
                  cruise_speed_mps: float, departure_unix_s: float, climb_speed_mps: float = 3.0,
                  descent_speed_mps: float = 1.5) -> Timetable:
        """The timetable of a mission flying ``path_wgs84`` (WGS84 ``(lat_deg, lon_deg)``, first = take-off,
        last = landing) at ``altitude_m`` above the take-off point, leaving at ``departure_unix_s``.

        Raises
        ------
        ValueError
            An empty path, a non-finite coordinate, an altitude or speed <= 0.
        """
        return cls(tuple(tuple(p) for p in path_wgs84), altitude_m, cruise_speed_mps,  # type: ignore[misc]
                   departure_unix_s, climb_speed_mps, descent_speed_mps)

    # ------------------------------------------------------------------ geometry (cached)
    @cached_property
    def frame(self) -> GridFrame:
        """The local plane (tangent at the centre of the path's bounding box)."""
        return local_frame(*bbox_centre(np.asarray(self.path_wgs84)))

    @cached_property
    def _vertices(self) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[LatLon, ...]]:
        """Local xy, cumulative length and WGS84 of the path without repeated consecutive vertices."""
        xy = wgs84_to_xy(self.frame, self.path_wgs84)
        keep = np.concatenate([[True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9])
        xy = xy[keep]
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        ll = tuple(p for p, k in zip(self.path_wgs84, keep, strict=True) if k)
        return xy, cum, ll

    @property
    def length_m(self) -> float:
        """Length of the path [m]."""
        return float(self._vertices[1][-1])

    # ------------------------------------------------------------------ times
    @property
    def climb_end_unix_s(self) -> float:
        """When the vehicle reaches ``altitude_m`` above ``path[0]`` and starts along the path."""
        return self.departure_unix_s + self.altitude_m / self.climb_speed_mps

    @property
    def descent_start_unix_s(self) -> float:
        """When the vehicle reaches ``path[-1]`` and starts descending."""
        return self.climb_end_unix_s + self.length_m / self.cruise_speed_mps

    @property
    def arrival_unix_s(self) -> float:
        """When the vehicle lands at ``path[-1]``."""
        return self.descent_start_unix_s + self.altitude_m / self.descent_speed_mps

    def time_at(self, progress_m: float) -> float:
        """When the vehicle is expected at ``progress_m`` along the path (clipped to the path)."""
        s = min(max(float(progress_m), 0.0), self.length_m)
        return self.climb_end_unix_s + s / self.cruise_speed_mps

    def progress_at(self, t_unix_s: float) -> float:
        """Metres along the path the vehicle is expected to have flown at ``t_unix_s`` (0 before and
        during the climb, ``length_m`` during the descent and after).

        >>> Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=30.0, cruise_speed_mps=10.0,
        ...                     departure_unix_s=0.0).progress_at(20.0)
        100.0
        """
        s = (float(t_unix_s) - self.climb_end_unix_s) * self.cruise_speed_mps
        return min(max(s, 0.0), self.length_m)

    # ------------------------------------------------------------------ positions
    def _xy_at(self, progress_m: float) -> NDArray[np.float64]:
        xy, cum, _ = self._vertices
        s = min(max(float(progress_m), 0.0), float(cum[-1]))
        if len(cum) == 1:
            return np.array(xy[0], dtype=np.float64)
        return np.array([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])

    def point_at(self, progress_m: float) -> LatLon:
        """WGS84 ``(lat_deg, lon_deg)`` of the point ``progress_m`` along the path (clipped); a vertex is
        returned exactly as given."""
        _, cum, ll = self._vertices
        s = min(max(float(progress_m), 0.0), float(cum[-1]))
        i = int(np.searchsorted(cum, s))
        if i < len(cum) and abs(cum[i] - s) < 1e-6:
            return ll[i]
        return xy_to_wgs84(self.frame, self._xy_at(s))[0]

    def expected_at(self, t_unix_s: float) -> tuple[float, float, float]:
        """Expected ``(lat_deg, lon_deg, alt_rel_m)`` at ``t_unix_s``: on the ground at ``path[0]`` before
        departure, climbing vertically there, along the path, descending vertically at ``path[-1]``, on
        the ground there after arrival.

        >>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=30.0, cruise_speed_mps=10.0,
        ...                          departure_unix_s=0.0)
        >>> tt.expected_at(-5.0), tt.expected_at(5.0), tt.expected_at(1e6)
        ((45.0, 7.0, 0.0), (45.0, 7.0, 15.0), (45.0, 7.01, 0.0))
        """
        t = float(t_unix_s)
        if t <= self.departure_unix_s:
            return (*self.path_wgs84[0], 0.0)
        if t < self.climb_end_unix_s:
            return (*self.path_wgs84[0], (t - self.departure_unix_s) * self.climb_speed_mps)
        if t >= self.arrival_unix_s:
            return (*self.path_wgs84[-1], 0.0)
        if t >= self.descent_start_unix_s:
            alt = self.altitude_m - (t - self.descent_start_unix_s) * self.descent_speed_mps
            return (*self.path_wgs84[-1], max(alt, 0.0))
        return (*self.point_at(self.progress_at(t)), self.altitude_m)

    def expected_many(self, t_unix_s: Sequence[float] | NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`expected_at` for many times at once: ``(N, 3)`` rows ``[lat_deg, lon_deg, alt_rel_m]``.

        >>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=30.0, cruise_speed_mps=10.0,
        ...                          departure_unix_s=0.0)
        >>> tt.expected_many([-5.0, 5.0, 1e6]).round(4).tolist()
        [[45.0, 7.0, 0.0], [45.0, 7.0, 15.0], [45.0, 7.01, 0.0]]
        """
        t = np.asarray(t_unix_s, dtype=np.float64).reshape(-1)
        xy, cum, _ = self._vertices
        s = np.clip((t - self.climb_end_unix_s) * self.cruise_speed_mps, 0.0, float(cum[-1]))
        if len(cum) == 1:
            pts = np.repeat(xy[:1], len(t), axis=0)
        else:
            pts = np.column_stack([np.interp(s, cum, xy[:, 0]), np.interp(s, cum, xy[:, 1])])
        out = np.empty((len(t), 3))
        if len(t):
            lat, lon = self.frame.tm_to_wgs84(pts[:, 0], pts[:, 1])
            out[:, 0], out[:, 1] = lat, lon
        climb = (t - self.departure_unix_s) * self.climb_speed_mps
        descent = self.altitude_m - (t - self.descent_start_unix_s) * self.descent_speed_mps
        out[:, 2] = np.clip(np.minimum(np.minimum(climb, descent), self.altitude_m), 0.0, None)
        start, goal = self.path_wgs84[0], self.path_wgs84[-1]
        out[s <= 0.0, :2] = start  # exact vertices where the vehicle stands still
        out[s >= float(cum[-1]), :2] = goal
        return out

    # ------------------------------------------------------------------ monitoring
    def _project(self, p: NDArray[np.float64], s_lo: float, s_hi: float) -> tuple[float, float] | None:
        """Nearest point of the part of the path with progress in ``[s_lo, s_hi]``: (distance, progress)."""
        xy, cum, _ = self._vertices
        if len(cum) == 1:
            return (float(np.hypot(*(p - xy[0]))), 0.0) if s_lo <= 0.0 <= s_hi else None
        a, b = xy[:-1], xy[1:]
        seg = cum[1:] - cum[:-1]
        d = b - a
        t = np.einsum("ij,ij->i", p - a, d) / (seg * seg)
        t_lo = np.maximum((s_lo - cum[:-1]) / seg, 0.0)
        t_hi = np.minimum((s_hi - cum[:-1]) / seg, 1.0)
        ok = t_lo <= t_hi
        if not np.any(ok):
            return None
        t = np.clip(t, t_lo, t_hi)[ok]
        foot = a[ok] + t[:, None] * d[ok]
        dist = np.hypot(*(p - foot).T)
        i = int(np.argmin(dist))
        return float(dist[i]), float(cum[:-1][ok][i] + t[i] * seg[ok][i])

    def deviation(self, t_unix_s: float, lat_deg: float, lon_deg: float, *,
                  window_m: float | None = None) -> Deviation:
        """Where the vehicle at WGS84 ``(lat_deg, lon_deg)`` is with respect to its timetable at ``t_unix_s``.

        The vehicle is projected on the path polyline. Two candidates: the nearest point of the whole path
        and the nearest point of the part within ``window_m`` (default ``max(500 m, 60 s of cruise)``) of
        the expected progress; the one with the smaller ``distance + 0.5 |progress - expected|`` wins. So
        on a path that comes back near itself (out and back, a loop) the leg the vehicle is expected on is
        preferred, while a vehicle far ahead or behind on a plain path is still projected where it is
        (for a straight path outside the window, the global point always wins: ``0.5 < 1``).

        >>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=30.0, cruise_speed_mps=10.0,
        ...                          departure_unix_s=0.0)
        >>> d = tt.deviation(20.0, 45.0005, 7.0)          # 100 m expected, at the start, 56 m north
        >>> round(d.along_track_m), round(d.cross_track_m)
        (-100, 56)
        """
        s_e = self.progress_at(t_unix_s)
        w = max(DEFAULT_WINDOW_M, 60.0 * self.cruise_speed_mps) if window_m is None else float(window_m)
        p = wgs84_to_xy(self.frame, [(lat_deg, lon_deg)])[0]
        best = self._project(p, -math.inf, math.inf)
        assert best is not None
        near = self._project(p, s_e - w, s_e + w)
        if near is not None and (near[0] + _PROGRESS_WEIGHT * abs(near[1] - s_e)
                                 <= best[0] + _PROGRESS_WEIGHT * abs(best[1] - s_e)):
            best = near
        dist, s = best
        return Deviation(along_track_m=s - s_e, cross_track_m=dist, progress_m=s, expected_progress_m=s_e,
                         cruise_speed_mps=self.cruise_speed_mps)

    # ------------------------------------------------------------------ derived timetables and paths
    def shifted(self, dt_s: float) -> Timetable:
        """The same mission leaving ``dt_s`` seconds later (earlier if negative).

        >>> Timetable.from_path([(45.0, 7.0)], altitude_m=3.0, cruise_speed_mps=1.0,
        ...                     departure_unix_s=0.0).shifted(60.0).arrival_unix_s
        63.0
        """
        return replace(self, departure_unix_s=self.departure_unix_s + float(dt_s))

    def between(self, progress_a_m: float, progress_b_m: float) -> list[LatLon]:
        """WGS84 vertices of the part of the path from ``progress_a_m`` to ``progress_b_m`` (clipped, a <= b):
        the point at ``a``, the vertices strictly between, the point at ``b`` (one point if they coincide).

        >>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01)], altitude_m=3.0, cruise_speed_mps=1.0,
        ...                          departure_unix_s=0.0)
        >>> len(tt.between(0.0, 100.0)), len(tt.between(50.0, 50.0))
        (2, 1)
        """
        _, cum, ll = self._vertices
        a = min(max(float(progress_a_m), 0.0), float(cum[-1]))
        b = min(max(float(progress_b_m), a), float(cum[-1]))
        out = [self.point_at(a)]
        out += [ll[i] for i in range(len(cum)) if a + 1e-6 < cum[i] < b - 1e-6]
        if b - a > 1e-6:
            out.append(self.point_at(b))
        return out

    def remaining_from(self, progress_m: float) -> list[LatLon]:
        """The path from ``progress_m`` onward: the point there (WGS84) then the later vertices, ending at
        ``path[-1]`` (just ``[path[-1]]`` at or past the end).

        >>> tt = Timetable.from_path([(45.0, 7.0), (45.0, 7.01), (45.01, 7.01)], altitude_m=3.0,
        ...                          cruise_speed_mps=1.0, departure_unix_s=0.0)
        >>> [(round(a, 4), round(b, 4)) for a, b in tt.remaining_from(393.4)]
        [(45.0, 7.005), (45.0, 7.01), (45.01, 7.01)]
        >>> tt.remaining_from(1e9)
        [(45.01, 7.01)]
        """
        return self.between(progress_m, self.length_m)
