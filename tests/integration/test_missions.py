"""Drone missions end to end on the real system (API with the Coordination Manager, Celery worker, Redis, the
Zenoh router, UAS agents on MAVLink simulators): a mission requested over HTTP is planned, uploaded, flown
and completed; the thesis' Ch. 5 flight (the EVO at 50 m over central Helsinki, riskRRT^X offline, a
population update in flight, online re-plan from the reported position, the updated mission flown, landing
at the goal); every 4xx of the mission API with its message."""

from __future__ import annotations

import itertools
import json
import math
import time

import numpy as np
import pytest

from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry
from tests.integration.conftest import TOKEN, wait_until

pytestmark = [pytest.mark.integration]

HOME_1 = (60.1690, 24.9415)  # uav-1's home in the system fixture (system id 1)
HOME_2 = (60.1690, 24.9420)  # uav-2's
GEO = MapGeometry(rows=80, cols=100, cell_size_m=10.0, anchor_lat_deg=60.1700, anchor_lon_deg=24.9420)


def _m_per_deg(lat: float) -> tuple[float, float]:
    return 111_195.0, 111_195.0 * math.cos(math.radians(lat))


def cross_track_m(p: tuple[float, float], path: list[list[float]]) -> float:
    """Distance from ``p`` (lat, lon) to the polyline ``path`` (equirectangular metres about ``p``)."""
    ky, kx = _m_per_deg(p[0])
    q = np.array([[(b - p[1]) * kx, (a - p[0]) * ky] for a, b in path])
    best = math.inf
    for a, b in itertools.pairwise(q):
        d = b - a
        t = 0.0 if not d.any() else float(np.clip(-(a @ d) / (d @ d), 0.0, 1.0))
        best = min(best, float(np.hypot(*(a + t * d))))
    return best


def mean_risk_on(stored: StoredRiskMap, path: list[list[float]], step_m: float = 2.0) -> float:
    """Mean risk per unit length of a path on a map, by sampling it every ``step_m`` (an oracle independent
    of the planners' exact segment integrals); forbidden cells count as the map's maximum."""
    r = np.asarray(stored.total_per_h)
    top = float(r.max())
    vals = []
    for (a0, b0), (a1, b1) in itertools.pairwise(path):
        ky, kx = _m_per_deg(a0)
        n = max(1, int(math.hypot((a1 - a0) * ky, (b1 - b0) * kx) / step_m))
        for i in range(n):
            t = (i + 0.5) / n
            row, col = stored.geometry.frame.wgs84_to_cell(a0 + t * (a1 - a0), b0 + t * (b1 - b0))
            row, col = int(row), int(col)
            if 0 <= row < r.shape[0] and 0 <= col < r.shape[1]:
                v = float(r[row, col])
                vals.append(top if v < 0 else v)
    return float(np.mean(vals))


def wait_state(system, mission_id: str, states: set[str], timeout_s: float) -> dict:
    def reached():
        m = system.http.get(f"/api/v1/missions/{mission_id}").json()
        if m["state"] in ("failed", "aborted") and m["state"] not in states:
            raise AssertionError(f"mission {m['state']}: {m['reason']}")
        return m if m["state"] in states else None

    return wait_until(reached, timeout_s, 0.3, f"mission {mission_id} in {states}")


@pytest.fixture(scope="module")
def synthetic_map(system):
    rng = np.random.default_rng(5)
    risk = rng.uniform(1e-8, 3e-7, GEO.shape)
    risk[20:75, 65] = -1.0  # a wall between the homes (column 50) and the goal side
    RiskMapRepository(system.root / "data" / "riskmaps").save(
        StoredRiskMap("mission-test-map", GEO, risk, {}, {"elos_per_h": 1e-6}))
    return GEO


def goal_on(geo: MapGeometry, row: float, col: float) -> dict[str, float]:
    lat, lon = geo.cell_to_wgs84(row, col)
    return {"lat_deg": float(lat), "lon_deg": float(lon)}


