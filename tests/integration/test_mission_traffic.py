"""Traffic: three drones with overlapping operational areas and different priorities on the real system
(API with the Coordination Manager, Celery worker, Redis, the Zenoh router, three UAS agents on MAVLink
simulators at 1x, so the wall-clock timetables are the drones' own).

The homes are 30 m apart and the goals 250 m away, so the corridors overlap and the straight paths cross.
Deconfliction is priority-based (§2.2): each lower priority avoids the parts of the higher-priority
trajectories flown during its window, waits while its start or goal lies in one, and shifts its departure
until the timetables keep ``separation_m`` / ``separation_s``. The flown tracks are checked pairwise with
:func:`app.coordinator.intent.track_separation` and an independent brute-force oracle. Then an emergency
is declared on the lowest one: its priority becomes 1000, the others are notified and re-plan, and they
keep clear of it afterwards."""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Iterator

import numpy as np
import pytest

from app.coordinator.intent import track_separation
from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry
from tests.integration.conftest import System, wait_until

pytestmark = [pytest.mark.integration]

SEPARATION_M = 60.0
#: the plans keep SEPARATION_M between the timetables; a flown track deviates from its timetable by the
#: tracking error (seen up to ~7 m here: 53.5 m flown where the timetables kept 60 m), so the flown tracks
#: are checked against the separation less this margin
TRACK_MARGIN_M = 12.0
SEPARATION_S = 10.0
ALTITUDE_M = 20.0
MAP = "traffic-test-map"
#: 800 m x 1000 m around its centre, 10 m cells (row 0 north, column 0 west)
GEO = MapGeometry(rows=80, cols=100, cell_size_m=10.0, anchor_lat_deg=60.1700, anchor_lon_deg=24.9420)
#: vehicle -> (system id, mission type, home cell, goal cell): homes 30 m apart on row 60, goals on row
#: 35 so that the paths of the outer two cross each other over the middle one's
FLEET = {
    "uav-ps": (11, "public_safety", (60, 47), (35, 62)),
    "uav-dl": (12, "delivery", (60, 50), (35, 50)),
    "uav-rc": (13, "recreational", (60, 53), (35, 38)),
}


def cell(rc: tuple[float, float]) -> tuple[float, float]:
    lat, lon = GEO.cell_to_wgs84(*rc)
    return float(lat), float(lon)


def haversine_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    la1, lo1, la2, lo2 = map(math.radians, (a[0], a[1], b[0], b[1]))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * 6_371_008.8 * math.asin(math.sqrt(min(1.0, h)))


def brute_force_separation(a: list[list[float]], b: list[list[float]], separation_s: float) -> float:
    """The oracle: every pair of airborne samples (alt > 1 m) at most ``separation_s`` apart in time, great
    circle distance; ``inf`` if there is no such pair."""
    best = math.inf
    for ta, la, oa, za in a:
        if za <= 1.0:
            continue
        for tb, lb, ob, zb in b:
            if zb > 1.0 and abs(ta - tb) <= separation_s:
                best = min(best, haversine_m((la, oa), (lb, ob)))
    return best


def wait_states(s: System, ids: dict[str, str], states: set[str], timeout_s: float) -> dict[str, dict]:
    def reached():
        out = {}
        for vid, mid in ids.items():
            m = s.http.get(f"/api/v1/missions/{mid}").json()
            if m["state"] in ("failed", "aborted") and m["state"] not in states:
                raise AssertionError(f"{vid}: mission {m['state']}: {m['reason']}")
            if m["state"] not in states:
                return None
            out[vid] = m
        return out

    return wait_until(reached, timeout_s, 0.5, f"missions {sorted(ids)} in {states}")


def events_of(s: System, mid: str) -> list[dict]:
    return s.http.get(f"/api/v1/missions/{mid}/events").json()


@pytest.fixture(scope="module")
def traffic(tmp_path_factory, redis_url) -> Iterator[System]:
    root = tmp_path_factory.mktemp("traffic")
    s = System(root, redis_url)
    s.env.update(
        {
            "CLOUDNAV_MISSION_SEPARATION_M": str(SEPARATION_M),
            "CLOUDNAV_MISSION_SEPARATION_S": str(SEPARATION_S),
            "CLOUDNAV_MISSION_PLANNER": "riskastar",
            "CLOUDNAV_MISSION_MONITOR_HZ": "2",
        }
    )
    try:
        for vid in FLEET:
            s.identity("uav", vid)
        RiskMapRepository(root / "data" / "riskmaps").save(
            StoredRiskMap(MAP, GEO, np.full(GEO.shape, 1e-7), {}, {"elos_per_h": 1e-6})
        )
        s.start_api()
        s.start_worker()
        for vid, (sysid, _, home, _) in FLEET.items():
            s.start_uav(vid, sysid, speedup=1.0, home=cell(home))
        for vid in FLEET:
            s.wait_connected("uav", vid)
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail()}")
        raise
    finally:
        s.shutdown()


