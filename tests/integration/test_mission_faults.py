"""Missions under faults, each on a system of its own (API with the Coordination Manager, a Celery worker,
Redis, the Zenoh router, one UAS agent on a MAVLink simulator at 1x): the cloud killed mid-flight, a worker
killed while it plans, an autopilot refusing the upload (storage full), a vehicle dropping off, a cross wind
stronger than the drone."""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry
from tests.integration.conftest import System, wait_until

pytestmark = [pytest.mark.integration]

MAP = "faults-test-map"
ALTITUDE_M = 20.0
#: 800 m x 1000 m around its centre, 10 m cells (row 0 north)
GEO = MapGeometry(rows=80, cols=100, cell_size_m=10.0, anchor_lat_deg=60.1700, anchor_lon_deg=24.9420)
HOME = (60, 50)


def cell(rc: tuple[float, float], geo: MapGeometry = GEO) -> tuple[float, float]:
    lat, lon = geo.cell_to_wgs84(*rc)
    return float(lat), float(lon)


def haversine_m(a: tuple[float, float], b: tuple[float, float]) -> float:
    la1, lo1, la2, lo2 = map(math.radians, (a[0], a[1], b[0], b[1]))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * 6_371_008.8 * math.asin(math.sqrt(min(1.0, h)))


def start_uav(
    s: System,
    vid: str,
    system_id: int,
    *,
    home: tuple[float, float],
    sim_args: tuple[str, ...] = (),
    agent_args: tuple[str, ...] = (),
) -> int:
    """:meth:`System.start_uav` at 1x at ``home``; the simulator's UDP port."""
    return s.start_uav(vid, system_id, *agent_args, speedup=1.0, home=home, sim_args=sim_args)


@contextmanager
def mission_system(
    root: Path,
    redis_url: str,
    env: dict[str, str],
    *,
    sim_args: tuple[str, ...] = (),
    agent_args: tuple[str, ...] = (),
    geo: MapGeometry = GEO,
    risk: np.ndarray | None = None,
    worker: bool = True,
) -> Iterator[System]:
    """API + worker + one drone ``uav-f`` at HOME, a stored risk map ``MAP``; stopped on exit."""
    s = System(root, redis_url)
    s.env.update({"CLOUDNAV_MISSION_PLANNER": "riskastar", "CLOUDNAV_MISSION_MONITOR_HZ": "2", **env})
    try:
        s.identity("uav", "uav-f")
        RiskMapRepository(root / "data" / "riskmaps").save(
            StoredRiskMap(
                MAP, geo, np.full(geo.shape, 1e-7) if risk is None else risk, {}, {"elos_per_h": 1e-6}
            )
        )
        s.start_api()
        if worker:
            s.start_worker()
        start_uav(s, "uav-f", 21, home=cell(HOME, geo), sim_args=sim_args, agent_args=agent_args)
        s.wait_connected("uav", "uav-f")
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail(40)}")
        raise
    finally:
        s.shutdown()


def request(s: System, goal: tuple[float, float], **extra) -> dict:
    r = s.http.post(
        "/api/v1/missions",
        json={
            "vehicle_id": "uav-f",
            "goal": {"lat_deg": goal[0], "lon_deg": goal[1]},
            "altitude_m": ALTITUDE_M,
            "mission_type": "inspection",
            "map_version": MAP,
            **extra,
        },
    )
    assert r.status_code == 202, r.text
    return r.json()


def mission(s: System, mid: str) -> dict:
    return s.http.get(f"/api/v1/missions/{mid}").json()


def events_of(s: System, mid: str) -> list[dict]:
    return s.http.get(f"/api/v1/missions/{mid}/events").json()


def wait_state(s: System, mid: str, states: set[str], timeout_s: float) -> dict:
    def reached():
        m = mission(s, mid)
        if m["state"] in ("failed", "aborted") and m["state"] not in states:
            raise AssertionError(f"mission {m['state']}: {m['reason']}")
        return m if m["state"] in states else None

    return wait_until(reached, timeout_s, 0.3, f"mission {mid[:8]} in {states}")


def wait_cruising(s: System, mid: str, timeout_s: float = 60.0) -> dict:
    """The mission active with its drone at cruise altitude, some way along."""

    def ok():
        m = mission(s, mid)
        if m["state"] in ("failed", "aborted"):
            raise AssertionError(f"mission {m['state']}: {m['reason']}")
        air = [p for p in m["track"] if p[3] > ALTITUDE_M - 2.0]
        return m if m["state"] == "active" and len(air) >= 6 else None

    return wait_until(ok, timeout_s, 0.3, "the drone cruising")


