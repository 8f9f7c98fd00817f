"""A Redis (broker) outage on the job routes: ``POST /plans`` and ``POST /riskmaps`` answer 503
``broker_unavailable`` with ``Retry-After`` within a few seconds and record no job; with Redis back the same
request is accepted (202) and its message is in the queue. A real ``redis-server`` of the test's own, started,
killed and started again on one port."""

from __future__ import annotations

import time

import numpy as np
import pytest
import redis
from fastapi.testclient import TestClient

from app.api.deps import Broker, BrokerUnavailable, get_broker
from app.api.main import create_app
from app.navigator.maps.jobs import JobState, advance
from app.navigator.maps.repository import RiskMapRepository, StoredRiskMap
from app.riskmap.geometry import MapGeometry
from app.settings import RedisSettings
from app.store.riskmaps import RiskJobStore
from cloudnav.services import free_port, start_embedded_redis
from tests.app.api.conftest import bearer, offline_settings

GEO = MapGeometry(rows=20, cols=30, cell_size_m=10.0, anchor_lat_deg=60.1699, anchor_lon_deg=24.9384)
RISKMAP = {"area": {"bbox": [9.185, 45.461, 9.195, 45.468]}, "aircraft": "phantom4"}
FAST_S = 3.0  # "quickly": an outage is answered within this


def _ll(row: float, col: float) -> dict[str, float]:
    lat, lon = GEO.cell_to_wgs84(row, col)
    return {"lat_deg": float(lat), "lon_deg": float(lon)}


PLAN = {"map_version": "outage-v1", "start": _ll(10, 2), "goal": _ll(10, 27), "altitude_m": 40.0,
        "planner": "riskastar"}


class Server:
    """A ``redis-server`` on one port that can be stopped and started again."""

    def __init__(self, tmp_path) -> None:
        self.dir, self.port, self.proc = tmp_path / "redis", free_port(), None
        self.url = f"redis://127.0.0.1:{self.port}/0"

    def start(self) -> None:
        self.proc, _ = start_embedded_redis(self.dir, self.port)

    def kill(self) -> None:
        if self.proc is not None:
            self.proc.kill()
            self.proc.wait(timeout=5)
            self.proc = None


@pytest.fixture
def server(tmp_path):
    s = Server(tmp_path)
    yield s
    s.kill()


@pytest.fixture
def client(tmp_path, server):
    settings = offline_settings(tmp_path)
    settings.redis = RedisSettings(url=server.url)
    RiskMapRepository(tmp_path / "riskmaps").save(
        StoredRiskMap("outage-v1", GEO, np.full(GEO.shape, 1e-7), {}, {"elos_per_h": 1e-6}))
    with TestClient(create_app(settings)) as c:
        yield c


def _refused_fast(client: TestClient, path: str, body: dict) -> None:
    t0 = time.monotonic()
    r = client.post(path, json=body, headers=bearer())
    took = time.monotonic() - t0
    assert r.status_code == 503, r.text
    assert took < FAST_S, f"{path}: {took:.1f} s"
    assert r.headers["Retry-After"].isdigit() and int(r.headers["Retry-After"]) >= 1
    err = r.json()["error"]
    assert set(err) == {"code", "field", "reason", "message"}
    assert err["code"] == "broker_unavailable" and "try again" in err["message"]


def _listed(client: TestClient) -> tuple[list, list]:
    plans = client.get("/api/v1/plans", headers=bearer()).json()
    jobs = client.get("/api/v1/riskmaps", headers=bearer()).json()["jobs"]
    return plans, jobs


def _queued(server: Server, client: TestClient) -> int:
    return int(redis.Redis.from_url(server.url).llen(client.app.state.settings.celery.queue))


def test_no_broker_is_a_fast_503_and_records_nothing_then_the_same_request_works(client, server):
    _refused_fast(client, "/api/v1/plans", PLAN)
    _refused_fast(client, "/api/v1/riskmaps", RISKMAP)
    assert _listed(client) == ([], [])

    server.start()
    r = client.post("/api/v1/plans", json=PLAN, headers=bearer())
    assert r.status_code == 202, r.text
    r = client.post("/api/v1/riskmaps", json=RISKMAP, headers=bearer())
    assert r.status_code == 202, r.text
    plans, jobs = _listed(client)
    assert [p["status"] for p in plans] == ["queued"] and [j["state"] for j in jobs] == ["queued"]
    assert _queued(server, client) == 2


def test_a_broker_lost_after_it_worked_is_a_fast_503_and_back_again_202(client, server):
    server.start()
    assert client.post("/api/v1/plans", json=PLAN, headers=bearer()).status_code == 202
    server.kill()
    _refused_fast(client, "/api/v1/plans", {**PLAN, "name": "during the outage"})
    _refused_fast(client, "/api/v1/riskmaps", RISKMAP)
    plans, jobs = _listed(client)
    assert len(plans) == 1 and jobs == []
    # a read that would re-send a stale job does not fail either
    assert client.get(f"/api/v1/plans/{plans[0]['id']}", headers=bearer()).status_code == 200

    server.start()
    assert client.post("/api/v1/plans", json={**PLAN, "name": "after"}, headers=bearer()).status_code == 202
    assert client.post("/api/v1/riskmaps", json=RISKMAP, headers=bearer()).status_code == 202
    plans, jobs = _listed(client)
    assert len(plans) == 2 and len(jobs) == 1
    assert _queued(server, client) == 2  # the first plan's message was lost with the server's memory


class _PublishFails(Broker):
    """The broker answered the ping, then the publish failed (it went down in between)."""

    def __init__(self) -> None:
        self.sent = 0

    def check(self) -> None:
        pass

    def send_task(self, name: str, args: list[str]) -> None:
        self.sent += 1
        raise BrokerUnavailable("ConnectionError")


def test_a_failed_publish_removes_the_record_it_made(client):
    broker_instance = _PublishFails()
    client.app.dependency_overrides[get_broker] = lambda: broker_instance
    assert client.post("/api/v1/plans", json=PLAN, headers=bearer()).status_code == 503
    assert client.post("/api/v1/riskmaps", json=RISKMAP, headers=bearer()).status_code == 503
    assert broker_instance.sent == 2
    assert _listed(client) == ([], [])


def test_a_failed_job_submitted_again_stays_failed_if_the_publish_fails(client, server):
    server.start()
    r = client.post("/api/v1/riskmaps", json=RISKMAP, headers=bearer())
    assert r.status_code == 202
    job_id = r.json()["id"]
    jobs = RiskJobStore(client.app.state.store)
    jobs.update(job_id, lambda j: advance(j, JobState.FAILED, time.time(), error={"reason": "test"}))
    broker_instance = _PublishFails()
    client.app.dependency_overrides[get_broker] = lambda: broker_instance
    assert client.post("/api/v1/riskmaps", json=RISKMAP, headers=bearer()).status_code == 503
    job = jobs.get(job_id)
    assert job.state is JobState.FAILED and "unreachable" in job.error["reason"]
    client.app.dependency_overrides.clear()
    r = client.post("/api/v1/riskmaps", json=RISKMAP, headers=bearer())
    assert r.status_code == 202 and r.json()["id"] == job_id and jobs.get(job_id).state is JobState.QUEUED
