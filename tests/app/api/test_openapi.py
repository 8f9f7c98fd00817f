"""The OpenAPI document tells a client everything: every operation has a 2xx schema (or a declared non-JSON
media type), the 401/403/422 it can answer, and every error answer has the one error body as its schema."""

from __future__ import annotations

from fastapi.routing import APIRoute

from app.api.auth import Role
from app.api.main import ROUTERS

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
