"""The Courier API in-process (real app and lifespan, temporary SQLite store, no bus): the kiosk, receiver and
tablet routes, the one error body (422 naming the field, 404, 409 naming the state, 503 no robot with the
reason), and the main story driven by a fake robot (telemetry and the navigator's paths are faked at the
manager's observation; goals and the dock command are recorded)."""

from __future__ import annotations

import time
from types import SimpleNamespace
from typing import Any

import pytest
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect

from app.api.auth import Role, issue_token
from app.coordinator.courier.machine import Observation
from tests.app.api.conftest import OPERATOR, bearer

KEYS = {"code", "field", "reason", "message"}
DOCK, READY, PRE = (-1.1, 7.3, 0.0), (0.5, 7.3, 0.0), (-0.3, 7.3, 0.0)


class FakeRobot:
    """What the manager observes of one robot, and what it sent it."""

    def __init__(self, robot_id: str, pose=DOCK, battery: float = 90.0) -> None:
        self.robot_id, self.pose, self.battery = robot_id, pose, battery
        self.path: dict[str, Any] | None = None
        self.control: dict[str, Any] | None = None
        self.mode = "idle"
        self.rtt_ms = 30.0
        self.goals: list[tuple[tuple[float, float, float], str]] = []
        self.stops = 0
        self.docks: list[dict] = []

    def reach(self) -> None:
        """The navigator reports the goal last sent as reached (and the robot stands there)."""
        pose, _ = self.goals[-1]
        self.pose = pose
        self.path = {"goal": {"x_m": pose[0], "y_m": pose[1], "theta_rad": pose[2]}, "status": "reached",
                     "t_unix_s": time.time() + 60.0}  # after any goal, also one sent at a "now" ahead


@pytest.fixture
def courier(client):
    m = client.app.state.courier
    robots: dict[str, FakeRobot] = {}

    class Nav:
        def goal(self, rid, pose, planner):
            robots[rid].goals.append((pose, planner))

        def stop(self, rid):
            robots[rid].stops += 1

        def latest(self, rid, topic):
            r = robots.get(rid)
            return None if r is None else (r.path if topic == "path" else r.control)

    def observe(rid):
        r = robots[rid]
        return Observation(True, r.battery, "connected", r.rtt_ms, pose=r.pose, nav_goal=(
            (r.path["goal"]["x_m"], r.path["goal"]["y_m"]) if r.path else None),
            nav_status=r.path["status"] if r.path else None,
            nav_t_unix_s=r.path["t_unix_s"] if r.path else None,
            control_state=(r.control or {}).get("state"), mode=r.mode)

    def command(kind, rid, name, params, timeout_s):
        robots[rid].docks.append(params)
        return SimpleNamespace(result=SimpleNamespace(value="accepted"))

    m.nav = Nav()
    m.observe = observe
    m.fleet.command = command

    def add(rid: str, **kw) -> FakeRobot:
        robots[rid] = FakeRobot(rid, **kw)
        m.fleet.state.on_telemetry("robot", rid, {"map_id": "g4s_office", "x_m": 0, "y_m": 0,
                                                  "battery_pct": 90})
        return robots[rid]

    return SimpleNamespace(manager=m, robots=robots, add=add, client=client)


def _wait_streams_closed(c) -> None:
    """Wait until the server's stream is over, so the test client does not cancel a stream still closing."""
    registry = c.app.state.metrics.registry
    deadline = time.monotonic() + 5
    while registry.get_sample_value("cloudnav_ws_clients") and time.monotonic() < deadline:
        time.sleep(0.01)


def _error(r, status: int, code: str | None = None, field: str | None = "-") -> dict:
    assert r.status_code == status, r.text
    err = r.json()["error"]
    assert set(err) == KEYS
    if code is not None:
        assert err["code"] == code
    if field != "-":
        assert err["field"] == field
    return err


