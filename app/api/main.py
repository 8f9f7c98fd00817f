"""The FastAPI application: ``create_app(settings)`` (no import-time singleton).

One way for each concern: the routers are the explicit list :data:`ROUTERS`; what a capability needs at
start (robot navigation subscribes to the bus) is its router's ``lifespan``, run after the app's own (FastAPI
merges them at ``include_router``); every error body comes from :data:`app.api.errors.EXCEPTION_HANDLERS`;
``/docs`` is Swagger UI from ``web/static/vendor/swagger-ui`` (no CDN, no inline script: it starts from
``web/static/swagger-init.js``), and ReDoc is off; :mod:`app.api.middleware` adds the body limit and the
security headers (the Content-Security-Policy) to every response.

The statuses that come from the app's own mechanisms rather than from a route are declared by the app on
every route they apply to (:func:`declare_app_errors`, when the OpenAPI document is built): 429
``rate_limited`` with ``Retry-After`` on every authenticated mutating route under ``/api/v1``
(:mod:`app.api.ratelimit`), 413 on every route that takes a body (:class:`~app.api.middleware.BodyLimit`).
A route declares its own (``error_responses``), such as 503 ``broker_unavailable`` with ``Retry-After`` on
the routes that hand jobs to the workers.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator, Iterator, Sequence
from contextlib import asynccontextmanager
from html import escape
from typing import Any

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, RedirectResponse
from fastapi.routing import APIRoute
from fastapi.staticfiles import StaticFiles
from starlette.routing import BaseRoute

from app.api.auth import Role, hash_token, issue_token
from app.api.deps import current_principal
from app.api.errors import EXCEPTION_HANDLERS, openapi_error_responses
from app.api.metrics import Metrics
from app.api.middleware import BodyLimit, SecurityHeaders
from app.api.ratelimit import counts
from app.api.routes import (
    agents,
    camera,
    courier,
    fleet,
    missions,
    plans,
    riskmaps,
    robot_nav,
    system,
    virgil,
)
from app.fleet.service import FleetService
from app.resources import web_dir
from app.settings import Settings
from app.store import Store
from workers.celery_app import create_celery

log = logging.getLogger(__name__)

BOOTSTRAP_NAME = "bootstrap operator"

#: The pages served by the API, one folder of ``web/`` each (shared assets under ``/static``).
PAGES = ("dashboard", "riskmap", "plans", "robots", "missions", "virgil", "courier")

#: Every router of the API, in the order of the OpenAPI document.
ROUTERS = (system.router, fleet.router, agents.router, riskmaps.router, plans.router, missions.router,
           robot_nav.router, camera.router, courier.router, virgil.router)

#: Swagger UI's assets, served by the ``/static`` mount (``web/static/vendor/swagger-ui``, with its licence).
SWAGGER_UI = "/static/vendor/swagger-ui"

#: ``/docs``: Swagger UI with no inline script (the Content-Security-Policy forbids it): its start is the file
#: ``web/static/swagger-init.js``, which reads the OpenAPI document's address from ``data-openapi-url``.
DOCS_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1.0">
<link type="text/css" rel="stylesheet" href="{assets}/swagger-ui.css">
<link rel="icon" href="{assets}/favicon-32x32.png">
<title>{title}</title>
</head>
<body>
<div id="swagger-ui" data-openapi-url="{openapi_url}"></div>
<script src="{assets}/swagger-ui-bundle.js"></script>
<script src="/static/swagger-init.js"></script>
</body>
</html>
"""


def api_routes(routes: Sequence[BaseRoute]) -> Iterator[APIRoute]:
    """Every :class:`APIRoute` of a route table, the included routers opened (FastAPI keeps them as
    branches of ``app.routes``)."""
    for route in routes:
        inner = getattr(route, "original_router", None)
        if inner is not None:
            yield from api_routes(inner.routes)
        elif isinstance(route, APIRoute):
            yield route


def _authenticated(route: APIRoute) -> bool:
    stack = list(route.dependant.dependencies)
    while stack:
        d = stack.pop()
        if d.call is current_principal:
            return True
        stack.extend(d.dependencies)
    return False


