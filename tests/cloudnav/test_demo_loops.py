"""The demo loops of ``cloudnav up`` are automatic clients: refused with 409 ``operator_hold`` they pause (one
info line), try again every ``HELD_RETRY_S`` without spinning, and resume after the release."""

from __future__ import annotations

import logging
import threading

import httpx
import pytest

from cloudnav import demo_missions, demo_robots

HELD = {"error": {"code": "operator_hold", "field": None, "reason": "held by operator 'ann'",
                  "message": "robot 'robot-1' is held by operator 'ann' since 2026-12-17T22:00:00+00:00"}}


class FakeApi:
    """Refuses the first ``held_for`` goals / missions with operator_hold, then accepts."""

    def __init__(self, held_for: int, stop: threading.Event) -> None:
        self.held_for, self.stop = held_for, stop
        self.posts = 0
        self.accepted = 0

    def handler(self, request: httpx.Request) -> httpx.Response:
        path = request.url.path
        if request.method == "POST":
            self.posts += 1
            if self.posts <= self.held_for:
                return httpx.Response(409, json=HELD)
            self.accepted += 1
            self.stop.set()  # one accepted request is the end of the test
            return httpx.Response(202, json={"id": "m-1"})
        if path.startswith("/api/v1/vehicles/"):
            return httpx.Response(200, json={"telemetry": {"lat_deg": 60.17, "lon_deg": 24.94}})
        return httpx.Response(200, json={"path": {"status": "reached"}, "state": "completed"})


@pytest.fixture
def fake_api(monkeypatch):
    stop = threading.Event()
    api = FakeApi(held_for=4, stop=stop)
    real = httpx.Client

    def client(**kw):  # type: ignore[no-untyped-def]
        return real(transport=httpx.MockTransport(api.handler), **kw)

    monkeypatch.setattr(httpx, "Client", client)
    monkeypatch.setattr(demo_robots, "HELD_RETRY_S", 0.05)
    monkeypatch.setattr(demo_missions, "HELD_RETRY_S", 0.05)
    waits: list[float] = []
    real_wait = stop.wait

    def wait(t=None):  # type: ignore[no-untyped-def]
        waits.append(t)
        return real_wait(0.001) if not stop.is_set() else True

    stop.wait = wait  # type: ignore[method-assign]
    return api, stop, waits


@pytest.mark.parametrize("loop", ["errands", "missions"])
def test_a_demo_loop_pauses_while_held_and_resumes_after_the_release(fake_api, loop, caplog):
    api, stop, waits = fake_api
    caplog.set_level(logging.INFO, logger="cloudnav")
    if loop == "errands":
        target = lambda: demo_robots.run_errands("http://api", "cn_x", "robot-1", stop=stop)  # noqa: E731
    else:
        target = lambda: demo_missions.run_missions("http://api", "cn_x", "uav-1", (60.18, 24.95),  # noqa: E731
                                                    stop=stop)
    t = threading.Thread(target=target, daemon=True)
    t.start()
    t.join(10)
    assert not t.is_alive()
    assert api.posts == 5 and api.accepted == 1
    assert waits[:4] == [0.05] * 4  # backed off HELD_RETRY_S after each refusal: no spinning
    paused = [r for r in caplog.records if "paused" in r.getMessage()]
    assert len(paused) == 1 and paused[0].levelno == logging.INFO
    assert "held by operator 'ann'" in paused[0].getMessage()
    assert any("resumed" in r.getMessage() for r in caplog.records)


def test_cloudnav_up_gives_the_demo_loops_a_service_token_of_their_own(tmp_path, monkeypatch):
    from fastapi.testclient import TestClient

    from app.api.main import create_app
    from tests.app.api.conftest import OPERATOR, bearer, offline_settings

    with TestClient(create_app(offline_settings(tmp_path))) as api:
        # the loops' client, on the in-process app (the lifespan above keeps running)
        monkeypatch.setattr(httpx, "Client", lambda base_url, headers, timeout: TestClient(
            api.app, base_url=base_url, headers=headers))
        first = demo_robots.automatic_token("http://testserver", OPERATOR)
        second = demo_robots.automatic_token("http://testserver", OPERATOR)  # the next `cloudnav up`
        tokens = [t for t in api.get("/api/v1/tokens", headers=bearer()).json()
                  if t["name"] == demo_robots.AUTOMATIC_TOKEN_NAME]
        assert [(t["role"], t["revoked"]) for t in tokens] == [("service", True), ("service", False)]
        assert api.get("/api/v1/robots", headers=bearer(first)).status_code == 401  # the previous run's
        assert api.get("/api/v1/robots", headers=bearer(second)).status_code == 200
        assert api.post("/api/v1/robots/rb-1/stop", headers=bearer(second)).status_code == 403  # not a person
