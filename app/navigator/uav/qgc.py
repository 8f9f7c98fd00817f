"""QGroundControl ``.plan`` export and import (the format MAVSDK's
``MissionRaw.import_qgroundcontrol_mission`` reads), plus the Mission Planner ``QGC WPL 110`` text format.

Export: take-off at the first waypoint, one ``MAV_CMD_NAV_WAYPOINT`` per later path waypoint at the mission
altitude (``MAV_FRAME_GLOBAL_RELATIVE_ALT``: metres above the take-off point), land at the last one.

Import follows MAVSDK's rules (``cpp/src/mavsdk/plugins/mission_raw/mission_import.cpp``), so that a file
MAVSDK rejects is rejected here with :class:`QgcPlanError`:

* top-level ``version`` must be 1, a ``mission`` object must exist and its ``version`` must be 2;
* ``SimpleItem``: ``params`` has 7 entries (``null`` = NaN), ``frame``, ``command``, ``autoContinue`` present;
  in global frames ``x``/``y`` are ``round(lat/lon * 1e7)``, otherwise ``round(param)``;
* ``ComplexItem``: only ``complexItemType == "survey"`` of version 5, expanded from its
  ``TransectStyleComplexItem.Items``; any other complex item (e.g. ``StructureScan``) is refused;
* items of unknown ``type`` are skipped; items are renumbered from 0 and the first is marked current;
* for ArduPilot the ``plannedHomePosition`` becomes item 0 (``MAV_FRAME_GLOBAL_INT`` waypoint).

>>> plan = export_plan([(45.0, 7.0), (45.001, 7.001)], altitude_m=30.0)
>>> [(i.command, i.z) for i in import_plan(plan)]
[(22, 30.0), (16, 30.0), (21, 0.0)]
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from typing import Any, Literal

from app.navigator.uav.exceptions import QgcPlanError

__all__ = [
    "GLOBAL_FRAMES",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL_INT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MissionItem",
    "export_plan",
    "import_plan",
    "import_wpl",
]

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_INT = 5
#: frames whose x/y are latitude/longitude (sent as degrees * 1e7)
GLOBAL_FRAMES = frozenset({0, 3, 5, 6, 10, 11})
FIRMWARE_PX4 = 12
VEHICLE_QUADROTOR = 2
PLAN_VERSION = 1
MISSION_VERSION = 2
SURVEY_VERSION = 5


@dataclass(frozen=True)
class MissionItem:
    """A MAVLink ``MISSION_ITEM_INT`` as MAVSDK's ``MissionRaw.MissionItem`` (x/y: degrees * 1e7 in global
    frames). ``param4`` NaN means "yaw unchanged"."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = 0

    def to_dict(self) -> dict[str, Any]:
        """Keys of ``mavsdk_expected_import.json`` (``x_lat_e7``, ``y_lon_e7``; NaN as ``None``)."""
        d = asdict(self)
        d["x_lat_e7"] = d.pop("x")
        d["y_lon_e7"] = d.pop("y")
        for k in ("param1", "param2", "param3", "param4", "z"):
            if isinstance(d[k], float) and math.isnan(d[k]):
                d[k] = None
        return d


# ------------------------------------------------------------------------------------------------ export
def _simple(seq: int, command: int, lat: float, lon: float, alt: float) -> dict[str, Any]:
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": alt,
        "AltitudeMode": 1,
        "autoContinue": True,
        "command": command,
        "doJumpId": seq + 1,
        "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
        "params": [0, 0, 0, None, lat, lon, alt],
        "type": "SimpleItem",
    }


