"""One error body for every error (app/api/errors.py): the domain-error table is complete, the handlers make
the one shape, every JSON-body route answers a bad body with it naming the field, nothing is echoed back."""

from __future__ import annotations

import importlib
import inspect

import pytest
from fastapi.testclient import TestClient

from app.api.errors import DOMAIN_ERRORS, domain_error
from app.api.main import create_app
from app.navigation.exceptions import OutsideMap
from app.navigator.maps.exceptions import InvalidJobRequest
from app.navigator.uav.exceptions import ForbiddenEndpoint
from tests.app.api.conftest import OPERATOR, bearer, offline_settings

DOMAIN_MODULES = [
    "app.navigator.maps.exceptions",
    "app.navigator.uav.exceptions",
    "app.navigation.exceptions",
    "app.riskmap.exceptions",
    "app.navigator.maps.formats.exceptions",
    "app.navigator.robots.maps",
    "app.fleet.pki",
]
KEYS = {"code", "field", "reason", "message"}


def assert_error_shape(r, status: int | None = None, field: str | None = ...) -> dict:
    """The one error body: exactly ``{"error": {code, field, reason, message}}`` (strings, field or null)."""
    if status is not None:
        assert r.status_code == status, r.text
    assert 400 <= r.status_code < 600
    body = r.json()
    assert set(body) == {"error"}, body
    err = body["error"]
    assert set(err) == KEYS, err
    assert isinstance(err["code"], str) and err["code"]
    assert isinstance(err["reason"], str) and err["reason"]
    assert isinstance(err["message"], str) and err["message"]
    assert err["field"] is None or isinstance(err["field"], str)
    if field is not ...:
        assert err["field"] == field, err
    return err


def test_every_domain_exception_has_a_status_and_a_code():
    missing = []
    for name in DOMAIN_MODULES:
        module = importlib.import_module(name)
        for obj in vars(module).values():
            ours = inspect.isclass(obj) and issubclass(obj, Exception) and obj.__module__ == name
            if ours and obj not in DOMAIN_ERRORS:
                missing.append(f"{name}.{obj.__name__}")
    assert not missing, f"not in DOMAIN_ERRORS: {missing}"
    assert all(400 <= status < 600 for status, _ in DOMAIN_ERRORS.values())


def test_domain_errors_keep_field_reason_and_code():
    assert domain_error(InvalidJobRequest("sources.population.dataset", "unknown dataset 'x'")) == (
        422, "invalid_riskmap_request", "sources.population.dataset", "unknown dataset 'x'",
        "sources.population.dataset: unknown dataset 'x'")
    status, code, field, reason, _ = domain_error(ForbiddenEndpoint("goal", (3, 4)))
    assert (status, code, field) == (422, "goal_forbidden", "goal") and "forbidden cell (3, 4)" in reason
    status, code, field, _, _ = domain_error(OutsideMap("start", (-1, 2), (10, 10)))
    assert (status, code, field) == (422, "outside_map", "start")


def test_401_keeps_www_authenticate_and_403_names_the_role(client):
    r = client.get("/api/v1/vehicles")
    err = assert_error_shape(r, 401, field=None)
    assert err["code"] == "unauthorized" and "missing bearer token" in err["message"]
    assert r.headers["www-authenticate"] == "Bearer"
    err = assert_error_shape(client.get("/api/v1/vehicles", headers=bearer("cn_wrong")), 401)
    assert "invalid" in err["message"]
    # a token in the query string is read on WebSockets only
    assert client.get(f"/api/v1/vehicles?token={OPERATOR}").status_code == 401
    r = client.post("/api/v1/vehicles/u1/commands", json={"name": "arm"}, headers=bearer(client.viewer))
    err = assert_error_shape(r, 403)
    assert err["message"] == "role 'viewer' may not command vehicles: needs operator"


def test_404_405_and_409_have_the_one_shape(client):
    err = assert_error_shape(client.get("/api/v1/vehicles/ghost", headers=bearer()), 404)
    assert (err["code"], err["message"]) == ("vehicle_not_found", "no vehicle with id 'ghost'")
    assert assert_error_shape(client.get("/api/v1/nowhere"), 404)["code"] == "not_found"
    assert assert_error_shape(client.delete("/api/v1/vehicles"), 405)["code"] == "method_not_allowed"
    err = assert_error_shape(client.get("/api/v1/riskmaps/nope", headers=bearer()), 404)
    assert err["code"] == "riskmap_not_found"
    err = assert_error_shape(client.get("/api/v1/maps/no_such_map", headers=bearer()), 404)
    assert err["code"] == "robot_map_not_found"
    r = client.put("/api/v1/riskmaps/nope/population", json={"kind": "uniform", "density_ppl_per_m2": 0.1},
                   headers=bearer())
    assert_error_shape(r, 404)


