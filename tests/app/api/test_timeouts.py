"""Every wait of a request has a bound and answers a clear error when it is over (issue 12, time-outs).

The bus: the real app (its Zenoh router on loopback, plain ``tcp/``) and an agent session of the test's own
that is present (liveliness token, telemetry) and declares its command queryable but never answers:
``POST /vehicles/{id}/commands`` answers 504 ``command_timeout`` after the body's ``timeout_s``, or
``fleet.command_timeout_s`` (``CLOUDNAV_COMMAND_TIMEOUT_S``) without one, and not much later; with the
router's session closed (as during a re-open after an enrolment) it answers 503 ``bus_unavailable`` at once.

The store: a SQLite store another connection holds locked answers 503 ``store_unavailable`` after
``store.timeout_s`` (``CLOUDNAV_STORE_TIMEOUT_S``) instead of waiting (it was a fixed 15 s); a pool with no
free connection within the same bound answers the same.
"""

from __future__ import annotations

import sqlite3
import time

import pytest
import zenoh
from fastapi.testclient import TestClient

from app.api.main import create_app
from app.settings import FleetSettings, RedisSettings, Settings, StoreSettings, ZenohSettings
from protocol import alive_key, command_key, telemetry_key
from tests.app.api.conftest import OPERATOR, bearer, offline_settings
from tests.app.fleet.conftest import free_port, uav_telemetry, wait_for

pytestmark = pytest.mark.timeout(60)

VEHICLE = "uav-mute"
DEFAULT_WAIT_S = 0.4  # fleet.command_timeout_s of this test
SLACK_S = 1.0  # what a 504 may take beyond its bound here (thread pool, store writes of the audit)


