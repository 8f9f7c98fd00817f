"""Drives the simulator with MAVSDK (independent MAVLink software) and prints one JSON report.

Run as a subprocess by ``test_mavsdk_interop.py`` (the native library stays out of the pytest
process): ``python mavsdk_driver.py <udp port> <qgc .plan path>``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw
from mavsdk.plugins.telemetry import Telemetry


def wait(pred: Any, timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.1)
    return bool(pred())


def item_tuple(it: Any) -> list[Any]:
    return [it.seq, it.frame, it.command, it.autocontinue, it.x, it.y, round(it.z, 3)]


def _num(v: float) -> float | None:
    return None if math.isnan(v) else float(v)


def main() -> None:
    port, plan_path = int(sys.argv[1]), sys.argv[2]
    report: dict[str, Any] = {}
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        report["connection"] = str(m.add_any_connection(f"udpin://127.0.0.1:{port}"))
        system = m.first_autopilot(8.0)
        if system is None:
            report["error"] = "no autopilot discovered"
            return
        report["system_id"] = system.get_system_id()
        report["autopilot_type"] = str(system.autopilot_type())
        tel, act, mission = Telemetry(system), Action(system), MissionRaw(system)
        wait(lambda: tel.health().is_home_position_ok and math.isfinite(tel.battery().remaining_percent), 5.0)
        report["armable_seen"] = wait(lambda: tel.health().is_armable, 5.0)
        pos, bat, health = tel.position(), tel.battery(), tel.health()
        report["start"] = {
            "lat": pos.latitude_deg, "lon": pos.longitude_deg, "amsl": pos.absolute_altitude_m,
            "rel": pos.relative_altitude_m, "armed": tel.armed(), "mode": tel.flight_mode().name,
            "battery_pct": bat.remaining_percent, "battery_v": bat.voltage_v,
            "armable": health.is_armable, "home_ok": health.is_home_position_ok,
            "global_ok": health.is_global_position_ok,
        }
        act.set_takeoff_altitude(12.0)
        report["takeoff_alt_param"] = act.get_takeoff_altitude()
        act.arm()
        report["armed_after_arm"] = wait(tel.armed, 3.0)
        act.takeoff()
        report["mode_takeoff"] = wait(lambda: tel.flight_mode().name == "TAKEOFF", 3.0)
        report["reached_alt"] = wait(
            lambda: tel.position().relative_altitude_m > 11.5 and tel.flight_mode().name == "HOLD", 20.0)
        report["in_air"] = tel.in_air()
        report["alt_at_hold"] = tel.position().relative_altitude_m
        act.land()
        report["mode_land"] = wait(lambda: tel.flight_mode().name == "LAND", 3.0)
        report["disarmed_after_land"] = wait(lambda: not tel.armed(), 30.0)
        report["alt_after_land"] = tel.position().relative_altitude_m

        # mission: upload, download, fly
        lat0, lon0 = report["start"]["lat"], report["start"]["lon"]
        dlat = 30.0 / 111_132.0
        dlon = 40.0 / (111_320.0 * math.cos(math.radians(lat0)))
        pts = [(22, lat0, lon0, 10.0), (16, lat0, lon0 + dlon, 10.0), (16, lat0 + dlat, lon0 + dlon, 15.0),
               (21, lat0 + dlat, lon0 + dlon, 0.0)]
        items = [MissionItem(seq=i, frame=6, command=c, current=int(i == 0), autocontinue=1, param1=0.0,
                             param2=0.0, param3=0.0, param4=float("nan"), x=round(la * 1e7),
                             y=round(lo * 1e7),
                             z=z, mission_type=0) for i, (c, la, lo, z) in enumerate(pts)]
        mission.upload_mission(items)
        down = mission.download_mission()
        report["mission_roundtrip"] = [item_tuple(x) for x in down] == [item_tuple(x) for x in items]
        act.arm()
        mission.start_mission()
        report["mode_mission"] = wait(lambda: tel.flight_mode().name == "MISSION", 3.0)
        report["mission_finished"] = wait(lambda: not tel.armed() and mission.is_mission_finished(), 60.0)
        end = tel.position()
        report["mission_end"] = {"lat": end.latitude_deg, "lon": end.longitude_deg,
                                 "rel": end.relative_altitude_m, "target": [lat0 + dlat, lon0 + dlon]}
        progress = mission.mission_progress()
        report["mission_progress"] = [progress.current, progress.total]

        # a QGroundControl plan imported by MAVSDK, uploaded and downloaded unchanged
        imported = mission.import_qgroundcontrol_mission(plan_path)
        mission.upload_mission(imported.mission_items)
        back = mission.download_mission()
        report["qgc_plan_items"] = len(imported.mission_items)
        sent = [item_tuple(x) for x in imported.mission_items]
        report["qgc_roundtrip"] = [item_tuple(x) for x in back] == sent
        report["qgc_downloaded"] = [
            {"seq": x.seq, "frame": x.frame, "command": x.command, "current": x.current,
             "autocontinue": x.autocontinue, "param1": _num(x.param1), "param2": _num(x.param2),
             "param3": _num(x.param3), "param4": _num(x.param4), "x_lat_e7": x.x, "y_lon_e7": x.y,
             "z": _num(x.z), "mission_type": x.mission_type} for x in back]
    except Exception as exc:  # reported, the test fails with the reason
        report["error"] = f"{type(exc).__name__}: {exc}"
    finally:
        print("REPORT " + json.dumps(report), flush=True)
        m.destroy()


if __name__ == "__main__":
    main()