def request(s: System, vid: str, goal: tuple[float, float]) -> dict:
    r = s.http.post(
        "/api/v1/missions",
        json={
            "vehicle_id": vid,
            "goal": {"lat_deg": goal[0], "lon_deg": goal[1]},
            "altitude_m": ALTITUDE_M,
            "mission_type": FLEET[vid][1],
            "map_version": MAP,
            "planner": "riskastar",
        },
    )
    assert r.status_code == 202, r.text
    return r.json()


def other_end(s: System, vid: str) -> tuple[float, float]:
    """The goal if the drone is nearer its home, else its home: where its next mission goes."""
    t = s.agent("uav", vid)["telemetry"]
    home, goal = cell(FLEET[vid][2]), cell(FLEET[vid][3])
    here = (t["lat_deg"], t["lon_deg"])
    return goal if haversine_m(here, home) < haversine_m(here, goal) else home


def check_pairwise(
    done: dict[str, dict], priority: dict[str, int], *, after_unix_s: float = -math.inf, label: str
) -> dict[tuple[str, str], float]:
    """Every lower-priority vehicle kept SEPARATION_M from every higher one (samples within SEPARATION_S):
    the library's figure and the brute-force oracle agree, and both are at least the separation."""
    tracks = {v: [p for p in m["track"] if p[0] >= after_unix_s] for v, m in done.items()}
    out = {}
    for hi, lo in itertools.permutations(tracks, 2):
        if priority[hi] <= priority[lo]:
            continue
        d = track_separation(tracks[lo], tracks[hi], separation_s=SEPARATION_S)
        oracle = brute_force_separation(tracks[lo], tracks[hi], SEPARATION_S)
        out[(hi, lo)] = d
        print(
            f"{label}: {lo} (priority {priority[lo]}) from {hi} (priority {priority[hi]}): min "
            f"{d:.1f} m within {SEPARATION_S:g} s (oracle {oracle:.1f} m; {len(tracks[lo])} and "
            f"{len(tracks[hi])} samples)"
        )
        if math.isfinite(oracle):
            assert abs(d - oracle) < 1.0, (hi, lo, d, oracle)
        else:
            assert not math.isfinite(d)
    for (hi, lo), d in out.items():
        assert d >= SEPARATION_M - TRACK_MARGIN_M, (
            f"{label}: {lo} came {d:.1f} m close to {hi} (separation {SEPARATION_M} m planned, "
            f"{TRACK_MARGIN_M} m tracking margin)")
    return out


def test_three_drones_with_different_priorities_keep_their_separation(traffic):
    s = traffic
    t0 = time.monotonic()
    # in priority order, each once the one above has its timetable: requested in the same second, a lower
    # one may be planned before the higher one has a timetable and then fly without avoiding it (see
    # test_missions_requested_together_are_deconflicted)
    ids: dict[str, str] = {}
    for vid, (_, _, _, goal) in FLEET.items():
        ids[vid] = request(s, vid, cell(goal))["id"]
        wait_states(s, {vid: ids[vid]}, {"planned", "uploading", "active"}, 60)
    done = wait_states(s, ids, {"completed"}, 240)
    priority = {v: m["priority"] for v, m in done.items()}
    assert priority == {"uav-ps": 90, "uav-dl": 20, "uav-rc": 10}
    for vid, m in done.items():
        names = [e["name"] for e in events_of(s, ids[vid])]
        tt = m["timetable"]
        print(
            f"{vid}: {m['plan']['metrics'].get('length_m', 0):.0f} m, departed "
            f"{tt['departure_unix_s'] - done['uav-ps']['timetable']['departure_unix_s']:+.0f} s after "
            f"uav-ps; events {names}"
        )
        # the paths would cross: their goals are on the far side of each other's corridors
        assert len([p for p in m["track"] if p[3] > 1.0]) >= 10
    sep = check_pairwise(done, priority, label="traffic")
    assert len(sep) == 3
    print(f"three missions flown in {time.monotonic() - t0:.0f} s")


