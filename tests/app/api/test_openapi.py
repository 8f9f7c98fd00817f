"""The OpenAPI document tells a client everything: every operation has a 2xx schema (or a declared non-JSON
media type), the 401/403/422 it can answer, and every error answer has the one error body as its schema."""

from __future__ import annotations

from fastapi.routing import APIRoute

from app.api.auth import Role
from app.api.main import ROUTERS
from app.api.ratelimit import NEVER_LIMITED

ERROR_REF = "#/components/schemas/ErrorPublic"
ALL_ROLES = frozenset(Role)


def _roles_required(dependant) -> list[frozenset]:
    """The role sets of the role checks (``deps.require``) a route depends on, at any depth."""
    out, stack = [], [dependant]
    while stack:
        d = stack.pop()
        roles = getattr(d.call, "roles", None)
        if roles is not None:
            out.append(frozenset(roles))
        stack.extend(d.dependencies)
    return out


def _routes() -> dict[tuple[str, str], APIRoute]:
    routes = [r for router in ROUTERS for r in router.routes if isinstance(r, APIRoute)]
    return {(m.lower(), r.path_format): r for r in routes for m in r.methods}


def _operations(app):
    for path, ops in app.openapi()["paths"].items():
        for method, op in ops.items():
            yield method, path, op


def test_every_operation_declares_its_answers(app):
    routes = _routes()
    problems = []
    ops = list(_operations(app))
    assert len(ops) >= 30
    for method, path, op in ops:
        where = f"{method.upper()} {path}"
        responses = op["responses"]
        ok = {s: r for s, r in responses.items() if s.startswith("2")}
        if not ok:
            problems.append(f"{where}: no 2xx response")
        for status, resp in ok.items():
            content = resp.get("content", {})
            if status == "204":
                continue
            if not content:
                problems.append(f"{where}: {status} declares no content")
            for media, spec in content.items():
                if media == "application/json" and not spec.get("schema"):
                    problems.append(f"{where}: {status} JSON without a schema")
        route = routes[(method, path)]
        if any(dep.call.__name__ == "current_principal" for dep in _walk(route.dependant)):
            if "401" not in responses:
                problems.append(f"{where}: authenticated but no 401")
            restricted = any(roles != ALL_ROLES for roles in _roles_required(route.dependant))
            if restricted and "403" not in responses:
                problems.append(f"{where}: role-restricted but no 403")
        if (op.get("parameters") or op.get("requestBody")) and "422" not in responses:
            problems.append(f"{where}: takes input but no 422")
        for status, resp in responses.items():
            if status[0] in "45" and path != "/health":
                schema = resp.get("content", {}).get("application/json", {}).get("schema", {})
                if schema.get("$ref") != ERROR_REF:
                    problems.append(f"{where}: {status} is not the error body")
    assert not problems, "\n".join(problems)


def _walk(dependant):
    stack = list(dependant.dependencies)
    while stack:
        d = stack.pop()
        yield d
        stack.extend(d.dependencies)


def test_the_pngs_are_images_and_fastapi_s_default_422_is_gone(app):
    doc = app.openapi()
    for path in ("/api/v1/plans/{plan_id}/riskmap.png", "/api/v1/maps/{map_id}/image.png"):
        content = doc["paths"][path]["get"]["responses"]["200"]["content"]
        assert list(content) == ["image/png"], (path, content)
    assert "HTTPValidationError" not in doc["components"]["schemas"]
    assert "ValidationError" not in doc["components"]["schemas"]


def test_bodies_are_typed_unions_a_client_can_generate(app):
    schemas = app.openapi()["components"]["schemas"]
    population = schemas["SourcesCreate"]["properties"]["population"]
    assert population["discriminator"]["propertyName"] == "kind"
    assert "density_ppl_per_m2" in schemas["UniformPopulation"]["required"]
    assert "altitude_m" in schemas["TakeoffParams"]["required"]
    assert "params" in schemas["UavTakeoff"]["required"]


#: the routes that hand a job to the workers (``BrokerDep``, or the Coordination Manager's queue): 503
#: ``broker_unavailable`` with ``Retry-After`` when the queue cannot take it
JOB_ROUTES = {("post", "/api/v1/plans"), ("post", "/api/v1/plans/{plan_id}/repair"),
              ("post", "/api/v1/riskmaps"), ("put", "/api/v1/riskmaps/{job_id}/population"),
              ("post", "/api/v1/missions")}


def _named(dependant, name: str) -> bool:
    return getattr(dependant.call, "__name__", None) == name


def _error_with_retry_after(resp: dict, required: bool) -> list[str]:
    out = []
    if resp.get("content", {}).get("application/json", {}).get("schema", {}).get("$ref") != ERROR_REF:
        out.append("not the error body")
    header = resp.get("headers", {}).get("Retry-After")
    if header is None:
        out.append("no Retry-After header")
    elif header["schema"].get("type") != "integer" or bool(header.get("required")) != required:
        out.append(f"Retry-After declared as {header}")
    return out


def test_rate_limit_body_limit_and_broker_outage_are_declared_where_they_apply(app):
    routes = _routes()
    problems = []
    for method, path, op in _operations(app):
        where, responses = f"{method.upper()} {path}", op["responses"]
        route = routes[(method, path)]
        authenticated = any(_named(d, "current_principal") for d in _walk(route.dependant))
        stop = NEVER_LIMITED.match(path) is not None  # stops are never refused for the rate
        if stop and "429" in responses:
            problems.append(f"{where}: a stop, never rate-limited, but declares 429")
        if method in ("post", "put", "patch", "delete") and path.startswith("/api/v1/") and authenticated \
                and not stop:
            if "429" not in responses:
                problems.append(f"{where}: rate-limited but no 429")
            else:
                problems += [f"{where}: 429 {p}" for p in _error_with_retry_after(responses["429"], True)]
        if "requestBody" in op:
            schema = responses.get("413", {}).get("content", {}).get("application/json", {}).get("schema", {})
            if schema.get("$ref") != ERROR_REF:
                problems.append(f"{where}: takes a body but no 413 with the error body")
        elif "413" in responses:
            problems.append(f"{where}: 413 declared but no body")
        if method == "get" and "429" in responses:
            problems.append(f"{where}: a read is not rate-limited, yet 429 is declared")
        uses_broker = any(_named(d, "get_broker") for d in _walk(route.dependant))
        if (method, path) in JOB_ROUTES or (uses_broker and method != "get"):
            if "503" not in responses:
                problems.append(f"{where}: hands a job to the workers but no 503")
            else:
                problems += [f"{where}: 503 {p}" for p in _error_with_retry_after(responses["503"], False)]
    assert not problems, "\n".join(problems)


def test_the_429_and_503_answers_carry_the_declared_retry_after(client):
    """What is declared is what is answered (the answers themselves: test_ratelimit, test_broker_outage)."""
    from app.api.deps import BrokerUnavailable
    from app.api.errors import http_error_response
    from app.api.ratelimit import RateLimited

    for exc in (RateLimited(7, 120, 30), BrokerUnavailable("ConnectionError")):
        r = http_error_response(exc)
        assert int(r.headers["Retry-After"]) >= 1
