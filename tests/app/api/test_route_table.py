"""No route can forget auth: every route of the app's route table (``app.routes``, walked into the included
routers) is called, with path parameters built from the route's own signature.

* every HTTP route under ``/api/v1`` (and every other authenticated one, ``/metrics``) answers 401 without a
  token and with an unknown token, unless it is in :data:`PUBLIC` with its reason;
* every mutating one (POST/PUT/PATCH/DELETE) answers 403 to a viewer token;
* every WebSocket route is closed with 4401 without a token (and with an unknown one).

A route added tomorrow is in the walk without anyone listing it.
"""

from __future__ import annotations

import re

import pytest
from fastapi import APIRouter
from fastapi.routing import APIRoute, APIWebSocketRoute
from starlette.routing import BaseRoute
from starlette.websockets import WebSocketDisconnect

from app.api.deps import WS_UNAUTHORIZED, Reader
from app.api.ratelimit import MUTATING
from tests.app.api.conftest import bearer

#: routes answered without a token, each with the reason; everything else under /api/v1 needs one
PUBLIC = {
    ("GET", "/health"): "the load balancer's and `cloudnav up`'s probe: it names no agent, only up/down",
    ("GET", "/openapi.json"): "the API's description (no data)",
    ("GET", "/docs"): "Swagger UI, vendored (no data)",
    ("GET", "/"): "a redirect to the dashboard page",
}

#: values tried for a path parameter, in order: the first that its declared pattern accepts
CANDIDATE_IDS = ("test-1", "g4s_office", "1")


def _flat(routes: list[BaseRoute]) -> list[BaseRoute]:
    """The route table with every included router opened (FastAPI ≥ 0.16x keeps them as branches)."""
    out: list[BaseRoute] = []
    for route in routes:
        inner = getattr(route, "original_router", None)
        out.extend(_flat(inner.routes) if inner is not None else [route])
    return out


def _value(param) -> str:
    patterns = [m.pattern for m in getattr(param.field_info, "metadata", []) if getattr(m, "pattern", None)]
    if param.field_info.annotation is int:
        return "1"
    for candidate in CANDIDATE_IDS:
        if all(re.fullmatch(p.strip("^$"), candidate) for p in patterns):
            return candidate
    raise AssertionError(f"no candidate id matches {param.name}'s patterns {patterns}: add one to "
                         "CANDIDATE_IDS")


def _url(route: APIRoute | APIWebSocketRoute) -> str:
    values = {p.name: _value(p) for p in route.dependant.path_params}
    return re.sub(r"\{(\w+)(?::\w+)?\}", lambda m: values[m.group(1)], route.path)


def _http_routes(app) -> list[tuple[str, APIRoute]]:
    return [(m, r) for r in _flat(app.routes) if isinstance(r, APIRoute) for m in sorted(r.methods)]


def _ws_routes(app) -> list[APIWebSocketRoute]:
    return [r for r in _flat(app.routes) if isinstance(r, APIWebSocketRoute)]


def test_the_walk_sees_the_whole_table(app):
    paths = {r.path for _, r in _http_routes(app)}
    assert len(_http_routes(app)) >= 40
    assert {"/api/v1/vehicles/{vehicle_id}/commands", "/api/v1/maps/{map_id:path}", "/metrics"} <= paths
    assert {r.path for r in _ws_routes(app)} >= {"/api/v1/fleet", "/api/v1/missions/{mission_id}"}
    assert set(PUBLIC) <= {(m, r.path) for m, r in _http_routes(app)} | {("GET", "/openapi.json")}


def _missing_401(client) -> list[str]:
    problems = []
    for method, route in _http_routes(client.app):
        url = _url(route)
        if (method, route.path) in PUBLIC:
            r = client.request(method, url)
            if r.status_code in (401, 403):
                problems.append(f"{method} {url}: listed as public but answers {r.status_code}")
            continue
        for headers, who in (({}, "no token"), (bearer("cn_not-a-token"), "an unknown token")):
            r = client.request(method, url, headers=headers)
            if r.status_code != 401:
                problems.append(f"{method} {url} with {who}: {r.status_code} (expected 401)")
            elif r.json()["error"]["code"] != "unauthorized" or r.headers.get("WWW-Authenticate") != "Bearer":
                problems.append(f"{method} {url} with {who}: 401 without the error body or WWW-Authenticate")
    return problems


def _missing_403(client) -> list[str]:
    problems = []
    for method, route in _http_routes(client.app):
        if method not in MUTATING or (method, route.path) in PUBLIC:
            continue
        url = _url(route)
        r = client.request(method, url, headers=bearer(client.viewer))
        if r.status_code != 403 or r.json()["error"]["code"] != "forbidden":
            problems.append(f"{method} {url} as viewer: {r.status_code} {r.text[:120]}")
    return problems


def test_every_route_but_the_public_ones_answers_401_without_a_token(client):
    problems = _missing_401(client)
    assert not problems, "\n".join(problems)


def test_every_mutating_route_answers_403_to_a_viewer(client):
    assert sum(m in MUTATING for m, _ in _http_routes(client.app)) >= 15
    problems = _missing_403(client)
    assert not problems, "\n".join(problems)


def test_the_walk_catches_a_route_that_forgets_auth(client):
    """A route added without ``Reader``/``Commander`` (here on a throw-away router) is reported."""
    router = APIRouter(prefix="/api/v1")

    @router.post("/forgotten/{thing_id}")
    def forgotten(thing_id: str) -> dict[str, str]:
        return {"id": thing_id}

    @router.post("/read-role-only")
    def reader_only(_: Reader) -> dict[str, str]:
        return {}

    client.app.include_router(router)
    assert _missing_401(client) == [
        "POST /api/v1/forgotten/test-1 with no token: 200 (expected 401)",
        "POST /api/v1/forgotten/test-1 with an unknown token: 200 (expected 401)",
    ]
    assert [p.split(" as viewer")[0] for p in _missing_403(client)] == [
        "POST /api/v1/forgotten/test-1", "POST /api/v1/read-role-only"]


@pytest.mark.parametrize("token", [None, "cn_not-a-token"], ids=["no token", "unknown token"])
def test_every_websocket_route_refuses_without_a_valid_token(client, token):
    problems = []
    for route in _ws_routes(client.app):
        url = _url(route) + (f"?token={token}" if token else "")
        try:
            with client.websocket_connect(url) as ws:
                ws.receive_json()
            problems.append(f"WS {url}: sent data")
        except WebSocketDisconnect as exc:
            if exc.code != WS_UNAUTHORIZED:
                problems.append(f"WS {url}: closed with {exc.code} (expected {WS_UNAUTHORIZED})")
    assert not problems, "\n".join(problems)