def test_a_mission_requested_over_http_is_flown_and_completed(system, synthetic_map):
    r = system.http.post("/api/v1/missions", json={
        "vehicle_id": "uav-2", "goal": goal_on(GEO, 40, 80), "altitude_m": 30.0, "mission_type": "inspection",
        "map_version": "mission-test-map", "planner": "riskastar"})
    assert r.status_code == 202, r.text
    m = r.json()
    assert m["state"] == "planning" and m["priority"] == 30 and r.headers["Location"].endswith(m["id"])
    assert m["operational_area"]["geojson"]["type"] == "Polygon"
    # the WebSocket: snapshot, then every event in order
    from websockets.sync.client import connect

    ws_url = system.base_url.replace("http", "ws") + f"/api/v1/missions/{m['id']}?token={TOKEN}"
    with connect(ws_url, open_timeout=10) as ws:
        snap = json.loads(ws.recv(timeout=10))
        assert snap["type"] == "snapshot" and snap["mission"]["id"] == m["id"]
        active = wait_state(system, m["id"], {"active"}, 60)
        assert active["items"] >= 4 and active["plan"]["path_kind"] in ("dubins", "waypoints")
        path = active["plan"]["path"]
        cols = [GEO.frame.wgs84_to_cell(a, b)[1] for a, b in path]
        assert min(cols) < 65 < max(cols)  # crosses the wall's column ...
        done = wait_state(system, m["id"], {"completed"}, 150)
        seqs, names = [], []
        while True:
            msg = json.loads(ws.recv(timeout=10))
            if msg["type"] == "event":
                seqs.append(msg["event"]["seq"])
                names.append(msg["event"]["name"])
                if msg["event"]["name"] == "mission.completed":
                    break
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # none skipped
    for a, b in [("mission.planned", "mission.uploading"), ("mission.uploaded", "mission.active"),
                 ("mission.took_off", "mission.completed")]:
        assert names.index(a) < names.index(b), names
    track = done["track"]
    airborne = [(t, a, b) for t, a, b, alt in track if alt > 25.0]
    assert len(airborne) >= 5
    worst = max(cross_track_m((a, b), path) for _, a, b in airborne)
    assert worst < 25.0, f"flew {worst:.1f} m off the plan"
    last = track[-1]
    assert cross_track_m((last[1], last[2]), [path[-1], path[-1]]) < 10.0  # landed at the goal
    # ... and went around the wall: no airborne sample in a wall cell
    for _, a, b in airborne:
        row, col = (int(v) for v in GEO.frame.wgs84_to_cell(a, b))
        assert not (20 <= row < 75 and col == 65)
    # the mission's events are on the fleet stream too
    events = system.http.get("/api/v1/events", params={"limit": 200}).json()
    assert any(e["name"] == "mission.completed" and e["data"].get("mission_id") == m["id"] for e in events)
    _report_in_chromium(system, m["id"], done)


def _report_in_chromium(system, mission_id: str, mission: dict) -> None:
    """The risk report renders in a browser with the mission's figures, no script error, nothing fetched."""
    from tests.integration.conftest import chromium

    r = system.http.get(f"/api/v1/missions/{mission_id}/report")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    with chromium() as browser:
        page = browser.new_page(viewport={"width": 390, "height": 844})
        errors: list[str] = []
        outside: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda q: outside.append(q.url) if not (q.url.startswith(system.base_url)
                                                                   or q.url.startswith("data:")) else None)
        page.set_extra_http_headers({"Authorization": f"Bearer {TOKEN}"})
        page.goto(f"{system.base_url}/api/v1/missions/{mission_id}/report", wait_until="load")
        text = page.inner_text("body")
        assert mission_id in text and mission["vehicle_id"] in text
        length = mission["plan"]["metrics"]["length_m"]
        assert f"{length:.0f}" in text.replace(",", "")
        assert page.locator("svg").count() >= 2  # the map and the risk profile
        assert not errors and not outside, (errors, outside)