def test_invalid_json_is_a_422_without_a_field(client):
    headers = {**bearer(), "Content-Type": "application/json"}
    r = client.post("/api/v1/tokens", content=b'{"name": ', headers=headers)
    err = assert_error_shape(r, 422, field=None)
    assert err["code"] == "invalid_json"


def test_a_query_parameter_names_its_location(client):
    err = assert_error_shape(client.get("/api/v1/events?limit=0", headers=bearer()), 422, field="query.limit")
    assert err["code"] == "greater_than_equal"


def test_a_nan_goal_is_refused_by_the_schema(client):
    r = client.post("/api/v1/robots/r1/goal", content=b'{"x_m": NaN, "y_m": 1.0}',
                    headers={**bearer(), "Content-Type": "application/json"})
    assert assert_error_shape(r, 422, field="x_m")["code"] == "finite_number"


# ------------------------------------------------------------------------- every JSON-body route
# (method, path) -> bad bodies with the field the answer must name: a wrong type, a missing required field,
# an unknown discriminator or enum value. A new route with a JSON body must be added here.
RISKMAP = {"area": {"bbox": [9.185, 45.461, 9.195, 45.468]}, "aircraft": "phantom4"}
LL = {"lat_deg": 45.46, "lon_deg": 9.19}
BAD_BODIES = {
    ("POST", "/api/v1/tokens"): [
        ({"name": 5, "role": "viewer"}, "name"),
        ({"role": "viewer"}, "name"),
        ({"name": "kiosk", "role": "pilot"}, "role"),
        ({"name": "kiosk", "role": "viewer", "extra": 1}, "extra"),
    ],
    ("POST", "/api/v1/vehicles/{vehicle_id}/commands"): [
        ({"name": "takeoff", "params": {"altitude_m": "high"}}, "params.altitude_m"),
        ({"name": "takeoff", "params": {"altitude_m": 501}}, "params.altitude_m"),
        ({"name": "takeoff"}, "params"),
        ({"name": "fly"}, "name"),
        ({"params": {}}, "name"),
        ({"name": "arm", "timeout_s": 0}, "timeout_s"),
        ({"name": "arm", "params": {"altitude_m": 3}}, "params.altitude_m"),
    ],
    ("POST", "/api/v1/robots/{robot_id}/commands"): [
        ({"name": "velocity", "params": {"v_mps": 0.1}}, "params.w_radps"),
        ({"name": "goto", "params": {"x_m": "left", "y_m": 1}}, "params.x_m"),
        ({"name": "patrol", "params": {"waypoints": [[1, 2], [3]]}}, "params.waypoints[1]"),
        ({"name": "dock", "params": {"x_m": 1}}, "params"),
        ({"name": "jump"}, "name"),
    ],
    ("POST", "/api/v1/riskmaps"): [
        ({**RISKMAP, "cell_size_m": "big"}, "cell_size_m"),
        ({"aircraft": "phantom4"}, "area"),
        ({**RISKMAP, "aircraft": 5}, "aircraft"),
        ({**RISKMAP, "sources": {"population": {"kind": "mars"}}}, "sources.population.kind"),
        ({**RISKMAP, "sources": {"population": {"kind": "uniform"}}},
         "sources.population.density_ppl_per_m2"),
        ({**RISKMAP, "sources": {"no_fly": [{"kind": "demo"}]}}, "sources.no_fly[0].dataset"),
        ({**RISKMAP, "sources": {"no_fly": [{"kind": "moon"}]}}, "sources.no_fly[0].kind"),
        ({**RISKMAP, "params": {"n_samples": 5}}, "params.n_samples"),
    ],
    ("PUT", "/api/v1/riskmaps/{job_id}/population"): [
        ({"kind": "uniform"}, "density_ppl_per_m2"),
        ({"kind": "uniform", "density_ppl_per_m2": "many"}, "density_ppl_per_m2"),
        ({"kind": "mars"}, "kind"),
        ({"dataset": "milan_istat2021"}, "kind"),
    ],
    ("POST", "/api/v1/plans"): [
        ({"map_version": "v1", "goal": LL}, "start"),
        ({"map_version": "v1", "start": {"lat_deg": "north", "lon_deg": 9}, "goal": LL}, "start.lat_deg"),
        ({"map_version": "v1", "start": LL, "goal": LL, "altitude_m": 0}, "altitude_m"),
    ],
    ("POST", "/api/v1/missions"): [
        ({"goal": LL}, "vehicle_id"),
        ({"vehicle_id": "uav-1", "goal": {"lat_deg": 91, "lon_deg": 0}}, "goal.lat_deg"),
        ({"vehicle_id": "uav-1", "goal": LL, "altitude_m": -5}, "altitude_m"),
        ({"vehicle_id": "../etc", "goal": LL}, "vehicle_id"),
        ({"vehicle_id": "uav-1", "goal": LL, "wings": 2}, "wings"),
    ],
    ("POST", "/api/v1/plans/{plan_id}/repair"): [
        ({"map_version": "v2"}, "position"),
        ({"map_version": "v2", "position": {"lat_deg": 91, "lon_deg": 0}}, "position.lat_deg"),
        ({"map_version": 7, "position": LL}, "map_version"),
    ],
    ("POST", "/api/v1/agents/{agent_id}/enrol"): [
        ({"kind": "boat"}, "kind"),
        ({}, "kind"),
        ({"kind": "uav", "validity_days": "long"}, "validity_days"),
    ],
    ("POST", "/api/v1/robots/{robot_id}/goal"): [
        ({"x_m": "a", "y_m": 0}, "x_m"),
        ({"y_m": 0}, "x_m"),
        ({"x_m": 0, "y_m": 0, "planner": "teleport"}, "planner"),
    ],
    ("POST", "/api/v1/virgil/sessions/{robot_id}/goal"): [
        ({"stop_id": ""}, "stop_id"),
        ({"x_m": "a", "y_m": 0}, "x_m"),
        ({"stop_id": "hall_east", "theta_rad": "north"}, "theta_rad"),
    ],
    ("POST", "/api/v1/virgil/sessions/{robot_id}/teleop"): [
        ({}, "v_mps"),
        ({"v_mps": 2.0}, "v_mps"),
        ({"v_mps": 0.1, "duration_s": 60}, "duration_s"),
    ],
    ("POST", "/api/v1/virgil/sessions/{robot_id}/initial-pose"): [({"y_m": 0}, "x_m")],
    ("POST", "/api/v1/virgil/sessions/{robot_id}/camera"): [({"pan_rad": 4.0}, "pan_rad")],
    ("POST", "/api/v1/virgil/sessions/{robot_id}/screen"): [({}, "media_id"), ({"media_id": 3}, "media_id")],
    ("POST", "/api/v1/courier/visits"): [
        ({"receiver_id": "bruno-ferri"}, "visitor_name"),
        ({"visitor_name": "Ada", "receiver_id": "bruno-ferri", "alone": "maybe"}, "alone"),
        ({"visitor_name": "Ada", "receiver_id": "bruno-ferri", "badge": 1}, "badge"),
    ],
}


