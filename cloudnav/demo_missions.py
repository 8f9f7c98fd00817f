"""Demo missions for the simulated drones of ``cloudnav up``: each drone is sent, through the mission API,
from its home over central Helsinki to a landing site and back, again and again, so a new user sees drones
flying within a minute. The Coordination Manager builds the risk map of each operational area (the carried
OSM buildings), plans with riskRRT^X, uploads and monitors the mission. Stops with the process.

The sites lie where the ADPM EVO's risk at 50 m is below the ELOS (north of the centre: Töölönlahti, the
railway yards, Kruununhaka): the dense centre is above it for this aircraft (thesis §3.4), and a mission
whose start or goal is there is refused with the reason.

An automatic client (a ``service`` token from ``cloudnav up``): while an operator holds a drone (a command,
an abort, an operator's mission) its new missions are refused with 409 ``operator_hold``; the loop waits and
tries again, logging the pause once.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence

from cloudnav.demo_robots import HELD_RETRY_S, held_by_operator

log = logging.getLogger(__name__)

#: (lat, lon) landing sites of the demo drones, WGS84, each reached from the drone's home and back
DEMO_SITES: tuple[tuple[float, float], ...] = ((60.17837, 24.95195), (60.17612, 24.94817))
TERMINAL = ("completed", "aborted", "failed")


def run_missions(base_url: str, token: str, vehicle_id: str, site: tuple[float, float],
                 stop: threading.Event | None = None, per_mission_timeout_s: float = 600.0) -> None:
    """Fly ``vehicle_id`` to ``site`` and back home, forever (until ``stop``): the next mission when one
    ended (or after ``per_mission_timeout_s``). Every request has a time-out; refusals are logged once."""
    import httpx

    stop = stop or threading.Event()
    home: tuple[float, float] | None = None
    outbound = True
    last_refusal = ""
    held = False
    with httpx.Client(base_url=base_url, headers={"Authorization": f"Bearer {token}"}, timeout=10.0) as http:
        while not stop.is_set():
            try:
                if home is None:
                    v = http.get(f"/api/v1/vehicles/{vehicle_id}")
                    t = (v.json().get("telemetry") or {}) if v.status_code == 200 else {}
                    if t.get("lat_deg") is None:
                        stop.wait(3.0)
                        continue
                    home = (float(t["lat_deg"]), float(t["lon_deg"]))
                lat, lon = site if outbound else home
                r = http.post("/api/v1/missions", json={
                    "vehicle_id": vehicle_id, "goal": {"lat_deg": lat, "lon_deg": lon}, "altitude_m": 50.0,
                    "mission_type": "inspection", "aircraft": "evo", "name": "demo"})
            except httpx.HTTPError as exc:
                log.debug("demo mission for %s: %s", vehicle_id, exc)
                stop.wait(3.0)
                continue
            why = held_by_operator(r)
            if why is not None:  # an operator has the drone: wait for the release, say so once
                if not held:
                    log.info("demo missions of %s paused: %s", vehicle_id, why)
                    held = True
                stop.wait(HELD_RETRY_S)
                continue
            if held and r.status_code == 202:
                log.info("demo missions of %s resumed: the operator released it", vehicle_id)
            held = False
            if r.status_code != 202:  # offline, busy (an operator's mission), or refused: try again later
                msg = r.text[:300]
                if msg != last_refusal:
                    log.info("demo mission for %s not accepted (%s): %s", vehicle_id, r.status_code, msg)
                    last_refusal = msg
                stop.wait(10.0)
                continue
            mission_id = r.json()["id"]
            waited = 0.0
            while not stop.wait(3.0):
                waited += 3.0
                try:
                    state = http.get(f"/api/v1/missions/{mission_id}").json().get("state")
                except (httpx.HTTPError, ValueError):
                    continue
                if state in TERMINAL or waited > per_mission_timeout_s:
                    break
            outbound = not outbound
            stop.wait(5.0)


def start_missions_in_background(base_url: str, token: str, vehicle_ids: Sequence[str]) -> threading.Event:
    """One daemon thread per drone; returns the event that stops them."""
    stop = threading.Event()
    for j, vid in enumerate(vehicle_ids):
        threading.Thread(target=run_missions, args=(base_url, token, vid, DEMO_SITES[j % len(DEMO_SITES)]),
                         kwargs={"stop": stop}, name=f"missions-{vid}", daemon=True).start()
    return stop
