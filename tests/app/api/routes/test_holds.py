"""Operator holds: an operator's stop, goal or command holds the robot or drone; automatic clients
(``service`` tokens) are refused with 409 ``operator_hold`` until an operator releases it; holds survive an
API restart and their setting and release are audited. On the API in-process (no bus: what would be
published is captured)."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest
from fastapi.testclient import TestClient

from app.api.auth import Role, issue_token
from app.api.main import create_app
from app.api.routes import fleet as fleet_routes
from app.api.routes import robot_nav
from app.api.schemas import CommandPublic
from protocol import CommandResult
from tests.app.api.conftest import bearer, offline_settings

ROBOT_TELEMETRY = {"robot_id": "rb-1", "x_m": 1.0, "y_m": 2.0, "theta_rad": 0.0}
GOAL = {"x_m": 3.0, "y_m": 4.0}


@pytest.fixture
def published(monkeypatch):
    sent: list = []
    monkeypatch.setattr(robot_nav, "_publish", lambda fleet, goal: sent.append(goal))
    return sent


def _start(settings):
    client = TestClient(create_app(settings))
    client.__enter__()
    store = client.app.state.store
    client.auto = issue_token(store, "demo errands", Role.SERVICE)[0]
    client.viewer = issue_token(store, "wall", Role.VIEWER)[0]
    client.fleet = client.app.state.fleet
    client.fleet.state.on_telemetry("robot", "rb-1", dict(ROBOT_TELEMETRY))
    client.fleet.state.on_telemetry("uav", "uav-1", {"vehicle_id": "uav-1"})
    return client


@pytest.fixture
def client(tmp_path):
    c = _start(offline_settings(tmp_path))
    yield c
    c.__exit__(None, None, None)


def test_stop_holds_the_robot_automatic_goals_are_refused_until_an_operator_releases_it(client, published):
    auto = bearer(client.auto)
    assert client.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=auto).status_code == 202  # no hold yet
    assert client.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"] is None
    assert client.post("/api/v1/robots/rb-1/stop", headers=bearer()).status_code == 202
    hold = client.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"]
    assert hold["holder"] == "bootstrap operator" and hold["command"] == "stop"
    assert abs(hold["since_unix_s"] - time.time()) < 5
    n = len(published)
    r = client.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=auto)
    assert r.status_code == 409, r.text
    err = r.json()["error"]
    assert err["code"] == "operator_hold" and "bootstrap operator" in err["message"]
    assert "since" in err["reason"]
    assert len(published) == n  # nothing reached the navigator
    # the operator's own goal wins, and keeps the hold
    assert client.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=bearer()).status_code == 202
    renewed = client.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"]
    assert renewed["since_unix_s"] == hold["since_unix_s"] and renewed["command"] == "goal"
    assert client.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=auto).status_code == 409
    # only an operator releases
    assert client.post("/api/v1/robots/rb-1/release", headers=bearer(client.viewer)).status_code == 403
    assert client.post("/api/v1/robots/rb-1/release", headers=auto).status_code == 403
    assert client.post("/api/v1/robots/nobody/release", headers=bearer()).status_code == 404
    r = client.post("/api/v1/robots/rb-1/release", headers=bearer())
    assert r.status_code == 200 and r.json()["released"]["holder"] == "bootstrap operator"
    assert client.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"] is None
    assert client.post("/api/v1/robots/rb-1/release", headers=bearer()).json()["released"] is None
    assert client.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=auto).status_code == 202
    # automatic clients may not stop, command or release: those are a person's
    assert client.post("/api/v1/robots/rb-1/stop", headers=auto).status_code == 403
    viewer = bearer(client.viewer)
    assert client.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=viewer).status_code == 403
    audit = [(e["command"], e["role"], e["status_code"])
             for e in client.get("/api/v1/audit", headers=bearer()).json()][::-1]
    assert ("hold.set", "operator", 200) in audit and ("goal", "service", 409) in audit
    assert audit.count(("hold.set", "operator", 200)) == 1  # renewing the hold is not a new one
    assert audit.index(("hold.set", "operator", 200)) < audit.index(("hold.release", "operator", 200))
    names = [e["name"] for e in client.get("/api/v1/events", headers=bearer()).json()]
    assert "operator.hold" in names and "operator.release" in names


def test_the_hold_survives_an_api_restart(tmp_path, published):
    settings = offline_settings(tmp_path)
    c = _start(settings)
    auto = c.auto
    assert c.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=bearer()).status_code == 202
    since = c.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"]["since_unix_s"]
    c.__exit__(None, None, None)
    with TestClient(create_app(settings)) as c2:  # a new process: registry and holds from the store
        got = c2.get("/api/v1/robots/rb-1", headers=bearer())
        assert got.status_code == 200 and got.json()["hold"]["since_unix_s"] == since
        assert got.json()["hold"]["command"] == "goal"
        r = c2.post("/api/v1/robots/rb-1/goal", json=GOAL, headers=bearer(auto))
        assert r.status_code == 409 and r.json()["error"]["code"] == "operator_hold"
        assert c2.post("/api/v1/robots/rb-1/release", headers=bearer()).status_code == 200
    with TestClient(create_app(settings)) as c3:  # and the release too
        assert c3.get("/api/v1/robots/rb-1", headers=bearer()).json()["hold"] is None


def test_a_vehicle_command_holds_the_drone_against_automatic_missions(client, monkeypatch):
    def accepted(fleet, kind, agent_id, name, params, timeout_s):  # type: ignore[no-untyped-def]
        return CommandPublic(command_id="c-1", result=CommandResult.ACCEPTED, message="",
                             t_unix_s=time.time())

    monkeypatch.setattr(fleet_routes, "_send_command", accepted)
    mission = {"vehicle_id": "uav-1", "goal": {"lat_deg": 60.17, "lon_deg": 24.94}, "altitude_m": 50.0}
    auto = bearer(client.auto)
    before = client.post("/api/v1/missions", json=mission, headers=auto)
    assert before.status_code != 409 or before.json()["error"]["code"] != "operator_hold"
    r = client.post("/api/v1/vehicles/uav-1/commands", json={"name": "land"}, headers=bearer())
    assert r.status_code == 200, r.text
    hold = client.get("/api/v1/vehicles/uav-1", headers=bearer()).json()["hold"]
    assert hold["command"] == "land"
    r = client.post("/api/v1/missions", json=mission, headers=auto)
    assert r.status_code == 409 and r.json()["error"]["code"] == "operator_hold", r.text
    assert "/api/v1/vehicles/uav-1/release" in r.json()["error"]["message"]
    assert client.post("/api/v1/vehicles/uav-1/release", headers=bearer()).status_code == 200
    after = client.post("/api/v1/missions", json=mission, headers=auto)
    assert after.status_code == before.status_code  # what it was before the hold, whatever the manager says
    if after.status_code >= 400:
        assert after.json()["error"]["code"] != "operator_hold"


def test_aborting_a_mission_holds_its_drone(client, monkeypatch):
    manager = client.app.state.missions
    record = SimpleNamespace(vehicle_id="uav-1", mission_id="m-1", state="completed")
    monkeypatch.setattr(manager, "get", lambda mission_id: record)
    r = client.post("/api/v1/missions/m-1/abort", headers=bearer())  # already ended: 409, the hold is taken
    assert r.status_code == 409, r.text
    assert client.get("/api/v1/vehicles/uav-1", headers=bearer()).json()["hold"]["command"] == "mission.abort"
    mission = {"vehicle_id": "uav-1", "goal": {"lat_deg": 60.17, "lon_deg": 24.94}}
    r = client.post("/api/v1/missions", json=mission, headers=bearer(client.auto))
    assert r.status_code == 409 and r.json()["error"]["code"] == "operator_hold"