def test_directory_is_readable_by_every_role(client):
    r = client.get("/api/v1/courier/directory", headers=bearer(client.viewer))
    assert r.status_code == 200
    body = r.json()
    assert body["map_id"] == "g4s_office" and len(body["people"]) >= 5 and body["docks"][0]["id"] == "dock-1"
    _error(client.get("/api/v1/courier/directory"), 401)


def test_kiosk_form_errors_name_the_field(courier):
    c = courier.client
    kiosk = issue_token(c.app.state.store, "reception kiosk", Role.SERVICE)[0]
    h = bearer(kiosk)
    _error(c.post("/api/v1/courier/visits", json={"visitor_name": "Ada", "receiver_id": "nobody"}, headers=h),
           422, "unknown_receiver", "receiver_id")
    _error(c.post("/api/v1/courier/visits", json={"visitor_name": "  ", "receiver_id": "bruno-ferri"},
                  headers=h), 422, "empty_name", "visitor_name")
    _error(c.post("/api/v1/courier/visits", json={"receiver_id": "bruno-ferri"}, headers=h), 422, "missing",
           "visitor_name")
    _error(c.post("/api/v1/courier/visits", json={"visitor_name": "Ada", "receiver_id": "bruno-ferri"},
                  headers=bearer(c.viewer)), 403)
    err = _error(c.post("/api/v1/courier/visits", json={"visitor_name": "Ada", "receiver_id": "bruno-ferri"},
                        headers=h), 503, "no_robot_available")
    assert "no Courier robot" in err["message"]
    r = c.post("/api/v1/courier/visits", json={"visitor_name": "Ada", "receiver_id": "bruno-ferri",
                                               "alone": True}, headers=h)
    assert r.status_code == 202 and r.json()["state"] == "awaiting_receiver"
    assert r.headers["Location"] == f"/api/v1/courier/visits/{r.json()['id']}"
    assert r.json()["receiver_name"] == "Bruno Ferri" and r.json()["deadline_unix_s"] > time.time()


def test_unknown_visit_and_robot_are_404(courier):
    c = courier.client
    _error(c.get("/api/v1/courier/visits/0123abcd", headers=bearer()), 404, "visit_not_found", "visit_id")
    _error(c.post("/api/v1/courier/visits/0123abcd/accept", headers=bearer()), 404, "visit_not_found")
    _error(c.get("/api/v1/courier/robots/ghost", headers=bearer()), 404, "courier_robot_not_found",
           "robot_id")
    _error(c.post("/api/v1/courier/robots/ghost/start", headers=bearer()), 404, "courier_robot_not_found")


def test_no_robot_available_says_why(courier):
    c = courier.client
    courier.add("robot-1", battery=12.0)
    robots = c.get("/api/v1/courier/robots", headers=bearer()).json()
    assert robots[0]["state"] == "docked" and robots[0]["unavailable_reason"] == "battery"  # first sight
    courier.manager.tick_robot("robot-1")
    (r1,) = c.get("/api/v1/courier/robots", headers=bearer()).json()
    assert (r1["state"], r1["available"], r1["unavailable_reason"]) == ("unavailable", False, "battery")
    err = _error(c.post("/api/v1/courier/visits", json={"visitor_name": "Ada", "receiver_id": "bruno-ferri"},
                        headers=bearer()), 503, "no_robot_available")
    assert "battery" in err["reason"]


