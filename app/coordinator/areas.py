"""Operational areas (thesis §2.2.1): the corridor a mission's planner may use and that decides which
vehicles share airspace.

When a mission is requested the Coordination Manager defines its *operational area* from the start and
target positions: here the start-goal segment buffered by a margin, with rounded ends (a "stadium"). The
same construction buffers a planned or flown path (:func:`area_of_path`).

Positions
---------
Every position in this module's API is WGS84 ``(lat_deg, lon_deg)``; GeoJSON output is lon-lat, as
RFC 7946 says. Geometry is computed in a local metric plane: the transverse-Mercator plane tangent at the
centre of the points' bounding box, east/north metres, through the project's one frame type
(:class:`app.navigation.frame.GridFrame`, whose ``wgs84_to_tm`` / ``tm_to_wgs84`` are this plane;
:func:`local_frame`). Its scale error is ``k - 1 ≈ d² / (2 R²)`` at ``d`` metres from the centre: below
3e-6 within 15 km, so distances and lengths of a corridor up to 20 km long (every point within 10 km of
the centre, plus the margin) are within 3e-6 relative of the geodesic ones (≤ 6 cm over 20 km).

Polygons
--------
The buffer is a polygon with 16 segments per quarter circle, built with the radius
``m' = margin / cos(pi / 64)`` so that its edges are tangent to (outside) the exact rounded buffer: the
polygon *contains* the exact buffer (a corridor must not be smaller than promised) and no point of its
outline is farther than ``m' - m = 0.12 %`` of the margin from it. For a segment of length ``L`` its area
is ``2 L m' + 64 tan(pi / 64) m²``: at most 0.12 % above the exact ``2 L m + pi m²``.

>>> a = operational_area((45.0, 7.0), (45.0, 7.01), 100.0)
>>> a.contains(45.0, 7.005), a.contains(45.002, 7.005)
(True, False)
>>> round(a.area_m2 / (2 * 788.5 * 100 + 3.14159 * 100**2), 2)
1.0
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient

from app.navigation.frame import GridFrame

__all__ = [
    "BUFFER_QUAD_SEGS",
    "OperationalArea",
    "area_of_path",
    "bbox_centre",
    "buffer_circumscribed",
    "check_latlon",
    "local_frame",
    "operational_area",
    "wgs84_to_xy",
    "xy_to_wgs84",
]

#: Segments per quarter circle of the polygons that approximate rounded buffers.
BUFFER_QUAD_SEGS = 16

LatLon = tuple[float, float]


# ---------------------------------------------------------------------------------------------- local frame
def local_frame(centre_lat_deg: float, centre_lon_deg: float) -> GridFrame:
    """The local metric plane tangent at a centre: a 1-cell :class:`GridFrame` anchored there, whose
    ``wgs84_to_tm`` / ``tm_to_wgs84`` map WGS84 to east/north metres from the centre (module docstring
    for the error bound).

    >>> f = local_frame(45.0, 7.0)
    >>> [round(float(v), 1) for v in f.wgs84_to_tm(45.0, 7.0)]
    [0.0, 0.0]
    """
    return GridFrame.centred(1, 1, 1.0, float(centre_lat_deg), float(centre_lon_deg))


def check_latlon(points: Sequence[Sequence[float]] | NDArray[Any], name: str) -> NDArray[np.float64]:
    """``(N, 2)`` array of WGS84 ``(lat_deg, lon_deg)`` points; ``ValueError`` (naming ``name``) if empty,
    not pairs, not finite or beyond 85° of latitude."""
    a = np.asarray(points, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 2 or len(a) == 0:
        raise ValueError(f"{name} must be a non-empty sequence of (lat_deg, lon_deg), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(np.abs(a[:, 0]) > 85.0) or np.any(np.abs(a[:, 1]) > 180.0):
        raise ValueError(f"{name} must be finite WGS84 (lat_deg, lon_deg) with |lat| <= 85")
    return a


def bbox_centre(latlon: NDArray[np.float64]) -> LatLon:
    """``(lat_deg, lon_deg)`` of the centre of the bounding box of ``(N, 2)`` WGS84 points."""
    return (float(latlon[:, 0].min() + latlon[:, 0].max()) / 2.0,
            float(latlon[:, 1].min() + latlon[:, 1].max()) / 2.0)


def wgs84_to_xy(frame: GridFrame, points: Sequence[Sequence[float]] | NDArray[Any]) -> NDArray[np.float64]:
    """``(N, 2)`` east/north metres of WGS84 ``(lat_deg, lon_deg)`` points in ``frame``'s plane.

    >>> wgs84_to_xy(local_frame(45.0, 7.0), []).shape          # degenerate: no point
    (0, 2)
    """
    a = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0:
        return np.zeros((0, 2))
    e, n = frame.wgs84_to_tm(a[:, 0], a[:, 1])
    return np.column_stack([np.atleast_1d(e), np.atleast_1d(n)])


def xy_to_wgs84(frame: GridFrame, xy_m: NDArray[Any]) -> list[LatLon]:
    """WGS84 ``(lat_deg, lon_deg)`` of ``(N, 2)`` east/north metres in ``frame``'s plane.

    >>> [(round(a, 6), round(b, 6)) for a, b in xy_to_wgs84(local_frame(45.0, 7.0), np.zeros((1, 2)))]
    [(45.0, 7.0)]
    """
    a = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    if len(a) == 0:
        return []
    lat, lon = frame.tm_to_wgs84(a[:, 0], a[:, 1])
    return [(float(p), float(q)) for p, q in zip(np.atleast_1d(lat), np.atleast_1d(lon), strict=True)]


def buffer_circumscribed(geom: BaseGeometry, radius_m: float,
                         quad_segs: int = BUFFER_QUAD_SEGS) -> Polygon:
    """``geom`` buffered by ``radius_m`` (round caps and joins) with a polygon that contains the exact
    buffer: the vertices of the rounded parts lie on a circle of radius
    ``radius_m / cos(pi / (4 quad_segs))``.

    >>> p = buffer_circumscribed(Point(0.0, 0.0), 10.0)
    >>> p.contains(Point(10.0, 0.0)), round(p.area / (math.pi * 100.0), 3)
    (True, 1.001)
    """
    r = float(radius_m) / math.cos(math.pi / (4 * quad_segs))
    out = geom.buffer(r, quad_segs=quad_segs)
    assert isinstance(out, Polygon)
    return out


# ---------------------------------------------------------------------------------------------- the area
@dataclass(frozen=True)
class OperationalArea:
    """A mission's operational area: a polygon on the Earth.

    Parameters
    ----------
    ring_wgs84
        Closed exterior ring of ``(lat_deg, lon_deg)`` (first == last), counter-clockwise seen from above
        (as :func:`operational_area` builds it).
    margin_m
        The buffer it was built with [m] (information).

    Examples
    --------
    >>> a = operational_area((45.0, 7.0), (45.0, 7.0), 50.0)      # degenerate: start == goal, a disc
    >>> [round(v, 4) for v in a.centre], a.contains(45.0, 7.0)
    ([45.0, 7.0], True)
    """

    ring_wgs84: tuple[tuple[float, float], ...]
    margin_m: float

    def __post_init__(self) -> None:
        ring = tuple((float(a), float(b)) for a, b in self.ring_wgs84)
        check_latlon(ring, "ring_wgs84")
        if len(ring) < 4 or ring[0] != ring[-1]:
            raise ValueError("ring_wgs84 must be a closed ring (first == last) of at least 4 points")
        object.__setattr__(self, "ring_wgs84", ring)
        object.__setattr__(self, "margin_m", float(self.margin_m))

    @property
    def bbox_lonlat(self) -> tuple[float, float, float, float]:
        """``(min_lon, min_lat, max_lon, max_lat)``: the order of the risk-map API's ``area.bbox``."""
        a = np.asarray(self.ring_wgs84)
        return (float(a[:, 1].min()), float(a[:, 0].min()), float(a[:, 1].max()), float(a[:, 0].max()))

    @property
    def centre(self) -> LatLon:
        """``(lat_deg, lon_deg)`` of the centre of the bounding box (the centre of a risk map over it)."""
        min_lon, min_lat, max_lon, max_lat = self.bbox_lonlat
        return ((min_lat + max_lat) / 2.0, (min_lon + max_lon) / 2.0)

    @cached_property
    def frame(self) -> GridFrame:
        """The local plane the geometry is computed in (tangent at :attr:`centre`)."""
        return local_frame(*self.centre)

    @cached_property
    def polygon_local(self) -> Polygon:
        """The area as a shapely polygon in :attr:`frame`'s east/north metres."""
        return Polygon(wgs84_to_xy(self.frame, self.ring_wgs84))

    @property
    def area_m2(self) -> float:
        """Area [m²] (in the local plane: within 6e-6 relative of the geodesic area)."""
        return float(self.polygon_local.area)

    def contains(self, lat_deg: float, lon_deg: float) -> bool:
        """True if the WGS84 point is inside the area or on its border."""
        xy = wgs84_to_xy(self.frame, [(lat_deg, lon_deg)])[0]
        return bool(self.polygon_local.covers(Point(xy)))

    def overlaps(self, other: OperationalArea) -> bool:
        """True if the two areas share any point (touching counts: conservative for "shares airspace").

        >>> a = operational_area((45.0, 7.0), (45.0, 7.01), 100.0)
        >>> a.overlaps(operational_area((45.0, 7.012), (45.0, 7.02), 100.0))    # 157 m apart, 2 x 100 m
        True
        >>> a.overlaps(operational_area((45.01, 7.0), (45.01, 7.01), 100.0))
        False
        """
        theirs = Polygon(wgs84_to_xy(self.frame, other.ring_wgs84))
        return bool(self.polygon_local.intersects(theirs))

    def geojson(self) -> dict[str, Any]:
        """A GeoJSON Polygon (lon-lat order, RFC 7946 counter-clockwise exterior)."""
        return {"type": "Polygon", "coordinates": [[[lon, lat] for lat, lon in self.ring_wgs84]]}


