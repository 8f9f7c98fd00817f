"""The FastAPI application: ``create_app(settings)`` (no import-time singleton)."""

from __future__ import annotations

import importlib
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.responses import RedirectResponse
from fastapi.staticfiles import StaticFiles

from app.api.auth import Role, authenticate, issue_token
from app.api.metrics import Metrics
from app.fleet.service import FleetService
from app.resources import web_dir
from app.settings import Settings
from app.store import Store
from workers.celery_app import create_celery

log = logging.getLogger(__name__)

BOOTSTRAP_NAME = "bootstrap operator"

#: The pages served by the API, one folder of ``web/`` each (shared assets under ``/static``).
PAGES = ("dashboard", "riskmap", "plans", "robots")

# Route modules, each exposing ``router``; a capability adds its module here.
ROUTE_MODULES = ["app.api.routes.system", "app.api.routes.fleet", "app.api.routes.riskmaps"]
ROUTE_MODULES.append("app.api.routes.plans")
ROUTE_MODULES.append("app.api.routes.robot_nav")


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the API; long-lived clients (store, Zenoh, Celery) open in the lifespan and close there."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        store = Store(settings.resolved_database_url())
        store.create_schema()
        if settings.bootstrap_token and authenticate(store, settings.bootstrap_token) is None:
            # the token printed by this `cloudnav up` replaces the one of the previous run
            for old in store.list_tokens():
                if old.name == BOOTSTRAP_NAME and not old.revoked:
                    store.revoke_token(old.token_id)
            issue_token(store, BOOTSTRAP_NAME, Role.OPERATOR, token=settings.bootstrap_token)
        fleet_service = FleetService(settings, store)
        fleet_service.start()
        app.state.settings = settings
        app.state.store = store
        app.state.fleet = fleet_service
        app.state.celery = create_celery(settings)
        app.state.metrics = Metrics(fleet_service)
        for module in ROUTE_MODULES:  # a capability may subscribe to the bus at start
            hook = getattr(importlib.import_module(module), "on_startup", None)
            if hook is not None:
                hook(app)
        log.info("CloudNav API ready (store %s)", store.engine.dialect.name)
        try:
            yield
        finally:
            fleet_service.stop()
            store.close()

    app = FastAPI(
        title="CloudNav",
        version="0.1.0",
        summary="Plans and supervises navigation among people: drones over cities, robots in crowds",
        lifespan=lifespan,
    )
    for module in ROUTE_MODULES:
        app.include_router(importlib.import_module(module).router)
    web = web_dir()
    for page in PAGES:
        app.mount(f"/{page}", StaticFiles(directory=web / page, html=True), name=page)
    app.mount("/static", StaticFiles(directory=web / "static"), name="static")

    @app.get("/", include_in_schema=False)
    def root() -> RedirectResponse:
        return RedirectResponse("/dashboard/")

    return app
