"""The API in-process (real lifespan, real Zenoh router, real store): auth, validation, persistence."""

import time

import pytest
from fastapi.testclient import TestClient

from agents.common import AgentLink, AgentLinkConfig
from app.api.main import create_app
from app.settings import FleetSettings, RedisSettings, Settings, StoreSettings, ZenohSettings
from cloudnav.services import free_port
from protocol import CommandAck, CommandResult, LinkReport, LinkState, RobotTelemetry

OPERATOR = "cn_test-operator-token-0123456789"


def make_settings(tmp_path, store_url, zenoh_port):
    return Settings(
        data_dir=tmp_path,
        store=StoreSettings(database_url=store_url),
        zenoh=ZenohSettings(listen=f"tcp/127.0.0.1:{zenoh_port}"),
        redis=RedisSettings(url="redis://127.0.0.1:1/0"),  # not needed here
        bootstrap_token=OPERATOR,
        fleet=FleetSettings(persist_interval_s=0.2),
    )


def auth(token=OPERATOR):
    return {"Authorization": f"Bearer {token}"}


@pytest.fixture
def client(tmp_path, store_url):
    with TestClient(create_app(make_settings(tmp_path, store_url, free_port()))) as c:
        yield c


def test_401_without_or_with_bad_token(client):
    r = client.get("/api/v1/vehicles")
    assert r.status_code == 401
    assert "missing bearer token" in r.json()["error"]["message"]
    assert r.headers["www-authenticate"] == "Bearer"
    r = client.get("/api/v1/vehicles", headers=auth("cn_wrong"))
    assert r.status_code == 401 and "invalid" in r.json()["error"]["message"]


def test_roles_403_and_token_lifecycle(client):
    r = client.post("/api/v1/tokens", json={"name": "wall screen", "role": "viewer"}, headers=auth())
    assert r.status_code == 201
    viewer = r.json()["token"]
    assert client.get("/api/v1/vehicles", headers=auth(viewer)).status_code == 200
    r = client.post("/api/v1/vehicles/u1/commands", json={"name": "arm"}, headers=auth(viewer))
    assert r.status_code == 403
    assert r.json()["error"]["message"] == "role 'viewer' may not command vehicles: needs operator"
    assert (
        client.post(
            "/api/v1/tokens", json={"name": "x", "role": "operator"}, headers=auth(viewer)
        ).status_code
        == 403
    )
    # stored hashed: the secret is nowhere in the listing, and revocation takes effect at once
    listing = client.get("/api/v1/tokens", headers=auth()).json()
    assert viewer not in str(listing)
    tid = next(t["token_id"] for t in listing if t["name"] == "wall screen")
    assert client.delete(f"/api/v1/tokens/{tid}", headers=auth()).status_code == 204
    assert client.get("/api/v1/vehicles", headers=auth(viewer)).status_code == 401
    assert client.delete("/api/v1/tokens/nope", headers=auth()).status_code == 404


@pytest.mark.parametrize(
    ("body", "field", "text"),
    [
        ({"name": "fly"}, "name", "must be one of"),
        ({"name": "takeoff"}, "params", "Field required"),
        ({"name": "takeoff", "params": {"altitude_m": -3}}, "params.altitude_m", "greater than 0"),
        ({"name": "takeoff", "params": {"altitude_m": 501}}, "params.altitude_m", "less than or equal"),
        ({"name": "arm", "timeout_s": 0}, "timeout_s", "greater than 0"),
        ({"name": "arm", "extra": 1}, "extra", "Extra inputs"),
    ],
)
def test_422_names_the_field(client, body, field, text):
    r = client.post("/api/v1/vehicles/u1/commands", json=body, headers=auth())
    assert r.status_code == 422
    err = r.json()["error"]
    assert err["field"] == field
    assert text in err["reason"]


def test_token_validation_and_unknown_vehicle(client):
    r = client.post("/api/v1/tokens", json={"name": "", "role": "pilot"}, headers=auth())
    assert r.status_code == 422
    err = r.json()["error"]
    assert err["field"] == "name" and "(and 1 more)" in err["message"]  # the first of the two
    r = client.post("/api/v1/vehicles/ghost/commands", json={"name": "arm"}, headers=auth())
    assert r.status_code == 404 and r.json()["error"]["message"] == "no vehicle with id 'ghost'"
    assert client.get("/api/v1/robots/ghost", headers=auth()).status_code == 404


def _robot_telemetry(agent_id, x):
    return RobotTelemetry(
        robot_id=agent_id,
        t_unix_s=time.time(),
        x_m=x,
        y_m=1.0,
        theta_rad=0.0,
        v_mps=0.1,
        w_radps=0.0,
        cmd_v_mps=0.1,
        cmd_w_radps=0.0,
        mode="teleop",
        battery_pct=80.0,
        link=LinkReport(state=LinkState.CONNECTED),
    )


def test_registry_and_last_state_survive_an_api_restart(tmp_path, store_url):
    """A real agent session registers a robot on first contact; a second API on the same store has it."""
    port = free_port()
    settings = make_settings(tmp_path, store_url, port)

    def on_command(req):
        return CommandAck(
            command_id=req.command_id, result=CommandResult.ACCEPTED, message="ok", t_unix_s=time.time()
        )

    with TestClient(create_app(settings)) as c:
        link = AgentLink(
            AgentLinkConfig("robot", "rb-7", endpoint=f"tcp/127.0.0.1:{port}"), on_command=on_command
        )
        link.start()
        try:
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                link.publish_telemetry(_robot_telemetry("rb-7", 4.25))
                r = c.get("/api/v1/robots/rb-7", headers=auth())
                if r.status_code == 200 and r.json()["link"]["state"] == "connected":
                    break
                time.sleep(0.1)
            assert r.status_code == 200, "robot never registered"
            assert r.json()["telemetry"]["x_m"] == 4.25
            # a command over the real bus reaches the agent's queryable and comes back acknowledged
            r = c.post("/api/v1/robots/rb-7/commands", json={"name": "stop"}, headers=auth())
            assert r.status_code == 200 and r.json()["result"] == "accepted"
        finally:
            link.stop()
    with TestClient(create_app(settings)) as c:
        r = c.get("/api/v1/robots", headers=auth())
        assert [a["id"] for a in r.json()] == ["rb-7"]
        robot = r.json()[0]
        assert robot["telemetry"]["x_m"] == 4.25
        assert robot["link"]["state"] == "disconnected"  # until it talks again
        assert robot["present"] is False
        r = c.post("/api/v1/robots/rb-7/commands", json={"name": "stop"}, headers=auth())
        assert r.status_code == 409 and r.json()["error"]["code"] == "agent_disconnected"


def test_a_new_bootstrap_token_replaces_the_previous_one(tmp_path, store_url):
    port = free_port()
    first = make_settings(tmp_path, store_url, port)
    with TestClient(create_app(first)) as c:
        assert c.get("/api/v1/vehicles", headers=auth()).status_code == 200
        r = c.post("/api/v1/tokens", json={"name": "kiosk", "role": "viewer"}, headers=auth())
        made = r.json()["token"]
    new_token = "cn_second-run-operator-token-000000"
    second = first.model_copy(update={"bootstrap_token": new_token})
    with TestClient(create_app(second)) as c:
        assert c.get("/api/v1/vehicles", headers=auth()).status_code == 401  # the previous run's token
        assert c.get("/api/v1/vehicles", headers=auth(new_token)).status_code == 200
        assert c.get("/api/v1/vehicles", headers=auth(made)).status_code == 200  # other tokens are kept