def _json_body_routes(app) -> set[tuple[str, str]]:
    paths = app.openapi()["paths"]
    return {(method.upper(), path) for path, ops in paths.items() for method, op in ops.items()
            if "application/json" in op.get("requestBody", {}).get("content", {})}


def test_the_table_covers_every_route_that_takes_a_json_body(app):
    assert _json_body_routes(app) == set(BAD_BODIES)


@pytest.mark.parametrize(
    ("method", "path", "body", "field"),
    [(m, p, b, f) for (m, p), cases in BAD_BODIES.items() for b, f in cases],
)
def test_a_bad_body_gets_the_one_error_shape_naming_the_field(client, method, path, body, field):
    url = path.format(vehicle_id="u1", robot_id="r1", job_id="j1", plan_id="p1", agent_id="x1")
    r = client.request(method, url, json=body, headers=bearer())
    err = assert_error_shape(r, 422, field=field)
    assert field in err["message"]


def test_a_wrong_top_level_type_has_no_field(client):
    r = client.post("/api/v1/riskmaps", json=["not", "an", "object"], headers=bearer())
    assert assert_error_shape(r, 422, field=None)["code"] == "model_attributes_type"


def test_a_900_kib_string_is_not_echoed_back(client):
    huge = "x" * (900 * 1024)  # under the 1 MiB body limit (over it: 413, tests/app/api/test_middleware.py)
    for method, url, body in [
        ("POST", "/api/v1/riskmaps", {**RISKMAP, "label": huge}),
        ("POST", "/api/v1/tokens", {"name": huge, "role": "viewer"}),
        ("POST", "/api/v1/vehicles/u1/commands", {"name": huge}),
    ]:
        r = client.request(method, url, json=body, headers=bearer())
        assert_error_shape(r, 422)
        assert len(r.content) < 10_000, (url, len(r.content))
        assert "xxxxxxxxxx" not in r.text


def test_an_unexpected_error_is_a_500_with_the_one_shape_and_no_detail(tmp_path):
    app = create_app(offline_settings(tmp_path))

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("secret internals")

    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/boom")
    err = assert_error_shape(r, 500, field=None)
    assert err["code"] == "internal_error" and "secret" not in r.text