def export_plan(
    waypoints_latlon: Iterable[Sequence[float]],
    *,
    altitude_m: float,
    cruise_speed_mps: float = 10.0,
    hover_speed_mps: float = 5.0,
    home_altitude_amsl_m: float = 0.0,
) -> dict[str, Any]:
    """A QGroundControl ``.plan`` document (a dict: ``json.dumps`` it) flying ``waypoints_latlon``.

    Parameters
    ----------
    waypoints_latlon
        ``(lat_deg, lon_deg)`` of the path, first = take-off point, last = landing point.
    altitude_m
        Mission altitude above the take-off point (relative frame), metres.
    cruise_speed_mps, hover_speed_mps
        Speeds QGroundControl shows for the plan.
    home_altitude_amsl_m
        Altitude of the take-off point above mean sea level (``plannedHomePosition``).

    Raises
    ------
    ValueError
        No waypoint, a non-finite coordinate or an altitude <= 0.

    Examples
    --------
    >>> doc = export_plan([(45.0, 7.0)], altitude_m=20.0)   # degenerate: start == goal
    >>> [it["command"] for it in doc["mission"]["items"]]
    [22, 21]
    """
    wps = [(float(a), float(b)) for a, b in waypoints_latlon]
    if not wps:
        raise ValueError("a mission needs at least one waypoint")
    if not all(math.isfinite(a) and math.isfinite(b) and -90 <= a <= 90 and -180 <= b <= 180 for a, b in wps):
        raise ValueError("waypoints must be finite WGS84 (lat, lon) degrees")
    if not (math.isfinite(altitude_m) and altitude_m > 0):
        raise ValueError(f"altitude_m must be > 0, got {altitude_m}")
    alt = float(altitude_m)
    items = [_simple(0, MAV_CMD_NAV_TAKEOFF, *wps[0], alt)]
    for lat, lon in wps[1:]:
        items.append(_simple(len(items), MAV_CMD_NAV_WAYPOINT, lat, lon, alt))
    land = _simple(len(items), MAV_CMD_NAV_LAND, *wps[-1], 0.0)
    items.append(land)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "CloudNav",
        "mission": {
            "cruiseSpeed": float(cruise_speed_mps),
            "firmwareType": FIRMWARE_PX4,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": float(hover_speed_mps),
            "items": items,
            "plannedHomePosition": [wps[0][0], wps[0][1], float(home_altitude_amsl_m)],
            "vehicleType": VEHICLE_QUADROTOR,
            "version": MISSION_VERSION,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": PLAN_VERSION,
    }


# ------------------------------------------------------------------------------------------------ import
def _num(v: Any, what: str) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise QgcPlanError(f"{what} must be a number or null, got {v!r}")
    return float(v)


def _xy(frame: int, v: float) -> int:
    if math.isnan(v):
        return 0
    w = v * 1e7 if frame in GLOBAL_FRAMES else v
    return int(math.copysign(math.floor(abs(w) + 0.5), w))  # std::round: halves away from zero


def _simple_item(js: Any, where: str) -> MissionItem:
    if not isinstance(js, dict):
        raise QgcPlanError(f"{where}: an item must be an object")
    params = js.get("params")
    if not isinstance(params, list) or len(params) != 7:
        raise QgcPlanError(f"{where}: 'params' must be a list of 7 values")
    for key in ("frame", "command", "autoContinue"):
        if key not in js or js[key] is None:
            raise QgcPlanError(f"{where}: '{key}' is missing")
    frame, command = js["frame"], js["command"]
    if not (isinstance(frame, int) and isinstance(command, int)) or isinstance(frame, bool):
        raise QgcPlanError(f"{where}: 'frame' and 'command' must be integers")
    p = [_num(v, f"{where}.params[{i}]") for i, v in enumerate(params)]
    return MissionItem(
        seq=0, frame=frame, command=command, current=0, autocontinue=1 if js["autoContinue"] else 0,
        param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=_xy(frame, p[4]), y=_xy(frame, p[5]),
        z=0.0 if math.isnan(p[6]) else p[6],
    )


def _complex_items(js: dict[str, Any], where: str) -> list[MissionItem]:
    kind = js.get("complexItemType")
    if kind != "survey":
        raise QgcPlanError(f"{where}: complex item type {kind!r} is not supported (only 'survey')")
    if js.get("version") != SURVEY_VERSION:
        raise QgcPlanError(f"{where}: survey version {js.get('version')!r} is not {SURVEY_VERSION}")
    ts = js.get("TransectStyleComplexItem")
    if not isinstance(ts, dict) or not isinstance(ts.get("Items"), list):
        raise QgcPlanError(f"{where}: survey has no TransectStyleComplexItem.Items")
    out = []
    for j, sub in enumerate(ts["Items"]):
        if not (isinstance(sub, dict) and sub.get("type") == "SimpleItem"):
            raise QgcPlanError(f"{where}.Items[{j}]: only SimpleItem expected in a survey")
        out.append(_simple_item(sub, f"{where}.Items[{j}]"))
    return out