def test_main_story_register_accept_ready_start_escort_arrive_return_dock(courier):
    c, m = courier.client, courier.manager
    robot = courier.add("robot-1")
    kiosk = issue_token(c.app.state.store, "reception kiosk", Role.SERVICE)[0]
    phone = issue_token(c.app.state.store, "courier-receiver:chiara-russo", Role.SERVICE)[0]
    other_phone = issue_token(c.app.state.store, "courier-receiver:bruno-ferri", Role.SERVICE)[0]
    tablet = issue_token(c.app.state.store, "courier-tablet:robot-1", Role.SERVICE)[0]
    r = c.post("/api/v1/courier/visits", json={"visitor_name": "Ada Visitor", "receiver_id": "chiara-russo"},
               headers=bearer(kiosk))
    assert r.status_code == 202, r.text
    vid = r.json()["id"]
    with c.websocket_connect(f"/api/v1/courier/channel?app=receiver&receiver_id=chiara-russo&token={phone}"
                             ) as ws:
        snap = ws.receive_json()
        assert snap["type"] == "snapshot" and [v["id"] for v in snap["visits"]] == [vid]
        _error(c.post(f"/api/v1/courier/visits/{vid}/accept", headers=bearer(other_phone)), 403,
               "wrong_device")
        r = c.post(f"/api/v1/courier/visits/{vid}/accept", headers=bearer(phone))
        assert r.status_code == 200 and r.json()["state"] == "waiting_for_robot"
        msg = ws.receive_json()
        assert msg["type"] == "event" and msg["event"]["name"] == "visit.waiting_for_robot"
        assert msg["visit"]["state"] == "waiting_for_robot"
        ws.close()
        _wait_streams_closed(c)
    _error(c.post(f"/api/v1/courier/visits/{vid}/decline", headers=bearer(phone)), 409,
           "courier_state_conflict")

    m.dispatch()
    assert robot.goals == [(READY, "courier")]
    assert c.get(f"/api/v1/courier/visits/{vid}", headers=bearer()).json()["robot_id"] == "robot-1"
    err = _error(c.post("/api/v1/courier/robots/robot-1/start", headers=bearer(tablet)), 409,
                 "courier_state_conflict")
    assert "going_to_ready" in err["message"]

    robot.reach()
    m.tick_robot("robot-1")
    rob = c.get("/api/v1/courier/robots/robot-1", headers=bearer()).json()
    assert rob["state"] == "ready" and "start" in rob["commands"]
    r = c.post("/api/v1/courier/robots/robot-1/start", headers=bearer(tablet))
    assert r.status_code == 200 and r.json()["state"] == "escorting", r.text
    assert robot.goals[-1] == ((7.4, 7.3, 0.0), "courier")
    assert c.get(f"/api/v1/courier/visits/{vid}", headers=bearer()).json()["state"] == "escorting"

    robot.reach()
    m.tick_robot("robot-1")
    assert c.get(f"/api/v1/courier/visits/{vid}", headers=bearer()).json()["state"] == "arrived"
    m.tick_robot("robot-1", now=time.time() + m.config.timeouts.arrived_dwell_s + 1)
    assert c.get("/api/v1/courier/robots/robot-1", headers=bearer()).json()["state"] == "returning"
    assert robot.goals[-1] == (PRE, "courier")
    robot.reach()
    m.tick_robot("robot-1")
    assert c.get("/api/v1/courier/robots/robot-1", headers=bearer()).json()["state"] == "docking"
    assert robot.docks == [{"x_m": DOCK[0], "y_m": DOCK[1], "theta_rad": DOCK[2]}]
    robot.pose, robot.mode = DOCK, "idle"
    m.tick_robot("robot-1")
    assert c.get("/api/v1/courier/robots/robot-1", headers=bearer()).json()["state"] == "docked"

    events = c.get("/api/v1/courier/events", headers=bearer()).json()
    seqs = [e["seq"] for e in events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    names = [e["name"] for e in events]
    for n in ("visit.awaiting_receiver", "visit.waiting_for_robot", "robot.going_to_ready", "robot.ready",
              "robot.escorting", "visit.escorting", "robot.arrived", "visit.arrived", "robot.returning",
              "robot.docking", "robot.docked"):
        assert n in names, n
    assert any(e["name"] == "courier.notify" and e["audience"] == "receiver" and "arrived" in e["message"]
               for e in events)


def test_tablet_tokens_are_bound_to_their_robot_and_reset_is_for_operators(courier):
    c = courier.client
    courier.add("robot-1")
    courier.add("robot-2", pose=(3.45, 3.95, 1.570796))
    c.get("/api/v1/courier/robots", headers=bearer())
    tablet2 = issue_token(c.app.state.store, "courier-tablet:robot-2", Role.SERVICE)[0]
    _error(c.post("/api/v1/courier/robots/robot-1/home", headers=bearer(tablet2)), 403, "wrong_device")
    err = _error(c.post("/api/v1/courier/robots/robot-2/pause", headers=bearer(tablet2)), 409)
    assert "docked" in err["message"]
    _error(c.post("/api/v1/courier/robots/robot-2/reset", headers=bearer(tablet2)), 403)
    r = c.get("/api/v1/courier/robots", headers=bearer()).json()
    assert {x["robot_id"]: x["dock_id"] for x in r} == {"robot-1": "dock-1", "robot-2": "dock-2"}


def test_the_service_resumes_after_an_api_restart(tmp_path):
    from app.api.main import create_app
    from tests.app.api.conftest import offline_settings

    settings = offline_settings(tmp_path)
    with TestClient(create_app(settings)) as c:
        r = c.post("/api/v1/courier/visits", json={"visitor_name": "Ada", "receiver_id": "bruno-ferri",
                                                   "alone": True}, headers=bearer(OPERATOR))
        vid, since = r.json()["id"], r.json()["since_unix_s"]
    with TestClient(create_app(settings)) as c:
        v = c.get(f"/api/v1/courier/visits/{vid}", headers=bearer(OPERATOR)).json()
        assert v["state"] == "awaiting_receiver" and v["since_unix_s"] == since
        assert c.post(f"/api/v1/courier/visits/{vid}/accept", headers=bearer(OPERATOR)).json()["state"] == \
            "accepted"


def test_the_tablet_channel_follows_its_robot_lights(courier):
    c = courier.client
    robot = courier.add("robot-1")
    c.get("/api/v1/courier/robots", headers=bearer())
    tablet = issue_token(c.app.state.store, "courier-tablet:robot-1", Role.SERVICE)[0]
    with c.websocket_connect(f"/api/v1/courier/channel?app=tablet&robot_id=robot-1&token={tablet}") as ws:
        snap = ws.receive_json()
        assert snap["type"] == "snapshot" and [r["robot_id"] for r in snap["robots"]] == ["robot-1"]
        assert snap["robots"][0]["lights"] == []
        robot.control = {"state": "idle", "lights": ["hazard"]}
        msg = ws.receive_json()
        assert msg["type"] == "robot" and msg["robot"]["lights"] == ["hazard"]
        ws.close()
        _wait_streams_closed(c)
    url = f"/api/v1/courier/channel?app=tablet&robot_id=ghost&token={tablet}"
    with c.websocket_connect(url) as ws, pytest.raises(WebSocketDisconnect) as closed:
        ws.receive_json()
    assert closed.value.code == 4404
    url = f"/api/v1/courier/channel?app=lobby&token={tablet}"
    with c.websocket_connect(url) as ws, pytest.raises(WebSocketDisconnect) as closed:
        ws.receive_json()
    assert closed.value.code == 1008


# ------------------------------------------------------------------------------- who gets which event
def _channels(m) -> dict:
    """One channel of each app (and of two receivers), snapshot taken: their deltas are what they get."""
    from app.api.routes.courier import CourierChannel

    chans = {"mine": CourierChannel(m, "receiver", "chiara-russo", None),
             "other": CourierChannel(m, "receiver", "bruno-ferri", None),
             "kiosk": CourierChannel(m, "kiosk", None, None),
             "tablet": CourierChannel(m, "tablet", None, "robot-1")}
    for ch in chans.values():
        ch._snapshot()
    return chans


def _got(ch) -> list[dict]:
    return [msg for msg in ch._deltas() if msg["type"] == "event"]


def test_a_receiver_gets_the_robot_events_and_the_help_of_its_own_visits_only(courier):
    c, m = courier.client, courier.manager
    robot = courier.add("robot-1")
    c.get("/api/v1/courier/robots", headers=bearer())
    chans = _channels(m)
    body = {"visitor_name": "Ada Visitor", "receiver_id": "chiara-russo"}
    vid = c.post("/api/v1/courier/visits", json=body, headers=bearer()).json()["id"]
    c.post(f"/api/v1/courier/visits/{vid}/accept", headers=bearer())
    m.dispatch()
    mine = _got(chans["mine"])  # read now: a message carries the robot as it is when it is sent
    going = [msg for msg in mine if msg["event"]["name"] == "robot.going_to_ready"]
    assert going and going[0]["event"]["data"]["destination"] == "reception"
    assert going[0]["robot"]["state"] == "going_to_ready"
    assert going[0]["robot"]["goal"] == {"x_m": READY[0], "y_m": READY[1], "theta_rad": READY[2]}
    robot.reach()
    m.tick_robot("robot-1")
    assert c.post("/api/v1/courier/robots/robot-1/start", headers=bearer()).json()["state"] == "escorting"
    office = robot.goals[-1][0]
    robot.path = {"goal": {"x_m": office[0], "y_m": office[1], "theta_rad": 0.0}, "status": "no_path",
                  "t_unix_s": time.time() + 60.0}
    m.tick_robot("robot-1")
    m.tick_robot("robot-1", now=time.time() + m.config.timeouts.no_path_grace_s + 1)

    mine += _got(chans["mine"])
    names = [msg["event"]["name"] for msg in mine]
    robot_events = [n for n in names if n.startswith("robot.")]
    assert robot_events == ["robot.going_to_ready", "robot.ready", "robot.escorting", "robot.recovery",
                            "robot.paused"], names
    by_name = {msg["event"]["name"]: msg for msg in mine}
    assert by_name["robot.escorting"]["event"]["data"] == {"state": "escorting", "from": "ready",
                                                          "destination": "office"}
    assert by_name["robot.paused"]["robot"]["state"] == "paused"
    help_ = by_name["visit.help"]
    assert help_["event"]["receiver_id"] == "chiara-russo" and help_["event"]["audience"] == "receiver"
    assert help_["event"]["data"] == {"reason": "no_path", "robot_state": "paused"}
    assert help_["visit"]["id"] == vid and help_["visit"]["visitor_name"] == "Ada Visitor"
    assert "courier.alert" not in names  # the help request has its own event

    assert _got(chans["other"]) == []  # another receiver gets none of it
    for app in ("kiosk", "tablet"):
        got = [msg["event"]["name"] for msg in _got(chans[app])]
        assert "robot.paused" in got and "visit.help" not in got, (app, got)
    events = c.get("/api/v1/courier/events", headers=bearer()).json()
    assert [e["name"] for e in events].count("visit.help") == 1


def test_an_operator_hold_and_release_reach_the_kiosk_and_tablet_as_robot_availability(courier):
    c, m = courier.client, courier.manager
    courier.add("robot-1")
    c.get("/api/v1/courier/robots", headers=bearer())
    chans = _channels(m)
    m.fleet.holds.set("robot", "robot-1", "tok", "an operator", "stop")
    try:
        m.tick_robot("robot-1")
        for app in ("kiosk", "tablet"):
            (msg,) = _got(chans[app])
            assert msg["event"]["name"] == "robot.availability"
            assert msg["event"]["data"] == {"available": False, "reason": "operator_hold", "state": "docked",
                                            "was_available": True, "was_reason": None}
            assert (msg["robot"]["available"], msg["robot"]["unavailable_reason"]) == (False, "operator_hold")
    finally:
        m.fleet.holds.release("robot", "robot-1")
    m.tick_robot("robot-1")
    (msg,) = _got(chans["kiosk"])
    assert msg["event"]["data"]["available"] is True and msg["robot"]["available"] is True
    assert _got(chans["mine"]) == [] and _got(chans["other"]) == []  # no visit: no receiver's business