def test_every_refusal_of_the_mission_api_says_why(system, synthetic_map):
    ok = {"vehicle_id": "uav-1", "goal": goal_on(GEO, 40, 80), "map_version": "mission-test-map"}
    cases = [
        ({**ok, "mission_type": "joyride"}, 422, "unknown_mission_type", "mission_type"),
        ({**ok, "planner": "teleport"}, 422, "unknown_planner", "planner"),
        ({**ok, "aircraft": "zeppelin"}, 422, "unknown_aircraft", "aircraft"),
        ({**ok, "vehicle_id": "uav-99"}, 409, "vehicle_unknown", "vehicle_id"),
        ({**ok, "goal": {"lat_deg": 61.0, "lon_deg": 25.0}}, 422, "goal_outside_map", "goal"),
        ({**ok, "map_version": "no-such-map"}, 422, "unknown_map_version", "map_version"),
        ({**ok, "altitude_m": 900}, 422, "less_than_equal", "altitude_m"),
        ({**ok, "departure_unix_s": 1000.0}, 422, "departure_in_past", "departure_unix_s"),
        ({**ok, "colour": "red"}, 422, "extra_forbidden", "colour"),
        ({"goal": ok["goal"]}, 422, "missing", "vehicle_id"),
    ]
    for body, status, code, field in cases:
        r = system.http.post("/api/v1/missions", json=body)
        assert r.status_code == status, (body, r.text)
        err = r.json()["error"]
        assert (err["code"], err["field"]) == (code, field), (body, err)
        assert err["message"]
    assert system.http.get("/api/v1/missions/nope").status_code == 404
    assert system.http.post("/api/v1/missions/nope/abort").json()["error"]["code"] == "mission_not_found"
    # busy: a second mission for a vehicle that has one
    first = system.http.post("/api/v1/missions", json={**ok, "departure_unix_s": time.time() + 3600})
    assert first.status_code == 202, first.text
    second = system.http.post("/api/v1/missions", json=ok)
    assert second.status_code == 409 and second.json()["error"]["code"] == "vehicle_busy"
    aborted = system.http.post(f"/api/v1/missions/{first.json()['id']}/abort")
    assert aborted.status_code == 200 and aborted.json()["state"] == "aborted"
    again = system.http.post(f"/api/v1/missions/{first.json()['id']}/abort")
    assert again.status_code == 409 and again.json()["error"]["code"] == "mission_state_conflict"
    # roles: a viewer may read but not request
    viewer = system.http.post("/api/v1/tokens", json={"name": "mission viewer", "role": "viewer"}).json()
    h = {"Authorization": f"Bearer {viewer['token']}"}
    assert system.http.get("/api/v1/missions", headers=h).status_code == 200
    r = system.http.post("/api/v1/missions", json=ok, headers=h)
    assert r.status_code == 403 and r.json()["error"]["code"] == "forbidden"