def _renumber(items: list[MissionItem]) -> list[MissionItem]:
    from dataclasses import replace

    out = [replace(it, seq=i) for i, it in enumerate(items)]
    if out:
        out[0] = replace(out[0], current=1)
    return out


def import_plan(plan: str | bytes | dict[str, Any], autopilot: Literal["px4", "ardupilot"] = "px4"
                ) -> list[MissionItem]:
    """Mission items of a QGroundControl ``.plan`` (text or parsed), as MAVSDK imports them.

    Raises :class:`QgcPlanError` (MAVSDK's ``FailedToParseQgcPlan``) naming what is wrong.
    """
    if isinstance(plan, str | bytes):
        try:
            doc = json.loads(plan)
        except (ValueError, UnicodeDecodeError) as e:
            raise QgcPlanError(f"not JSON: {e}") from None
    else:
        doc = plan
    if not isinstance(doc, dict):
        raise QgcPlanError("a .plan must be a JSON object")
    if doc.get("version") != PLAN_VERSION:
        raise QgcPlanError(f"plan version {doc.get('version')!r} is not {PLAN_VERSION}")
    mission = doc.get("mission")
    if not isinstance(mission, dict) or not mission:
        raise QgcPlanError("no mission found in the .plan")
    if mission.get("version") != MISSION_VERSION:
        raise QgcPlanError(f"mission version {mission.get('version')!r} is not {MISSION_VERSION}")
    raw = mission.get("items", [])
    if not isinstance(raw, list):
        raise QgcPlanError("mission.items must be a list")
    items: list[MissionItem] = []
    for i, js in enumerate(raw):
        where = f"mission.items[{i}]"
        kind = js.get("type") if isinstance(js, dict) else None
        if kind == "SimpleItem":
            items.append(_simple_item(js, where))
        elif kind == "ComplexItem":
            items.extend(_complex_items(js, where))
        # unknown item types are skipped, as MAVSDK does
    items = _renumber(items)
    if autopilot == "ardupilot":
        home = mission.get("plannedHomePosition")
        if home is not None:
            if not (isinstance(home, list) and len(home) == 3):
                raise QgcPlanError("plannedHomePosition must be [lat, lon, alt]")
            lat, lon, alt = (_num(v, "plannedHomePosition") for v in home)
            home_item = MissionItem(0, MAV_FRAME_GLOBAL_INT, MAV_CMD_NAV_WAYPOINT, 0, 1, 0.0, 0.0, 0.0, 0.0,
                                    _xy(MAV_FRAME_GLOBAL_INT, lat), _xy(MAV_FRAME_GLOBAL_INT, lon), alt)
            from dataclasses import replace

            items = [home_item, *(replace(it, seq=it.seq + 1) for it in items)]
    elif autopilot != "px4":
        raise ValueError(f"autopilot must be 'px4' or 'ardupilot', got {autopilot!r}")
    return items


def import_wpl(text: str) -> list[MissionItem]:
    """Mission items of a Mission Planner ``QGC WPL 110`` file (tab-separated, one item a line).

    Columns: seq, current, frame, command, param1-4, x (lat), y (lon), z, autocontinue.
    """
    lines = [ln for ln in text.replace("\r\n", "\n").split("\n") if ln.strip()]
    if not lines or lines[0].strip() != "QGC WPL 110":
        raise QgcPlanError("not a 'QGC WPL 110' file (bad header)")
    items = []
    for n, ln in enumerate(lines[1:], start=2):
        f = ln.split("\t") if "\t" in ln else ln.split()
        if len(f) != 12:
            raise QgcPlanError(f"line {n}: 12 fields expected, got {len(f)}")
        try:
            seq, cur, frame, cmd = (int(v) for v in f[:4])
            p = [float(v) for v in f[4:11]]
            auto = int(f[11])
        except ValueError:
            raise QgcPlanError(f"line {n}: not numbers") from None
        items.append(MissionItem(seq, frame, cmd, cur, auto, p[0], p[1], p[2], p[3], _xy(frame, p[4]),
                                 _xy(frame, p[5]), p[6]))
    return items



