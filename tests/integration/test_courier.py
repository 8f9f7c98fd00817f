"""The Courier story end to end (thesis §9.2, Fig. 9.3) on the real system: the API (its Zenoh router,
Redis, the Courier Service Manager), the navigator process and a real simulated robot agent docked on the
G4S office map. The kiosk registers a visit, the receiver accepts, the robot leaves the dock for the ready
pose, the tablet's Start sends it to the office (Courier planner), it arrives, returns to the pre-dock pose,
the on-board docking backs it in, and it is docked again; the receiver's channel saw the story in order."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from tests.integration.conftest import System, wait_until

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

RID = "robot-courier"
DOCK = (-1.1, 7.3, 0.0)  # dock-1 of data/courier/directory.json
RECEIVER = "bruno-ferri"  # office at (4.3, 4.6), ~6 m from the reception


@contextmanager
def _courier_system(root, redis_url, datasets, *, through_emulator: bool = False) -> Iterator[System]:
    s = System(root, redis_url)
    s.env["CLOUDNAV_COURIER_ARRIVED_DWELL_S"] = "1"
    try:
        s.identity("robot", RID)
        s.start_api()
        s.start("navigator", "navigator", "--seed", "3")
        office = datasets / "maps" / "g4s_office" / "g4s_y2.yaml"
        s.start_robot(RID, f"--map={office}", "--map-id=g4s_office", "--people=none",
                      f"--pose={DOCK[0]},{DOCK[1]},{DOCK[2]}", f"--dock={DOCK[0]},{DOCK[1]},{DOCK[2]}",
                      through_emulator=through_emulator)
        s.wait_connected("robot", RID, timeout_s=60.0)  # a loaded machine starts the agent slowly
        yield s
    except BaseException:
        for p in s.procs.values():
            print(f"----- {p.name} -----\n{p.tail(60)}")
        raise
    finally:
        s.shutdown()


@pytest.fixture
def courier_system(tmp_path, redis_url, datasets):
    with _courier_system(tmp_path, redis_url, datasets) as s:
        yield s


@pytest.fixture
def courier_system_behind_emulator(tmp_path, redis_url, datasets):
    with _courier_system(tmp_path, redis_url, datasets, through_emulator=True) as s:
        yield s


def _explain(s: System) -> None:
    """Print the service's events, the robot and the processes' last lines (a failure's context)."""
    try:
        for e in s.http.get("/api/v1/courier/events").json():
            print(f"{e['seq']:4d} {e['name']:28s} {e['message']}")
        print(json.dumps(_robot(s), indent=1))
    except Exception as exc:
        print(f"(no events: {exc})")
    for p in s.procs.values():
        print(f"----- {p.name} -----\n{p.tail(40)}")


def _robot(s: System) -> dict:
    r = s.http.get(f"/api/v1/courier/robots/{RID}")
    return r.json() if r.status_code == 200 else {}


def _visit(s: System, vid: str) -> dict:
    return s.http.get(f"/api/v1/courier/visits/{vid}").json()


def test_register_accept_ready_start_escort_arrive_return_dock(courier_system):
    try:
        _story(courier_system)
    except BaseException:
        _explain(courier_system)
        raise


def _story(s: System) -> None:
    kiosk = {"Authorization": "Bearer " + s.http.post("/api/v1/tokens", json={
        "name": "reception kiosk", "role": "service"}).json()["token"]}
    phone_token = s.http.post("/api/v1/tokens", json={"name": f"courier-receiver:{RECEIVER}",
                                                      "role": "service"}).json()["token"]
    tablet = {"Authorization": "Bearer " + s.http.post("/api/v1/tokens", json={
        "name": f"courier-tablet:{RID}", "role": "service"}).json()["token"]}
    wait_until(lambda: _robot(s).get("state") == "docked" and _robot(s)["available"], 30, 0.25,
               "the robot docked and available")

    r = s.http.post("/api/v1/courier/visits", json={"visitor_name": "Ada Visitor", "receiver_id": RECEIVER},
                    headers=kiosk)
    assert r.status_code == 202, r.text
    vid = r.json()["id"]
    assert r.json()["state"] == "awaiting_receiver"

    import websockets.sync.client as wsc  # the receiver's phone app on the channel

    url = s.base_url.replace("http", "ws") + (f"/api/v1/courier/channel?app=receiver&receiver_id={RECEIVER}"
                                              f"&token={phone_token}")
    with wsc.connect(url, open_timeout=10) as ws:
        snap = json.loads(ws.recv(timeout=10))
        assert snap["type"] == "snapshot" and [v["id"] for v in snap["visits"]] == [vid]
        r = s.http.post(f"/api/v1/courier/visits/{vid}/accept",
                        headers={"Authorization": f"Bearer {phone_token}"})
        assert r.status_code == 200 and r.json()["state"] == "waiting_for_robot", r.text

        t0 = time.monotonic()
        wait_until(lambda: _robot(s).get("state") == "ready", 60, 0.25, "the robot at the ready pose")
        assert _visit(s, vid)["robot_id"] == RID
        r = s.http.post(f"/api/v1/courier/robots/{RID}/start", headers=tablet)
        assert r.status_code == 200 and r.json()["state"] == "escorting", r.text
        wait_until(lambda: _visit(s, vid)["state"] == "arrived", 90, 0.25, "the visitor at the office")
        wait_until(lambda: _robot(s).get("state") in ("returning", "docking", "docked"), 20, 0.25,
                   "the robot on its way back")
        wait_until(lambda: _robot(s).get("state") == "docked", 100, 0.25, "the robot docked again")
        elapsed = time.monotonic() - t0
        names = []
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and "visit.arrived" not in names:
            msg = json.loads(ws.recv(timeout=5))
            if msg.get("type") == "event":
                names.append(msg["event"]["name"])
    assert names[:1] == ["visit.waiting_for_robot"]
    assert "visit.escorting" in names and "visit.arrived" in names
    assert names.index("visit.escorting") < names.index("visit.arrived")

    events = s.http.get("/api/v1/courier/events").json()
    robot_states = [e["name"] for e in events if e["name"].startswith("robot.") and e["robot_id"] == RID]
    # the on-board recovery behaviours may step in on the way (a loaded machine, a tight door): recovery and
    # back to the state it interrupted is an excursion, not another story
    story: list[str] = []
    for name in robot_states:
        if name != "robot.recovery" and (not story or story[-1] != name):
            story.append(name)
    assert story == ["robot.docked", "robot.going_to_ready", "robot.ready", "robot.escorting",
                     "robot.arrived", "robot.returning", "robot.docking", "robot.docked"], robot_states
    assert "robot.blocked" not in robot_states and "robot.unavailable" not in robot_states
    rob = _robot(s)
    assert rob["available"] and rob["visit_id"] is None
    print(f"courier story: {elapsed:.0f} s from accept to docked")


def test_a_slow_link_stops_the_escort_and_it_resumes_when_the_link_recovers(courier_system_behind_emulator):
    """§9.2.3 scenario 5: 500 ms of delay between the robot and the cloud; the service is unavailable and the
    robot stops until the delay is gone, then the escort goes on to the office."""
    try:
        _slow_link(courier_system_behind_emulator)
    except BaseException:
        _explain(courier_system_behind_emulator)
        raise


def _slow_link(s: System) -> None:
    em = s.emulators[RID]
    wait_until(lambda: _robot(s).get("state") == "docked" and _robot(s)["available"], 30, 0.25,
               "the robot docked and available")
    r = s.http.post("/api/v1/courier/visits", json={"visitor_name": "Bo", "receiver_id": RECEIVER})
    vid = r.json()["id"]
    assert s.http.post(f"/api/v1/courier/visits/{vid}/accept").status_code == 200
    wait_until(lambda: _robot(s).get("state") == "ready", 60, 0.25, "the robot at the ready pose")
    assert s.http.post(f"/api/v1/courier/robots/{RID}/start").json()["state"] == "escorting"
    time.sleep(3.0)  # on its way
    em.set(delay_s=0.25)  # each way: a 500 ms round trip, above the 400 ms limit
    try:
        rob = wait_until(lambda: (r := _robot(s)).get("state") == "unavailable" and r, 10, 0.2,
                         "the service unavailable")
        assert rob["reason"] == "link" and rob["resume"] == "escorting"
        assert rob["unavailable_reason"] == "link"
        wait_until(lambda: (t := s.agent("robot", RID)["telemetry"])["cmd_v_mps"] == 0.0
                   and t["cmd_w_radps"] == 0.0, 5, 0.1, "the robot commanded to stop")
        assert _visit(s, vid)["state"] == "escorting"  # the visitor waits with the robot
    finally:
        em.set(delay_s=0.0)
    wait_until(lambda: _robot(s).get("state") == "escorting", 15, 0.2, "the escort resumed")
    wait_until(lambda: _visit(s, vid)["state"] == "arrived", 90, 0.25, "the visitor at the office")