def test_an_emergency_on_the_lowest_priority_makes_the_others_give_way(traffic):
    s = traffic
    t0 = time.monotonic()
    ids: dict[str, str] = {}
    for vid in FLEET:  # in priority order, each once the one above has its timetable (see below)
        ids[vid] = request(s, vid, other_end(s, vid))["id"]
        wait_states(s, {vid: ids[vid]}, {"planned", "uploading", "active"}, 60)
    # the top one flying and the others planned (waiting for their departure) or flying
    wait_until(
        lambda: s.http.get(f"/api/v1/missions/{ids['uav-ps']}").json()["state"] == "active",
        60,
        0.3,
        "uav-ps flying",
    )
    wait_states(s, {v: ids[v] for v in ("uav-dl", "uav-rc")}, {"planned", "uploading", "active"}, 60)
    before = {v: s.http.get(f"/api/v1/missions/{mid}").json() for v, mid in ids.items()}
    print("at the emergency: " + ", ".join(f"{v} {m['state']}" for v, m in before.items()))
    t_emergency = time.time()
    r = s.http.post(f"/api/v1/missions/{ids['uav-rc']}/emergency")
    assert r.status_code == 200, r.text
    assert r.json()["priority"] == 1000 and r.json()["emergency"] is True
    emergency = [e for e in events_of(s, ids["uav-rc"]) if e["name"] == "mission.emergency"]
    assert emergency and emergency[0]["severity"] == "critical"
    for vid in ("uav-ps", "uav-dl"):

        def notified(vid=vid):
            return [
                e
                for e in events_of(s, ids[vid])
                if e["name"] == "mission.notified"
                and e["data"].get("by_mission") == ids["uav-rc"]
                and e["t_unix_s"] >= t_emergency - 1
            ]

        notes = wait_until(notified, 10, 0.3, f"{vid} notified")
        assert notes[-1]["data"]["replan"] is True, notes
    # each re-plans: planned -> back to planning and planned again; flying -> an in-flight repair
    for vid, m in before.items():
        if vid == "uav-rc":
            continue
        if m["state"] == "planned":
            want = ["mission.planning", "mission.plan_submitted", "mission.planned"]
        else:
            want = ["mission.replanning"]

        def replanned(vid=vid, want=want):
            names = [e["name"] for e in events_of(s, ids[vid]) if e["t_unix_s"] >= t_emergency]
            it = iter(names)
            return names if all(w in it for w in want) else None

        names = wait_until(replanned, 60, 0.5, f"{vid} re-planned ({want})")
        print(f"{vid} ({m['state']} at the emergency) after it: {names}")
    done = wait_states(s, ids, {"completed"}, 300)
    priority = {v: (1000 if v == "uav-rc" else m["priority"]) for v, m in done.items()}
    assert done["uav-rc"]["priority"] == 1000
    sep = check_pairwise(done, priority, after_unix_s=t_emergency, label="after the emergency")
    assert {("uav-rc", "uav-ps"), ("uav-rc", "uav-dl")} <= set(sep)
    print(f"emergency scenario flown in {time.monotonic() - t0:.0f} s")


def test_a_higher_priority_requested_while_a_lower_one_flies_makes_it_replan_around_it(traffic):
    s = traffic
    ids = {"uav-dl": request(s, "uav-dl", other_end(s, "uav-dl"))["id"]}
    wait_until(
        lambda: any(p[3] > 5.0 for p in s.http.get(f"/api/v1/missions/{ids['uav-dl']}").json()["track"]),
        120,
        0.3,
        "uav-dl airborne",
    )
    print("uav-dl airborne; requesting uav-ps")
    ids["uav-ps"] = request(s, "uav-ps", other_end(s, "uav-ps"))["id"]
    try:
        wait_states(s, {"uav-ps": ids["uav-ps"]}, {"planned", "uploading", "active"}, 60)
        t_planned = next(e["t_unix_s"] for e in events_of(s, ids["uav-ps"]) if e["name"] == "mission.planned")

        def replanned():
            return [
                e
                for e in events_of(s, ids["uav-dl"])
                if e["name"] in ("mission.replanning", "mission.replan_failed") and e["t_unix_s"] >= t_planned
            ]

        before = [
            (round(e["t_unix_s"] - t_planned, 1), e["name"])
            for e in events_of(s, ids["uav-dl"])
            if e["name"] in ("mission.notified", "mission.replanning", "mission.updated")
        ]
        print(f"uav-dl's re-planning relative to uav-ps planned (s): {before}")
        wait_until(replanned, 15, 0.3, "uav-dl re-planning against uav-ps's timetable")
    finally:
        for mid in ids.values():
            s.http.post(f"/api/v1/missions/{mid}/abort")
