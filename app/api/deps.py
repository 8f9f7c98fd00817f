"""FastAPI dependencies: settings, store, fleet, Celery, and the caller's identity (CONVENTIONS §5).

REST routes authenticate with ``Authorization: Bearer <token>`` only (401 without, 403 for a role that may
not); WebSocket routes with ``?token=`` only (browsers cannot set headers on a WebSocket): a refused stream is
accepted, then closed with 4401 (bad or missing token) or 4403 (wrong role) — see :mod:`app.api.errors`.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable
from typing import Annotated

from celery import Celery
from fastapi import Depends, HTTPException, Query, WebSocket, WebSocketException, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from app.api.auth import ADMIN_ROLES, COMMAND_ROLES, READ_ROLES, Principal, Role, authenticate
from app.fleet.service import FleetService
from app.settings import Settings
from app.store import Store

_bearer = HTTPBearer(auto_error=False, description="a CloudNav token: `Authorization: Bearer cn_...`")

WS_UNAUTHORIZED = 4401
WS_FORBIDDEN = 4403
WS_NOT_FOUND = 4404


def get_settings(conn: HTTPConnection) -> Settings:
    return conn.app.state.settings  # type: ignore[no-any-return]


def get_store(conn: HTTPConnection) -> Store:
    return conn.app.state.store  # type: ignore[no-any-return]


def get_fleet(conn: HTTPConnection) -> FleetService:
    return conn.app.state.fleet  # type: ignore[no-any-return]


def get_celery(conn: HTTPConnection) -> Celery:
    return conn.app.state.celery  # type: ignore[no-any-return]


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
FleetDep = Annotated[FleetService, Depends(get_fleet)]
CeleryDep = Annotated[Celery, Depends(get_celery)]


def _refusal(principal: Principal, roles: frozenset[Role], action: str) -> str | None:
    """Why ``principal`` may not ``action`` (None: it may)."""
    if principal.role in roles:
        return None
    needed = " or ".join(sorted(r.value for r in roles))
    return f"role '{principal.role.value}' may not {action}: needs {needed}"


def current_principal(
    store: StoreDep, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
) -> Principal:
    """401 without a valid bearer token."""
    if credentials is None or credentials.scheme.lower() != "bearer" or not credentials.credentials:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail="missing bearer token: send 'Authorization: Bearer <token>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    principal = authenticate(store, credentials.credentials)
    if principal is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            detail="invalid or revoked token",
            headers={"WWW-Authenticate": "Bearer"},
        )
    return principal


def require(roles: frozenset[Role], action: str) -> Callable[[Principal], Principal]:
    """A REST dependency admitting only ``roles`` (403 otherwise, naming the role needed)."""

    def check(principal: Annotated[Principal, Depends(current_principal)]) -> Principal:
        why = _refusal(principal, roles, action)
        if why is not None:
            raise HTTPException(status.HTTP_403_FORBIDDEN, detail=why)
        return principal

    check.roles = roles  # type: ignore[attr-defined]  # read by the OpenAPI test: 403 applies unless all roles
    return check


def require_ws(roles: frozenset[Role], action: str) -> Callable[..., Awaitable[Principal]]:
    """The WebSocket dependency admitting only ``roles``: the token comes in the query string."""

    async def check(
        websocket: WebSocket,
        token: Annotated[str, Query(description="a CloudNav token")] = "",
    ) -> Principal:
        store: Store = websocket.app.state.store
        principal = await run_in_threadpool(authenticate, store, token) if token else None
        if principal is None:
            raise WebSocketException(WS_UNAUTHORIZED, "invalid or missing token")
        why = _refusal(principal, roles, action)
        if why is not None:
            raise WebSocketException(WS_FORBIDDEN, why)
        return principal

    check.roles = roles  # type: ignore[attr-defined]
    return check


Reader = Annotated[Principal, Depends(require(READ_ROLES, "read the fleet"))]
Commander = Annotated[Principal, Depends(require(COMMAND_ROLES, "command vehicles"))]
Admin = Annotated[Principal, Depends(require(ADMIN_ROLES, "manage tokens"))]
Auditor = Annotated[Principal, Depends(require(ADMIN_ROLES, "read the audit log"))]
StreamReader = Annotated[Principal, Depends(require_ws(READ_ROLES, "read the fleet"))]