# --------------------------------------------------------------------------------------------- the cloud
def test_the_cloud_killed_mid_flight_the_drone_lands_on_its_own_and_the_mission_is_resumed(
    tmp_path, redis_url
):
    t_start = time.monotonic()
    goal = cell((25, 50))  # 350 m north
    with mission_system(
        tmp_path, redis_url, {}, agent_args=("--contingency", "land", "--contingency-timeout", "1.0")
    ) as s:
        mid = request(s, goal)["id"]
        m = wait_cruising(s, mid)
        n_before = len(m["track"])
        t_kill = time.time()
        s.procs["api"].stop(signal.SIGKILL)
        time.sleep(5.0)  # > the agent's loss timeout (1.5 s) + contingency timeout (1 s)
        s.start_api()
        t_back = time.time()
        s.wait_connected("uav", "uav-f", timeout_s=20)
        tel = s.agent("uav", "uav-f")["telemetry"]
        print(
            f"after the restart: contingency {tel['contingency']!r}, mode {tel['mode']}, "
            f"alt {tel['alt_rel_m']:.1f} m, landed {tel['landed']}"
        )
        assert tel["contingency"] == "land"
        assert tel["mode"] == "LAND" or tel["landed"]
        agent_events = [
            e
            for e in s.http.get("/api/v1/events", params={"limit": 500}).json()
            if e["source_id"] == "uav-f" and e["name"] == "contingency.started"
        ]
        assert agent_events and agent_events[0]["data"]["action"] == "land"
        assert agent_events[0]["t_unix_s"] > t_kill
        # monitoring resumes (the killed API's lease expires): the track grows again after the restart
        wait_until(
            lambda: any(p[0] > t_back for p in mission(s, mid)["track"]), 20, 0.3, "track growing again"
        )
        end = wait_state(s, mid, {"completed", "failed"}, 60)
        last = end["track"][-1]
        off = haversine_m((last[1], last[2]), goal)
        names = [e["name"] for e in events_of(s, mid)]
        print(
            f"mission {end['state']}: {end['reason']!r}; landed {off:.0f} m from the goal; "
            f"{n_before} track samples before the kill, {len(end['track'])} at the end; events {names}; "
            f"{time.monotonic() - t_start:.0f} s"
        )
        assert len(end["track"]) > n_before
        # the current rule: a landing more than 30 m from the goal fails the mission, saying where
        assert end["state"] == "failed" and off > 30.0
        assert f"landed {off:.0f} m from the goal" in end["reason"] or "m from the goal" in end["reason"]


# --------------------------------------------------------------------------------------------- the worker
def test_a_worker_killed_while_it_plans_the_plan_is_redelivered_and_the_mission_flies(tmp_path, redis_url):
    t_start = time.monotonic()
    big = MapGeometry(rows=300, cols=300, cell_size_m=5.0, anchor_lat_deg=60.1700, anchor_lon_deg=24.9420)
    rng = np.random.default_rng(3)
    env = {
        "CLOUDNAV_MISSION_PLANNER": "riskrrtx",
        "CLOUDNAV_MISSION_PLAN_DEADLINE_S": "120",
        # an unacknowledged message of a killed worker is handed out again after this long
        "CLOUDNAV_VISIBILITY_TIMEOUT_S": "10",
    }
    with mission_system(tmp_path, redis_url, env, geo=big, risk=rng.uniform(1e-8, 3e-7, big.shape)) as s:
        goal = cell((110, 150), big)  # 200 m north
        mid = request(s, goal, planner="riskrrtx")["id"]
        plan_id = wait_until(lambda: mission(s, mid)["plan_id"], 30, 0.05, "the plan submitted")

        def plan():
            return s.http.get(f"/api/v1/plans/{plan_id}").json()

        wait_until(lambda: plan()["status"] == "running", 30, 0.02, "the plan job running")
        t_kill = time.time()
        s.procs["worker"].stop(signal.SIGKILL)
        status_after_kill = plan()["status"]
        assert status_after_kill == "running", status_after_kill  # killed mid-plan
        assert mission(s, mid)["state"] == "planning"
        s.start_worker()
        m = wait_state(s, mid, {"planned", "uploading", "active", "completed"}, 90)
        t_planned = time.time()
        print(
            f"plan job after the kill: {plan()['status']}; mission planned {t_planned - t_kill:.1f} s after "
            f"the kill ({m['items']} items)"
        )
        assert m["plan_id"] == plan_id  # the same job, redelivered, not a new one
        assert plan()["status"] == "succeeded"
        flying = wait_cruising(s, mid)  # and it flies (its completion is test_missions' business)
        names = [e["name"] for e in events_of(s, mid)]
        assert names.count("mission.plan_submitted") == 1 and "mission.took_off" in names, names
        print(f"flying: {len(flying['track'])} track samples; {time.monotonic() - t_start:.0f} s")
        s.http.post(f"/api/v1/missions/{mid}/abort")