def declare_app_errors(doc: dict[str, Any], routes: Sequence[BaseRoute]) -> dict[str, Any]:
    """Add to ``doc`` (in place) the statuses the app answers on routes that do not raise them themselves:
    429 (``Retry-After``) on every authenticated POST/PUT/PATCH/DELETE under ``/api/v1`` but the stops
    (counted by the rate limit in :func:`app.api.deps.current_principal`, see
    :func:`app.api.ratelimit.counts`), 413 on every route that takes a body."""
    too_many, too_large = openapi_error_responses(429), openapi_error_responses(413)
    for route in api_routes(routes):
        if not route.include_in_schema:
            continue
        for method in route.methods:
            op = doc.get("paths", {}).get(route.path_format, {}).get(method.lower())
            if op is None:
                continue
            responses = op.setdefault("responses", {})
            if counts(method, route.path_format) and _authenticated(route):
                for status, entry in too_many.items():
                    responses.setdefault(status, entry)
            if route.body_field is not None:
                for status, entry in too_large.items():
                    responses.setdefault(status, entry)
            op["responses"] = dict(sorted(responses.items()))
    return doc


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the API; long-lived clients (store, Zenoh, Celery) open in the lifespan and close there."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        store = Store(settings.resolved_database_url(), timeout_s=settings.store.timeout_s)
        store.create_schema()
        token = settings.bootstrap_token
        bootstrap_row = store.find_token(hash_token(token)) if token else None
        if bootstrap_row is not None and bootstrap_row.revoked:
            # a revoked token stays revoked: re-activating it is never implicit (issue a new one instead)
            log.warning(
                "THE BOOTSTRAP TOKEN (CLOUDNAV_BOOTSTRAP_TOKEN, token id %s) IS REVOKED: it stays revoked "
                "and the API starts without it; use another operator token or set a new bootstrap token",
                bootstrap_row.token_id,
            )
        elif token and bootstrap_row is None:
            # the token printed by this `cloudnav up` replaces the one of the previous run
            for old in store.list_tokens():
                if old.name == BOOTSTRAP_NAME and not old.revoked:
                    store.revoke_token(old.token_id)
            issue_token(store, BOOTSTRAP_NAME, Role.OPERATOR, token=token)
        fleet_service = FleetService(settings, store)
        fleet_service.start()
        app.state.settings = settings
        app.state.store = store
        app.state.fleet = fleet_service
        app.state.celery = create_celery(settings)
        app.state.metrics = Metrics(fleet_service, store)
        log.info("CloudNav API ready (store %s)", store.engine.dialect.name)
        try:
            yield  # the routers' lifespans run inside this one
        finally:
            fleet_service.stop()
            store.close()
            if (quick := getattr(app.state, "quick_redis", None)) is not None:
                quick.close()  # the rate limiter's and broker's Redis client, made on first use

    app = FastAPI(
        title="CloudNav",
        version="0.1.0",
        summary="Plans and supervises navigation among people: drones over cities, robots in crowds",
        lifespan=lifespan,
        exception_handlers=EXCEPTION_HANDLERS,
        docs_url=None,
        redoc_url=None,
        swagger_ui_oauth2_redirect_url=None,
    )
    for router in ROUTERS:
        app.include_router(router)

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            app.openapi_schema = declare_app_errors(FastAPI.openapi(app), app.routes)
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    app.add_middleware(BodyLimit, max_bytes=settings.api.max_body_bytes,
                       max_upload_bytes=settings.api.max_upload_bytes)
    app.add_middleware(SecurityHeaders)  # outermost: a 413 of the body limit carries the headers too
    web = web_dir()
    for page in PAGES:
        app.mount(f"/{page}", StaticFiles(directory=web / page, html=True), name=page)
    app.mount("/static", StaticFiles(directory=web / "static"), name="static")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return HTMLResponse(DOCS_PAGE.format(
            title=escape(f"{app.title} API"), openapi_url=escape(app.openapi_url or "/openapi.json"),
            assets=SWAGGER_UI,
        ))

    @app.get("/", include_in_schema=False)
    def root() -> RedirectResponse:
        return RedirectResponse("/dashboard/")

    return app
