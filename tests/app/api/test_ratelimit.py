"""Per-token rate limit of the mutating routes (:mod:`app.api.ratelimit`) on the real Redis of the tests:
429 with ``Retry-After`` and the one error body over the burst, per token, shared by replicas, reads and
refused tokens not counted, fail open when Redis is down."""

from __future__ import annotations

import logging
import time
import uuid

import pytest
import redis
from fastapi.routing import APIRoute
from fastapi.testclient import TestClient

from app.api.auth import Role, hash_token, issue_token
from app.api.main import ROUTERS, create_app
from app.api.ratelimit import KEY_PREFIX, MUTATING
from app.settings import RedisSettings
from tests.app.api.conftest import bearer, offline_settings

BURST = 3
PER_MIN = 60  # one token a second: Retry-After is 1 s


def _settings(tmp_path, redis_url: str, token: str, per_min: int = PER_MIN):
    s = offline_settings(tmp_path)
    s.redis = RedisSettings(url=redis_url)
    s.bootstrap_token = token
    s.api.rate_burst, s.api.rate_per_min = BURST, per_min
    return s


@pytest.fixture
def token() -> str:
    return f"cn_ratelimit-{uuid.uuid4().hex}"  # a bucket of its own in the shared test Redis


@pytest.fixture
def limited(tmp_path, redis_url, token):
    with TestClient(create_app(_settings(tmp_path, redis_url, token))) as c:
        yield c


@pytest.fixture
def slow_refill(tmp_path, redis_url, token):
    """One token a minute: the bucket stays empty however slowly the machine runs the test."""
    with TestClient(create_app(_settings(tmp_path, redis_url, token, per_min=1))) as c:
        yield c


def _mutate(client: TestClient, token: str):
    return client.post("/api/v1/tokens", json={"name": "kiosk", "role": "viewer"}, headers=bearer(token))


def test_over_the_burst_is_429_with_retry_after_and_the_error_body(limited, token):
    for _ in range(BURST):
        assert _mutate(limited, token).status_code == 201
    r = _mutate(limited, token)
    assert r.status_code == 429, r.text
    retry_after = r.headers["Retry-After"]
    assert retry_after.isdigit() and int(retry_after) >= 1
    err = r.json()["error"]
    assert set(err) == {"code", "field", "reason", "message"}
    assert err["code"] == "rate_limited" and err["field"] is None and "try again" in err["message"]
    assert token not in r.text


def test_another_token_and_reads_are_not_affected(limited, token):
    other = issue_token(limited.app.state.store, "second operator", Role.OPERATOR)[0]
    while _mutate(limited, token).status_code != 429:
        pass
    assert _mutate(limited, other).status_code == 201
    for _ in range(BURST + 3):
        assert limited.get("/api/v1/tokens", headers=bearer(token)).status_code == 200


def test_after_retry_after_a_request_passes(limited, token):
    while (r := _mutate(limited, token)).status_code != 429:
        pass
    time.sleep(int(r.headers["Retry-After"]))
    assert _mutate(limited, token).status_code == 201
    assert _mutate(limited, token).status_code == 429  # one token came back, not the whole bucket


def test_a_missing_or_bad_token_is_still_401_and_fills_no_bucket(limited, token, redis_url):
    for _ in range(BURST + 2):
        assert limited.post("/api/v1/tokens", json={"name": "x", "role": "viewer"}).status_code == 401
        assert _mutate(limited, "cn_not-a-token").status_code == 401
    assert not redis.Redis.from_url(redis_url).exists(KEY_PREFIX + hash_token("cn_not-a-token"))
    assert _mutate(limited, token).status_code == 201


def test_the_bucket_is_keyed_by_the_token_hash_and_expires(limited, token, redis_url):
    assert _mutate(limited, token).status_code == 201
    r = redis.Redis.from_url(redis_url)
    key = KEY_PREFIX + hash_token(token)
    assert r.exists(key) and 0 < r.pttl(key) <= (BURST / (PER_MIN / 60) + 1) * 1000
    assert not [k for k in r.scan_iter(match=f"{KEY_PREFIX}*") if token.encode() in k]


def test_two_api_replicas_on_one_redis_share_the_budget(tmp_path, redis_url, token):
    a = create_app(_settings(tmp_path / "a", redis_url, token))
    b = create_app(_settings(tmp_path / "b", redis_url, token))
    with TestClient(a) as ca, TestClient(b) as cb:
        assert [_mutate(c, token).status_code for c in (ca, cb, ca)] == [201, 201, 201]
        assert _mutate(cb, token).status_code == 429
        assert _mutate(ca, token).status_code == 429


def test_redis_down_fails_open_with_one_warning(tmp_path, caplog):
    settings = offline_settings(tmp_path)  # Redis on 127.0.0.1:1: nothing answers
    settings.api.rate_burst = 1
    caplog.set_level(logging.WARNING, logger="app.api.ratelimit")
    with TestClient(create_app(settings)) as c:
        t0 = time.monotonic()
        codes = [_mutate(c, settings.bootstrap_token).status_code for _ in range(5)]
        assert time.monotonic() - t0 < 5
    assert codes == [201] * 5
    warnings = [r for r in caplog.records if r.name == "app.api.ratelimit"]
    assert len(warnings) == 1 and "fail open" in warnings[0].getMessage()


def test_every_mutating_api_route_is_counted():
    """The limit is taken in ``current_principal``: every mutating route under /api/v1 depends on it (a new
    route cannot forget)."""

    def depends_on_auth(dependant) -> bool:
        stack = [dependant]
        while stack:
            d = stack.pop()
            if getattr(d.call, "__name__", "") == "current_principal":
                return True
            stack.extend(d.dependencies)
        return False

    routes = [r for router in ROUTERS for r in router.routes if isinstance(r, APIRoute)]
    mutating = [r for r in routes if r.methods & MUTATING and r.path.startswith("/api/v1/")]
    assert len(mutating) >= 11
    assert [f"{r.methods} {r.path}" for r in mutating if not depends_on_auth(r.dependant)] == []


def test_stops_are_never_refused_for_the_rate(slow_refill, token):
    """A guide holding a drive button can empty the bucket: the stop and the abort must still get through
    (the robot is unknown here, so the answer is 404, never 429), and the OpenAPI does not promise a 429."""
    limited = slow_refill
    while _mutate(limited, token).status_code != 429:
        pass
    for path in ("/api/v1/robots/robot-x/stop", "/api/v1/virgil/sessions/robot-x/stop",
                 "/api/v1/missions/m-x/abort"):
        r = limited.post(path, headers=bearer(token))
        assert r.status_code != 429, (path, r.text)
    assert limited.post("/api/v1/robots/robot-x/goal", json={"x_m": 1, "y_m": 1},
                        headers=bearer(token)).status_code == 429
    paths = limited.get("/openapi.json").json()["paths"]
    assert "429" not in paths["/api/v1/robots/{robot_id}/stop"]["post"]["responses"]
    assert "429" not in paths["/api/v1/missions/{mission_id}/abort"]["post"]["responses"]
    assert "429" in paths["/api/v1/robots/{robot_id}/goal"]["post"]["responses"]