# --------------------------------------------------------------------------------------------- the upload
def test_an_upload_the_autopilot_refuses_fails_the_mission_with_the_mavlink_result(tmp_path, redis_url):
    with mission_system(tmp_path, redis_url, {}, sim_args=("--max-mission-items", "3")) as s:
        mid = request(s, cell((30, 50)))["id"]
        end = wait_state(s, mid, {"failed"}, 60)
        print(f"mission failed: {end['reason']!r} ({end['items']} items, the autopilot holds 3)")
        assert "MAV_MISSION_NO_SPACE" in end["reason"]
        assert end["items"] > 3
        failed = [e for e in events_of(s, mid) if e["name"] == "mission.failed"]
        assert (
            failed and failed[0]["severity"] == "critical" and "MAV_MISSION_NO_SPACE" in failed[0]["message"]
        )
        tel = s.agent("uav", "uav-f")["telemetry"]
        assert not tel["armed"] and tel["landed"]  # never took off


# --------------------------------------------------------------------------------------------- the vehicle
def test_a_vehicle_that_drops_off_is_marked_lost_and_its_mission_stays_active(tmp_path, redis_url):
    with mission_system(tmp_path, redis_url, {}) as s:
        mid = request(s, cell((25, 50)))["id"]
        wait_cruising(s, mid)
        t_kill = time.time()
        s.procs["agent-uav-f"].stop(signal.SIGKILL)
        lost = wait_until(
            lambda: [e for e in events_of(s, mid) if e["name"] == "mission.vehicle_lost"],
            10,
            0.2,
            "mission.vehicle_lost",
        )
        dt = lost[0]["t_unix_s"] - t_kill
        print(f"mission.vehicle_lost {dt:.1f} s after the kill: {lost[0]['message']!r}")
        assert dt < 5.0 and lost[0]["severity"] == "critical"
        fleet = [
            e
            for e in s.http.get("/api/v1/events", params={"limit": 500}).json()
            if e["name"] == "mission.vehicle_lost" and e["data"].get("mission_id") == mid
        ]
        assert fleet and fleet[0]["source_id"] == "uav-f" and fleet[0]["severity"] == "critical"
        time.sleep(3.0)
        m = mission(s, mid)
        assert m["state"] == "active" and m["reason"] is None  # failed as "link lost" only after 120 s
        assert len([e for e in events_of(s, mid) if e["name"] == "mission.vehicle_lost"]) == 1


# --------------------------------------------------------------------------------------------- the wind
def test_a_cross_wind_stronger_than_the_drone_pushes_it_off_its_path(tmp_path, redis_url):
    # the path goes north; a 15 m/s wind from the west (270°), above the drone's 12 m/s, blows it east
    with mission_system(
        tmp_path, redis_url, {"CLOUDNAV_MISSION_CROSS_TRACK_M": "25"}, sim_args=("--wind", "15,270")
    ) as s:
        mid = request(s, cell((25, 50)))["id"]
        off = wait_until(
            lambda: [e for e in events_of(s, mid) if e["name"] == "mission.off_schedule"],
            60,
            0.3,
            "mission.off_schedule",
        )
        e = off[0]
        print(
            f"off schedule: {e['message']!r} (cross-track {e['data']['cross_track_m']:.0f} m, "
            f"along-track {e['data']['along_track_m']:.0f} m)"
        )
        assert e["severity"] == "warning"
        assert e["data"]["cross_track_m"] > 25.0
        assert f"{e['data']['cross_track_m']:.0f} m off the planned path (tolerance 25 m)" in e["message"]
        m = mission(s, mid)
        assert m["off_schedule"] and m["deviation"]["cross_track_m"] > 25.0
        # east of the path: the wind's side
        last = m["track"][-1]
        assert last[2] > cell(HOME)[1]
        s.http.post(f"/api/v1/missions/{mid}/abort")