@pytest.fixture
def bus_app(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    settings = Settings(
        data_dir=tmp_path, bootstrap_token=OPERATOR, zenoh=ZenohSettings(listen=endpoint),
        redis=RedisSettings(url="redis://127.0.0.1:1/0"),
        fleet=FleetSettings(command_timeout_s=DEFAULT_WAIT_S),
    )
    with TestClient(create_app(settings)) as client:
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
        conf.insert_json5("scouting/multicast/enabled", "false")
        agent = zenoh.open(conf)
        asked: list[zenoh.Query] = []  # a mute agent keeps the query and never replies
        try:
            token = agent.liveliness().declare_token(alive_key("uav", VEHICLE))
            mute = agent.declare_queryable(command_key("uav", VEHICLE), asked.append)  # held, never answered
            fleet = client.app.state.fleet

            def present() -> bool:
                agent.put(telemetry_key("uav", VEHICLE), uav_telemetry(VEHICLE))
                view = fleet.state.view("uav", VEHICLE)
                return view is not None and view.present

            wait_for(present, 10, f"{VEHICLE} present", interval_s=0.05)
            client.asked = asked
            yield client
            mute.undeclare()
            token.undeclare()
        finally:
            agent.close()


def _command(client: TestClient, body: dict) -> tuple[float, object]:
    t0 = time.monotonic()
    r = client.post(f"/api/v1/vehicles/{VEHICLE}/commands", json=body, headers=bearer())
    return time.monotonic() - t0, r


def test_an_agent_that_never_answers_is_a_504_within_the_body_s_timeout(bus_app):
    took, r = _command(bus_app, {"name": "arm", "timeout_s": 0.8})
    assert r.status_code == 504, r.text
    err = r.json()["error"]
    assert err["code"] == "command_timeout" and VEHICLE in err["message"] and "0.8 s" in err["message"]
    assert 0.8 <= took < 0.8 + SLACK_S, took
    assert bus_app.asked, "the query reached the agent's queryable"
    print(f"\n[timeouts] mute agent, timeout_s 0.8: 504 after {took:.2f} s")


def test_without_a_timeout_the_setting_bounds_the_wait(bus_app):
    took, r = _command(bus_app, {"name": "land"})
    assert r.status_code == 504, r.text
    assert f"{DEFAULT_WAIT_S:g} s" in r.json()["error"]["message"]
    assert DEFAULT_WAIT_S <= took < DEFAULT_WAIT_S + SLACK_S, took
    audit = bus_app.get("/api/v1/audit", headers=bearer()).json()
    last = audit[0]
    assert (last["command"], last["result"], last["status_code"]) == ("land", "command_timeout", 504)


def test_a_closed_bus_is_a_503_bus_unavailable_at_once_not_a_500(bus_app):
    bus_app.app.state.fleet.bus.close()  # what a re-open after an enrolment does for a moment
    took, r = _command(bus_app, {"name": "arm", "timeout_s": 5})
    assert r.status_code == 503, r.text
    assert r.json()["error"]["code"] == "bus_unavailable"
    assert took < 1.0, took


def test_a_locked_store_is_a_503_store_unavailable_within_the_store_timeout(tmp_path):
    settings = offline_settings(tmp_path)
    settings.store = StoreSettings(timeout_s=0.3)
    with TestClient(create_app(settings)) as client:
        assert client.get("/api/v1/tokens", headers=bearer()).status_code == 200
        lock = sqlite3.connect(settings.resolved_database_url().removeprefix("sqlite:///"), timeout=0)
        try:
            lock.execute("BEGIN EXCLUSIVE")
            t0 = time.monotonic()
            r = client.post("/api/v1/tokens", json={"name": "blocked", "role": "viewer"}, headers=bearer())
            took = time.monotonic() - t0
        finally:
            lock.rollback()
            lock.close()
        assert r.status_code == 503, r.text
        err = r.json()["error"]
        assert err["code"] == "store_unavailable" and "store" in err["message"], err
        assert r.headers["Retry-After"].isdigit()
        assert "INSERT" not in err["message"] and "SELECT" not in err["message"]  # no SQL, no inputs
        assert took < 0.3 + SLACK_S + 0.5, took
        assert client.get("/api/v1/tokens", headers=bearer()).status_code == 200  # and it recovers
        print(f"\n[timeouts] locked store, timeout_s 0.3: 503 after {took:.2f} s")


def test_a_pool_with_no_free_connection_is_the_same_503():
    from sqlalchemy.exc import TimeoutError as PoolTimeout

    from app.api.errors import EXCEPTION_HANDLERS

    assert EXCEPTION_HANDLERS[PoolTimeout].__name__ == "_store_unavailable"


def test_a_ca_folder_locked_by_another_process_is_a_503_pki_locked_within_the_setting(tmp_path):
    """``cloudnav agent enroll`` in another process holds the CA folder's lock (here: this test holds it):
    an enrolment through the API waits ``fleet.pki_lock_timeout_s``, then answers 503 ``pki_locked``; it
    waited for ever before (a blocking ``flock``)."""
    import fcntl

    settings = offline_settings(tmp_path)
    settings.fleet = FleetSettings(pki_lock_timeout_s=0.3)
    with TestClient(create_app(settings)) as client:
        pki = client.app.state.fleet.pki
        pki.ensure()  # the CA exists, as after any first start
        with open(pki.root / ".lock", "a+") as held:
            fcntl.flock(held, fcntl.LOCK_EX)
            t0 = time.monotonic()
            r = client.post("/api/v1/agents/uav-7/enrol", json={"kind": "uav"}, headers=bearer())
            took = time.monotonic() - t0
            fcntl.flock(held, fcntl.LOCK_UN)
        assert r.status_code == 503, r.text
        err = r.json()["error"]
        assert err["code"] == "pki_locked" and "locked by another process" in err["message"]
        assert 0.3 <= took < 0.3 + SLACK_S, took
        r = client.post("/api/v1/agents/uav-7/enrol", json={"kind": "uav"}, headers=bearer())
        assert r.status_code == 201, r.text  # the lock released: the same request works


def test_a_router_that_cannot_re_open_is_a_503_bus_unavailable(client, monkeypatch):
    """An enrolment re-opens the router (bounded: 3 s for its port); if Zenoh fails, 503, not a 500."""
    fleet = client.app.state.fleet

    def fails() -> None:
        raise zenoh.ZError("cannot bind tls/127.0.0.1:7447")

    monkeypatch.setattr(fleet, "reload_access_control", fails)
    r = client.post("/api/v1/agents/uav-8/enrol", json={"kind": "uav"}, headers=bearer())
    assert r.status_code == 503, r.text
    assert r.json()["error"]["code"] == "bus_unavailable"
