"""Retiring a vehicle or robot: ``DELETE /api/v1/vehicles/{id}`` / ``/robots/{id}`` (operator) removes it from
the registry for good (gone after a restart), revokes its certificate if it is enrolled, refuses a drone with
an active mission (409), 404 for an unknown one, 403 for a viewer, and is audited."""

from __future__ import annotations

from types import SimpleNamespace

from fastapi.testclient import TestClient

from app.api.auth import Role, issue_token
from app.api.main import create_app
from tests.app.api.conftest import bearer, offline_settings


def _client(settings) -> TestClient:
    return TestClient(create_app(settings))


def test_retire_removes_the_agent_for_good_and_revokes_its_certificate(tmp_path):
    settings = offline_settings(tmp_path)
    with _client(settings) as c:
        fleet = c.app.state.fleet
        viewer = issue_token(c.app.state.store, "wall", Role.VIEWER)[0]
        assert c.post("/api/v1/agents/uav-7/enrol", json={"kind": "uav"}, headers=bearer()).status_code == 201
        fleet.state.on_telemetry("uav", "uav-7", {"vehicle_id": "uav-7"})
        fleet.state.on_telemetry("robot", "rb-fake", {"robot_id": "rb-fake"})
        fleet._flush()  # both in the store, as after a while of running
        assert c.delete("/api/v1/vehicles/uav-7", headers=bearer(viewer)).status_code == 403
        assert c.delete("/api/v1/vehicles/nobody", headers=bearer()).status_code == 404
        assert c.delete("/api/v1/vehicles/rb-fake", headers=bearer()).status_code == 404  # a robot
        r = c.delete("/api/v1/vehicles/uav-7", headers=bearer())
        assert r.status_code == 200, r.text
        assert r.json()["revoked"] is True and r.json()["kind"] == "uav"
        assert c.get("/api/v1/vehicles/uav-7", headers=bearer()).status_code == 404
        agents = {a["agent_id"]: a for a in c.get("/api/v1/agents", headers=bearer()).json()}
        assert agents["uav-7"]["active"] is False  # cut off the bus: it cannot come back as uav-7
        r = c.delete("/api/v1/robots/rb-fake", headers=bearer())  # never enrolled (a fake): just removed
        assert r.status_code == 200 and r.json()["revoked"] is False
        assert c.get("/api/v1/robots", headers=bearer()).json() == []
        assert c.delete("/api/v1/robots/rb-fake", headers=bearer()).status_code == 404
        names = [e["name"] for e in c.get("/api/v1/events", headers=bearer()).json()]
        assert names.count("agent.retired") == 2 and "agent.revoked" in names
        audit = [(e["command"], e["target_id"], e["status_code"])
                 for e in c.get("/api/v1/audit", headers=bearer()).json()]
        assert ("retire", "uav-7", 200) in audit
        assert ("retire", "uav-7", 403) not in audit  # refused before it is a command
        assert ("retire", "nobody", 404) in audit
    with _client(settings) as c:  # a restarted API does not bring them back
        assert c.get("/api/v1/vehicles", headers=bearer()).json() == []
        assert c.get("/api/v1/robots", headers=bearer()).json() == []


def test_a_drone_with_an_active_mission_is_not_retired(tmp_path, monkeypatch):
    with _client(offline_settings(tmp_path)) as c:
        c.app.state.fleet.state.on_telemetry("uav", "uav-1", {"vehicle_id": "uav-1"})
        flying = SimpleNamespace(vehicle_id="uav-1", mission_id="m-1", state="active")
        other = SimpleNamespace(vehicle_id="uav-2", mission_id="m-2", state="active")
        manager = c.app.state.missions
        monkeypatch.setattr(manager, "list", lambda limit=100, active_only=False: [other, flying])
        r = c.delete("/api/v1/vehicles/uav-1", headers=bearer())
        assert r.status_code == 409 and r.json()["error"]["code"] == "vehicle_has_active_mission", r.text
        assert "m-1" in r.json()["error"]["message"]
        assert c.get("/api/v1/vehicles/uav-1", headers=bearer()).status_code == 200
        monkeypatch.setattr(manager, "list", lambda limit=100, active_only=False: [other])
        assert c.delete("/api/v1/vehicles/uav-1", headers=bearer()).status_code == 200
