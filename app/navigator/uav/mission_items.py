"""The MAVLink mission the navigator uploads for a planned path (SPEC §4), and its in-flight update.

Items are dicts with exactly the keys of the agent's ``protocol.MissionItemSpec`` (``command, frame,
lat_deg, lon_deg, alt_m, param1, param2, param3, param4, autocontinue``; ``param4`` ``None`` is sent as
NaN: keep the yaw). The layout is fixed, so an item number means the same in every mission and its
updates:

====  ==========================  ==========================================================
seq   command                     meaning
====  ==========================  ==========================================================
0     MAV_CMD_NAV_TAKEOFF (22)    climb vertically at ``path[0]`` to ``altitude_m``
1     MAV_CMD_DO_CHANGE_SPEED     param1 = 1 (ground speed), param2 = ``cruise_speed_mps``
      (178)                       (param3 = -1: throttle unchanged, param4 = 0: absolute)
2...  MAV_CMD_NAV_WAYPOINT (16)   ``path[1:]`` at ``altitude_m``, param2 = acceptance radius,
                                  param1 = 0 (no hold: vertices are passed without stopping)
last  MAV_CMD_NAV_LAND (21)       land at ``path[-1]``
====  ==========================  ==========================================================

Positioned items use frame 3 (``MAV_FRAME_GLOBAL_RELATIVE_ALT``: altitude above the take-off point) as
PX4 and QGroundControl do in ``MISSION_ITEM_INT`` (the ``_INT`` frame 6 is deprecated); the speed item
has no position: frame 2 (``MAV_FRAME_MISSION``), lat/lon/alt 0.

The last path point gets a waypoint *and* the landing item (as :func:`app.navigator.uav.qgc.export_plan`
does): the vehicle reaches the goal at mission altitude, then lands vertically, which is what the
timetable (:class:`app.coordinator.timetable.Timetable`) expects; a lone LAND item would let an autopilot
descend on the way to the goal.

>>> [it["command"] for it in mission_items([(45.0, 7.0), (45.001, 7.0), (45.002, 7.0)], altitude_m=30.0,
...                                        cruise_speed_mps=8.0)]
[22, 178, 16, 16, 21]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString

from app.navigator.uav.qgc import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
)

__all__ = [
    "FIRST_WAYPOINT_SEQ",
    "ITEM_KEYS",
    "MAV_CMD_DO_CHANGE_SPEED",
    "mission_items",
    "updated_mission",
    "waypoints_of_dubins",
]

#: MAV_CMD_DO_CHANGE_SPEED (not in :mod:`app.navigator.uav.qgc`, which writes no speed item).
MAV_CMD_DO_CHANGE_SPEED = 178
#: Sequence number of the first item after take-off and speed: the first waypoint (or the landing).
FIRST_WAYPOINT_SEQ = 2
_SPEED_TYPE_GROUND = 1.0

ITEM_KEYS = ("command", "frame", "lat_deg", "lon_deg", "alt_m", "param1", "param2", "param3", "param4",
             "autocontinue")


def _item(command: int, frame: int, lat: float, lon: float, alt: float, p1: float = 0.0, p2: float = 0.0,
          p3: float = 0.0, p4: float | None = None) -> dict[str, Any]:
    return {"command": int(command), "frame": int(frame), "lat_deg": float(lat), "lon_deg": float(lon),
            "alt_m": float(alt), "param1": float(p1), "param2": float(p2), "param3": float(p3),
            "param4": None if p4 is None else float(p4), "autocontinue": True}


def mission_items(path_wgs84: Sequence[tuple[float, float]], *, altitude_m: float, cruise_speed_mps: float,
                  acceptance_radius_m: float = 5.0) -> list[dict[str, Any]]:
    """The MAVLink mission flying ``path_wgs84`` (WGS84 ``(lat_deg, lon_deg)``; first = take-off, last =
    landing) at ``altitude_m`` above the take-off point and ``cruise_speed_mps`` (module docstring for
    the layout).

    Raises
    ------
    ValueError
        An empty path, a coordinate that is not finite WGS84, an altitude, speed or acceptance radius <= 0.

    Examples
    --------
    >>> items = mission_items([(45.0, 7.0)], altitude_m=20.0, cruise_speed_mps=5.0)  # degenerate: one point
    >>> [(it["command"], it["frame"], it["alt_m"]) for it in items]
    [(22, 3, 20.0), (178, 2, 0.0), (21, 3, 0.0)]
    """
    wps = [(float(a), float(b)) for a, b in path_wgs84]
    if not wps:
        raise ValueError("a mission needs at least one path point")
    if not all(math.isfinite(a) and math.isfinite(b) and -90 <= a <= 90 and -180 <= b <= 180 for a, b in wps):
        raise ValueError("path points must be finite WGS84 (lat_deg, lon_deg)")
    for name, v in (("altitude_m", altitude_m), ("cruise_speed_mps", cruise_speed_mps),
                    ("acceptance_radius_m", acceptance_radius_m)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    alt, rel = float(altitude_m), MAV_FRAME_GLOBAL_RELATIVE_ALT
    items = [
        _item(MAV_CMD_NAV_TAKEOFF, rel, *wps[0], alt),
        _item(MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, 0.0, 0.0, 0.0, _SPEED_TYPE_GROUND,
              float(cruise_speed_mps), -1.0, 0.0),
    ]
    items += [_item(MAV_CMD_NAV_WAYPOINT, rel, lat, lon, alt, 0.0, float(acceptance_radius_m))
              for lat, lon in wps[1:]]
    items.append(_item(MAV_CMD_NAV_LAND, rel, *wps[-1], 0.0))
    return items


def updated_mission(remaining_wgs84: Sequence[tuple[float, float]], *, altitude_m: float,
                    cruise_speed_mps: float,
                    acceptance_radius_m: float = 5.0) -> tuple[list[dict[str, Any]], int]:
    """The mission to upload in flight: the remaining path from the vehicle's position
    (``remaining_wgs84[0]``) to the goal, in the layout of :func:`mission_items`, and the item to make
    current (``MISSION_SET_CURRENT`` / the upload's current item).

    The take-off item (at the vehicle's position) keeps the numbering and is skipped: ``first_item`` is
    :data:`FIRST_WAYPOINT_SEQ`, the first waypoint (the landing if no waypoint remains). Starting there
    also skips the speed item: the vehicle keeps its current speed; to change the cruise speed in flight,
    start at item 1 instead, or send ``MAV_CMD_DO_CHANGE_SPEED`` as a command.

    Examples
    --------
    >>> items, first = updated_mission([(45.0005, 7.0), (45.002, 7.0)], altitude_m=30.0, cruise_speed_mps=8.0)
    >>> [it["command"] for it in items], first, items[first]["lat_deg"]
    ([22, 178, 16, 21], 2, 45.002)
    >>> updated_mission([(45.002, 7.0)], altitude_m=30.0, cruise_speed_mps=8.0)[1]  # degenerate: at the goal
    2
    """
    items = mission_items(remaining_wgs84, altitude_m=altitude_m, cruise_speed_mps=cruise_speed_mps,
                          acceptance_radius_m=acceptance_radius_m)
    return items, FIRST_WAYPOINT_SEQ


def waypoints_of_dubins(poses_xy: NDArray[Any], to_wgs84: Callable[[NDArray[np.float64]], Any], *,
                        max_error_m: float = 2.0) -> list[tuple[float, float]]:
    """The fewest waypoints whose polyline stays within ``max_error_m`` of a densely sampled Dubins path.

    ``poses_xy`` is ``(N, 3)`` ``[x_m, y_m, heading_rad]`` in the planning frame (local ENU metres, as
    ``DubinsSmoothing.poses`` in ``result.extras["dubins"]``; only x, y are used); ``to_wgs84`` maps an
    ``(K, 2)`` array of local ``[x_m, y_m]`` to ``(K, 2)`` ``[lat_deg, lon_deg]`` (the problem's
    ``to_wgs84``, e.g. ``GridFrame.local_xy_to_wgs84``). Douglas-Peucker (shapely's ``simplify`` without
    topology preservation) in the planning frame: every dense point is within ``max_error_m`` of the
    result, whose vertices are dense points, first and last kept. Returns WGS84 ``(lat_deg, lon_deg)``.

    Examples
    --------
    >>> from app.navigation.frame import GridFrame
    >>> f = GridFrame.centred(10, 10, 10.0, 45.0, 7.0)
    >>> line = np.column_stack([np.linspace(0, 40, 41), np.zeros(41), np.zeros(41)])    # straight
    >>> [(round(a, 5), round(b, 5)) for a, b in waypoints_of_dubins(line, f.local_xy_to_wgs84)]
    [(45.0, 7.0), (45.0, 7.00051)]
    >>> waypoints_of_dubins(np.zeros((0, 3)), f.local_xy_to_wgs84)       # degenerate: no pose
    []
    """
    if not (math.isfinite(max_error_m) and max_error_m > 0):
        raise ValueError(f"max_error_m must be > 0, got {max_error_m!r}")
    p = np.asarray(poses_xy, dtype=np.float64)
    if p.size == 0:
        return []
    if p.ndim != 2 or p.shape[1] < 2:
        raise ValueError(f"poses_xy must be (N, 2) or (N, 3), got shape {p.shape}")
    xy = p[:, :2]
    keep = np.concatenate([[True], np.any(np.diff(xy, axis=0) != 0.0, axis=1)])
    xy = xy[keep]
    if len(xy) >= 3:
        xy = np.asarray(LineString(xy).simplify(float(max_error_m), preserve_topology=False).coords)
    ll = np.asarray(to_wgs84(xy), dtype=np.float64).reshape(-1, 2)
    return [(float(a), float(b)) for a, b in ll]
