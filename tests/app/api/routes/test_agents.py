"""``/api/v1/agents``: enrol (certificate and key once), list, revoke — on the API with a real TLS router."""

from __future__ import annotations

import time

import pytest
import zenoh
from fastapi.testclient import TestClient

from agents.common import AgentIdentity, zenoh_client_config
from app.api.auth import Role, issue_token
from app.api.main import create_app
from app.settings import RedisSettings, Settings, ZenohSettings
from protocol import alive_key
from tests.app.fleet.conftest import free_port, wait_for

OPERATOR = "cn_agents-route-operator-0123456789"
pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def client(tmp_path):
    settings = Settings(
        data_dir=tmp_path / "data",
        zenoh=ZenohSettings(listen=f"tls/127.0.0.1:{free_port()}"),
        redis=RedisSettings(url="redis://127.0.0.1:1/0"),
        bootstrap_token=OPERATOR,
    )
    app = create_app(settings)
    with TestClient(app, headers={"Authorization": f"Bearer {OPERATOR}"}) as c:
        c.viewer = issue_token(app.state.store, "viewer", Role.VIEWER)[0]
        c.endpoint = settings.zenoh.listen
        c.fleet = app.state.fleet
        yield c


def test_enrol_returns_the_identity_once_and_the_agent_gets_on_the_bus(client, tmp_path):
    r = client.post("/api/v1/agents/uav-9/enrol", json={"kind": "uav"})
    assert r.status_code == 201, r.text
    body = r.json()
    assert body["agent_id"] == "uav-9" and body["active"] and body["bus_secured"]
    assert body["private_key_pem"].startswith("-----BEGIN PRIVATE KEY-----")
    folder = tmp_path / "uav-9"
    folder.mkdir()
    for name, field in (("ca.pem", "ca_certificate_pem"), ("cert.pem", "certificate_pem"),
                        ("key.pem", "private_key_pem")):
        (folder / name).write_text(body[field])
    s = zenoh.open(zenoh_client_config(client.endpoint, AgentIdentity.from_folder(folder)))
    try:
        tok = s.liveliness().declare_token(alive_key("uav", "uav-9"))
        wait_for(lambda: (v := client.fleet.state.view("uav", "uav-9")) and v.present, 5, "presence")
        listed = client.get("/api/v1/agents").json()
        assert [a["agent_id"] for a in listed] == ["uav-9"] and "private_key_pem" not in listed[0]
        assert client.post("/api/v1/agents/uav-9/enrol", json={"kind": "uav"}).status_code == 409
        t0 = time.monotonic()
        r = client.post("/api/v1/agents/uav-9/revoke")
        assert r.status_code == 200 and not r.json()["active"] and r.json()["cut_off_s"] < 1.0
        assert not client.fleet.state.view("uav", "uav-9").present
        assert time.monotonic() - t0 < 1.0
        names = [e["name"] for e in client.get("/api/v1/events").json()]
        assert "agent.enrolled" in names and "agent.revoked" in names
        assert client.post("/api/v1/agents/uav-9/enrol", json={"kind": "uav"}).status_code == 409  # for good
        del tok
    finally:
        s.close()


def test_enrolment_needs_an_operator_and_valid_input(client):
    viewer = {"Authorization": f"Bearer {client.viewer}"}
    assert client.post("/api/v1/agents/x1/enrol", json={"kind": "uav"}, headers=viewer).status_code == 403
    assert client.post("/api/v1/agents/x1/revoke", headers=viewer).status_code == 403
    assert client.get("/api/v1/agents", headers=viewer).status_code == 403
    anonymous = {"Authorization": "Bearer no"}
    assert client.post("/api/v1/agents/x1/enrol", json={"kind": "uav"}, headers=anonymous).status_code == 401
    assert client.post("/api/v1/agents/x1/enrol", json={"kind": "boat"}).status_code == 422
    assert client.post("/api/v1/agents/cloud.cloudnav/enrol", json={"kind": "uav"}).status_code == 422
    assert client.post("/api/v1/agents/nobody/revoke").status_code == 404
