"""The command audit log: every command, goal and stop that passed authentication is recorded with its token
id and role, target and outcome, persisted in the store, and read by operators only at GET /api/v1/audit."""

from __future__ import annotations

import time

from fastapi.testclient import TestClient

from app.api.main import create_app
from app.api.routes import fleet as fleet_routes
from app.api.schemas import CommandPublic
from protocol import CommandResult
from tests.app.api.conftest import OPERATOR, bearer, offline_settings


def _token_id(client: TestClient, name: str) -> str:
    tokens = client.get("/api/v1/tokens", headers=bearer()).json()
    return next(t["token_id"] for t in tokens if t["name"] == name)


def test_every_command_is_audited_and_only_operators_read_the_log(tmp_path, monkeypatch):
    def accepted(fleet, kind, agent_id, name, params, timeout_s):  # type: ignore[no-untyped-def]
        return CommandPublic(command_id="c-1", result=CommandResult.ACCEPTED, message="",
                             t_unix_s=time.time())

    settings = offline_settings(tmp_path)
    with TestClient(create_app(settings)) as client:
        body = {"name": "wall", "role": "viewer"}
        viewer = client.post("/api/v1/tokens", json=body, headers=bearer()).json()
        assert client.get("/api/v1/audit", headers=bearer()).json() == []
        # no such robot (the offline fleet is empty): refused, and recorded
        r = client.post("/api/v1/robots/rb-9/commands", json={"name": "stop"}, headers=bearer())
        assert r.status_code == 404
        assert client.post("/api/v1/robots/rb-9/stop", headers=bearer()).status_code == 404
        # a command the agent accepts
        monkeypatch.setattr(fleet_routes, "_send_command", accepted)
        r = client.post("/api/v1/vehicles/uav-1/commands",
                        json={"name": "takeoff", "params": {"altitude_m": 20}}, headers=bearer())
        assert r.status_code == 200, r.text
        # a viewer may not command (403 before anything is sent) nor read the log
        r = client.post("/api/v1/vehicles/uav-1/commands", json={"name": "arm"},
                        headers=bearer(viewer["token"]))
        assert r.status_code == 403
        r = client.get("/api/v1/audit", headers=bearer(viewer["token"]))
        assert r.status_code == 403 and r.json()["error"]["code"] == "forbidden"
        r = client.get("/api/v1/audit")
        assert r.status_code == 401 and r.json()["error"]["code"] == "unauthorized"
        operator_id = _token_id(client, "bootstrap operator")

    with TestClient(create_app(settings)) as client:  # persisted: a restarted API reads it
        entries = client.get("/api/v1/audit", headers=bearer(OPERATOR)).json()
    seen = [(e["command"], e["target_kind"], e["target_id"], e["result"], e["status_code"]) for e in entries]
    assert seen == [
        ("takeoff", "uav", "uav-1", "accepted", 200),
        ("stop", "robot", "rb-9", "robot_not_found", 404),
        ("stop", "robot", "rb-9", "robot_not_found", 404),
    ]
    assert {(e["token_id"], e["role"]) for e in entries} == {(operator_id, "operator")}
    assert entries[0]["params"] == {"altitude_m": 20.0}
