"""The API's ASGI middleware in-process (offline app of ``conftest``): the request body limit, the security
headers (the Content-Security-Policy of the pages and ``/docs``)."""

from __future__ import annotations

import asyncio
import re
import time

import pytest
from fastapi.testclient import TestClient
from starlette.requests import HTTPConnection

from app.api.deps import get_fleet, get_store
from app.api.main import create_app
from app.api.middleware import CONTENT_SECURITY_POLICY, BodyLimit
from app.fleet.service import FleetService
from app.store import Store
from tests.app.api.conftest import bearer, offline_settings

TEN_MB = b"x" * (10 * 1024 * 1024)


@pytest.fixture
def spied(tmp_path):
    """The offline app whose store and fleet dependencies record every use: a handler reached uses one."""
    app = create_app(offline_settings(tmp_path))
    reached: list[str] = []

    def store(conn: HTTPConnection) -> Store:
        reached.append("store")
        return conn.app.state.store

    def fleet(conn: HTTPConnection) -> FleetService:
        reached.append("fleet")
        return conn.app.state.fleet

    app.dependency_overrides[get_store] = store
    app.dependency_overrides[get_fleet] = fleet
    with TestClient(app) as c:
        c.reached = reached
        yield c


def _assert_413(r, t0: float) -> None:
    assert r.status_code == 413, r.text
    error = r.json()["error"]
    assert error["code"] == "payload_too_large" and "1048576 bytes" in error["message"]
    assert len(r.content) < 1000  # nothing of the input is echoed
    assert time.monotonic() - t0 < 5


@pytest.mark.parametrize("path", ["/api/v1/tokens", "/api/v1/vehicles/uav-1/commands",
                                  "/api/v1/robots/rb-1/commands"])
def test_a_10_mb_body_answers_413_before_any_handler(spied, path):
    t0 = time.monotonic()
    r = spied.post(path, content=TEN_MB, headers={**bearer(), "Content-Type": "application/json"})
    _assert_413(r, t0)
    assert spied.reached == []


def test_a_streamed_body_without_content_length_is_counted(spied):
    def chunks():
        for _ in range(10):
            yield b"x" * (1024 * 1024)

    t0 = time.monotonic()
    headers = {**bearer(), "Content-Type": "application/json"}
    r = spied.post("/api/v1/tokens", content=chunks(), headers=headers)
    _assert_413(r, t0)
    assert spied.reached == []


def test_a_body_under_the_limit_is_read_and_a_422_does_not_echo_it(spied):
    name = "n" * 500_000  # under 1 MiB, far over any name's length
    r = spied.post("/api/v1/tokens", json={"name": name, "role": "viewer"}, headers=bearer())
    assert r.status_code == 422 and len(r.content) < 2000
    assert r.json()["error"]["field"] == "name"
    r = spied.post("/api/v1/tokens", json={"name": "ok", "role": "viewer"}, headers=bearer())
    assert r.status_code == 201 and "store" in spied.reached


def test_the_limit_is_a_setting(tmp_path):
    settings = offline_settings(tmp_path)
    settings.api.max_body_bytes = 100
    with TestClient(create_app(settings)) as c:
        r = c.post("/api/v1/tokens", json={"name": "x" * 200, "role": "viewer"}, headers=bearer())
        assert r.status_code == 413 and "100 bytes" in r.json()["error"]["message"]


def test_risk_map_routes_take_layer_documents_up_to_the_upload_limit(tmp_path):
    """A census GeoJSON is megabytes: /riskmaps reads bodies up to max_upload_bytes, other routes do not."""
    settings = offline_settings(tmp_path)
    settings.api.max_body_bytes, settings.api.max_upload_bytes = 1000, 5000
    doc = {"area": {"bbox": [9.18, 45.46, 9.19, 45.47]}, "aircraft": "phantom4", "label": "x" * 3000}
    with TestClient(create_app(settings)) as c:
        r = c.post("/api/v1/riskmaps", json=doc, headers=bearer())
        assert r.status_code != 413, r.text  # read, then judged on its content
        r = c.post("/api/v1/tokens", json={"name": "x" * 3000, "role": "viewer"}, headers=bearer())
        assert r.status_code == 413 and "MAX_BODY_BYTES" in r.json()["error"]["message"]
        doc["label"] = "x" * 6000
        r = c.post("/api/v1/riskmaps", json=doc, headers=bearer())
        assert r.status_code == 413
        assert "5000 bytes (CLOUDNAV_API_MAX_UPLOAD_BYTES)" in r.json()["error"]["message"]


def test_a_declared_length_over_the_limit_is_answered_without_reading_the_body():
    calls: list[str] = []
    sent: list[dict] = []

    async def inner(scope, receive, send):  # type: ignore[no-untyped-def]
        calls.append("app")

    async def receive():  # type: ignore[no-untyped-def]
        calls.append("receive")
        return {"type": "http.request", "body": b"x" * 100, "more_body": False}

    async def send(message):  # type: ignore[no-untyped-def]
        sent.append(message)

    headers = [(b"content-length", b"100")]
    scope = {"type": "http", "method": "POST", "path": "/api/v1/tokens", "headers": headers}
    asyncio.run(BodyLimit(inner, max_bytes=10)(scope, receive, send))
    assert calls == []
    assert sent[0]["status"] == 413 and b"payload_too_large" in sent[1]["body"]


def test_every_response_carries_the_security_headers_and_the_pages_the_csp(client):
    for path in ("/dashboard/", "/docs", "/robots/", "/plans/", "/riskmap/", "/static/swagger-init.js",
                 "/api/v1/vehicles", "/openapi.json", "/nope"):
        r = client.get(path)
        assert r.headers["content-security-policy"] == CONTENT_SECURITY_POLICY, path
        assert r.headers["x-content-type-options"] == "nosniff", path
        assert r.headers["referrer-policy"] == "no-referrer", path
        assert r.headers["x-frame-options"] == "DENY", path
    policy = dict(part.strip().split(" ", 1) for part in CONTENT_SECURITY_POLICY.split(";"))
    assert policy["script-src"] == "'self'" and policy["frame-ancestors"] == "'none'"
    assert "unsafe-inline" not in CONTENT_SECURITY_POLICY
    r = client.post("/api/v1/tokens", content=TEN_MB, headers=bearer())
    assert r.status_code == 413 and r.headers["x-frame-options"] == "DENY"


def test_the_docs_page_has_no_inline_script(client):
    html = client.get("/docs").text
    scripts = re.findall(r"<script([^>]*)>(.*?)</script>", html, flags=re.S)
    assert scripts and all('src="/' in attrs and not body.strip() for attrs, body in scripts), scripts