def area_of_path(path: Sequence[tuple[float, float]], margin_m: float) -> OperationalArea:
    """A planned or flown path (WGS84 ``(lat_deg, lon_deg)``) buffered by ``margin_m`` (round ends/joins).

    Raises
    ------
    ValueError
        An empty path, a non-finite coordinate, or ``margin_m`` <= 0 or not finite.

    Examples
    --------
    >>> a = area_of_path([(45.0, 7.0), (45.005, 7.0), (45.005, 7.005)], 20.0)
    >>> a.contains(45.005, 7.0025), a.contains(45.0, 7.005)
    (True, False)
    >>> area_of_path([(45.0, 7.0)], 0.0)                     # degenerate: no margin
    Traceback (most recent call last):
    ...
    ValueError: margin_m must be a finite number > 0, got 0.0
    """
    if not (isinstance(margin_m, int | float) and math.isfinite(margin_m) and margin_m > 0):
        raise ValueError(f"margin_m must be a finite number > 0, got {margin_m!r}")
    latlon = check_latlon(path, "path")
    frame = local_frame(*bbox_centre(latlon))
    xy = wgs84_to_xy(frame, latlon)
    keep = np.concatenate([[True], np.any(np.diff(xy, axis=0) != 0.0, axis=1)])
    xy = xy[keep]
    geom: BaseGeometry = Point(xy[0]) if len(xy) == 1 else LineString(xy)
    poly = orient(buffer_circumscribed(geom, float(margin_m)), 1.0)
    ring = xy_to_wgs84(frame, np.asarray(poly.exterior.coords))
    ring[-1] = ring[0]  # closed exactly, whatever the round trip did
    return OperationalArea(tuple(ring), float(margin_m))


def operational_area(start: tuple[float, float], goal: tuple[float, float],
                     margin_m: float) -> OperationalArea:
    """The operational area of a mission (§2.2.1): the start-goal segment buffered by ``margin_m`` with
    rounded ends. ``start`` and ``goal`` are WGS84 ``(lat_deg, lon_deg)``.

    Raises
    ------
    ValueError
        ``margin_m`` <= 0, or a non-finite position.

    Examples
    --------
    >>> a = operational_area((45.0, 7.0), (45.01, 7.0), 200.0)
    >>> [round(v, 3) for v in a.bbox_lonlat]
    [6.997, 44.998, 7.003, 45.012]
    """
    return area_of_path([start, goal], margin_m)
