"""Token management and metrics in-process (offline app of ``conftest``): the bootstrap token's lifecycle,
the last operator token, who may scrape ``/metrics``."""

from __future__ import annotations

import logging

from fastapi.testclient import TestClient

from app.api.main import create_app
from tests.app.api.conftest import OPERATOR, bearer, offline_settings


def _new_operator(client: TestClient) -> tuple[str, str]:
    r = client.post("/api/v1/tokens", json={"name": "second operator", "role": "operator"}, headers=bearer())
    assert r.status_code == 201
    return r.json()["token"], r.json()["token_id"]


def _bootstrap_id(client: TestClient, token: str) -> str:
    rows = client.get("/api/v1/tokens", headers=bearer(token)).json()
    return next(t["token_id"] for t in rows if t["name"] == "bootstrap operator")


def test_a_revoked_bootstrap_token_stays_revoked_and_the_api_starts_again(tmp_path, caplog):
    settings = offline_settings(tmp_path)
    with TestClient(create_app(settings)) as first:
        other, _ = _new_operator(first)
        r = first.delete(f"/api/v1/tokens/{_bootstrap_id(first, other)}", headers=bearer(other))
        assert r.status_code == 204
    with caplog.at_level(logging.WARNING, logger="app.api.main"), TestClient(create_app(settings)) as second:
        assert second.get("/api/v1/vehicles", headers=bearer(OPERATOR)).status_code == 401  # still revoked
        assert second.get("/api/v1/vehicles", headers=bearer(other)).status_code == 200
        rows = second.get("/api/v1/tokens", headers=bearer(other)).json()
        assert [t["revoked"] for t in rows if t["name"] == "bootstrap operator"] == [True]
    warnings = [rec.getMessage() for rec in caplog.records if rec.levelno >= logging.WARNING]
    assert any("BOOTSTRAP TOKEN" in m and "IS REVOKED" in m for m in warnings)


def test_the_last_active_operator_token_cannot_be_revoked(client):
    own = _bootstrap_id(client, OPERATOR)
    r = client.delete(f"/api/v1/tokens/{own}", headers=bearer())  # its own, and the only operator token
    assert r.status_code == 409
    error = r.json()["error"]
    assert error["code"] == "last_operator_token" and "last active operator token" in error["reason"]
    assert client.get("/api/v1/vehicles", headers=bearer()).status_code == 200  # still valid

    viewer_id = next(t["token_id"] for t in client.get("/api/v1/tokens", headers=bearer()).json()
                     if t["name"] == "test viewer")
    assert client.delete(f"/api/v1/tokens/{viewer_id}", headers=bearer()).status_code == 204  # a viewer

    other, other_id = _new_operator(client)
    assert client.delete(f"/api/v1/tokens/{own}", headers=bearer()).status_code == 204  # another remains
    assert client.get("/api/v1/vehicles", headers=bearer()).status_code == 401
    r = client.delete(f"/api/v1/tokens/{other_id}", headers=bearer(other))  # now that one is the last
    assert r.status_code == 409 and r.json()["error"]["code"] == "last_operator_token"
    assert client.delete("/api/v1/tokens/nope", headers=bearer(other)).status_code == 404


def test_metrics_need_a_token_of_any_role(client):
    r = client.get("/metrics")
    assert r.status_code == 401 and r.json()["error"]["code"] == "unauthorized"
    assert client.get("/metrics", headers=bearer("cn_wrong")).status_code == 401
    for token in (OPERATOR, client.viewer):
        r = client.get("/metrics", headers=bearer(token))
        assert r.status_code == 200 and "cloudnav_" in r.text
        assert r.headers["content-type"].startswith("text/plain")