def crowd_census(bbox: list[float], path: list[list[float]], cell_m: float = 50.0) -> dict:
    """An inline census grid over ``bbox``: few people everywhere, a crowd (0.5 people/m²) on the cells within
    60 m of the middle third of ``path`` — the update of Ch. 5 that makes the old path risky."""
    lon0, lat0, lon1, lat1 = bbox
    ky, kx = _m_per_deg((lat0 + lat1) / 2)
    dlat, dlon = cell_m / ky, cell_m / kx
    n = len(path)
    crowd = path[n // 3: max(n // 3 + 2, 2 * n // 3)]
    feats = []
    lat = lat0
    while lat < lat1:
        lon = lon0
        while lon < lon1:
            c = (lat + dlat / 2, lon + dlon / 2)
            near = cross_track_m(c, crowd) < 60.0 if len(crowd) >= 2 else False
            dens = 0.5 if near else 0.002
            ring = [[lon, lat], [lon + dlon, lat], [lon + dlon, lat + dlat], [lon, lat + dlat], [lon, lat]]
            feats.append({"type": "Feature", "geometry": {"type": "Polygon", "coordinates": [ring]},
                          "properties": {"population": dens * cell_m * cell_m}})
            lon += dlon
        lat += dlat
    return {"type": "FeatureCollection", "features": feats}


def test_chapter_5_flight_replanned_in_flight_after_a_population_update(system):
    """Thesis Ch. 5: the EVO at 50 m over a real city map (central Helsinki, OSM buildings), riskRRT^X
    offline; in flight the population layer is updated so the remaining path crosses a crowd; the plan is
    repaired online from the reported position, the updated mission is uploaded and flown, and the drone
    lands at the goal."""
    # take-off and landing sites where the EVO's risk at 50 m is below the ELOS (the planner refuses others)
    system.start_uav("uav-ch5", 7, speedup=3.0, home=(60.17119, 24.93574))
    system.wait_connected("uav", "uav-ch5")
    goal = {"lat_deg": 60.17837, "lon_deg": 24.95195}
    r = system.http.post("/api/v1/missions", json={
        "vehicle_id": "uav-ch5", "goal": goal, "altitude_m": 50.0, "mission_type": "delivery",
        "aircraft": "evo", "planner": "riskrrtx"})
    assert r.status_code == 202, r.text
    mid = r.json()["id"]
    active = wait_state(system, mid, {"active"}, 120)
    assert active["planner"] == "riskrrtx" and active["aircraft"] == "evo"
    old_path = active["plan"]["path"]
    old_version = active["map_version"]
    offline = active["plan"]["metrics"]
    # the population update, once the drone is on its way
    wait_until(lambda: (system.http.get(f"/api/v1/missions/{mid}").json().get("current_item") or 0) >= 3,
               90, 0.3, "the drone past its first waypoints")
    bbox = active["operational_area"]["bbox"]
    upd = system.http.put(f"/api/v1/riskmaps/{old_version}/population",
                          json={"kind": "census", "geojson": crowd_census(bbox, old_path)})
    assert upd.status_code in (200, 202), upd.text
    new_version = upd.json()["id"]

    def updated():
        m = system.http.get(f"/api/v1/missions/{mid}").json()
        if m["state"] != "active":
            raise AssertionError(f"mission {m['state']}: {m['reason']}")
        return m if (m["plan"] or {}).get("revision", 0) >= 1 else None

    m = wait_until(updated, 90, 0.3, "the updated mission uploaded in flight")
    assert m["map_version"] == new_version
    timing = m["last_replan"]
    assert timing["repair_solve_s"] < 1.0, timing  # online re-plan under 1 s (thesis: 0.614 s)
    new_path = m["plan"]["path"]
    # the remaining path's mean risk is lower than the old path's remaining part on the new map
    repo = RiskMapRepository(system.root / "data" / "riskmaps")
    new_map = repo.load(new_version)
    start = new_path[0]
    k = int(np.argmin([cross_track_m((start[0], start[1]), [p, p]) for p in old_path]))
    old_remaining = [list(start), *old_path[k + 1:]]
    risk_old = mean_risk_on(new_map, old_remaining)
    risk_new = mean_risk_on(new_map, new_path)
    assert risk_new < risk_old, (risk_new, risk_old)
    done = wait_state(system, mid, {"completed"}, 200)
    track = done["track"]
    # flown track within a cross-track bound of the plan in force at each time
    t_update = next(e["t_unix_s"] for e in system.http.get(f"/api/v1/missions/{mid}/events").json()
                    if e["name"] == "mission.updated")
    worst = 0.0
    for t, a, b, alt in track:
        if alt < 45.0:
            continue
        if t < t_update - 1.0:
            off = cross_track_m((a, b), old_path)
        elif t > t_update + 5.0:
            off = cross_track_m((a, b), new_path)
        else:  # the switch: either plan is in force
            off = min(cross_track_m((a, b), old_path), cross_track_m((a, b), new_path))
        worst = max(worst, off)
    assert worst < 40.0, f"flew {worst:.1f} m off the plan in force"
    end = track[-1]
    assert cross_track_m((end[1], end[2]), [[goal["lat_deg"], goal["lon_deg"]]] * 2) < 15.0
    print(f"\nCh. 5 figures: offline {offline['length_m']:.0f} m, mean risk "
          f"{offline['mean_risk_per_h']:.3g} /h;"
          f" remaining old path on the new map {risk_old:.3g} /h -> re-planned {risk_new:.3g} /h "
          f"({m['plan']['metrics']['length_m']:.0f} m); repair {timing['repair_solve_s']:.3f} s, "
          f"change seen -> uploaded {timing['detected_to_uploaded_s']:.2f} s")
