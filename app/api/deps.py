"""FastAPI dependencies: settings, store, fleet, Celery, and the caller's identity (CONVENTIONS §5)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated

from celery import Celery
from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from app.api.auth import ADMIN_ROLES, COMMAND_ROLES, READ_ROLES, Principal, Role, authenticate
from app.fleet.service import FleetService
from app.settings import Settings
from app.store import Store

_bearer = HTTPBearer(auto_error=False, description="a CloudNav token: `Authorization: Bearer cn_...`")


def get_settings(request: Request) -> Settings:
    return request.app.state.settings  # type: ignore[no-any-return]


def get_store(request: Request) -> Store:
    return request.app.state.store  # type: ignore[no-any-return]


def get_fleet(request: Request) -> FleetService:
    return request.app.state.fleet  # type: ignore[no-any-return]


def get_celery(request: Request) -> Celery:
    return request.app.state.celery  # type: ignore[no-any-return]


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
FleetDep = Annotated[FleetService, Depends(get_fleet)]
CeleryDep = Annotated[Celery, Depends(get_celery)]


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
    """A dependency admitting only ``roles`` (403 otherwise, naming the role needed)."""

    def check(principal: Annotated[Principal, Depends(current_principal)]) -> Principal:
        if principal.role not in roles:
            needed = " or ".join(sorted(r.value for r in roles))
            raise HTTPException(
                status.HTTP_403_FORBIDDEN,
                detail=f"role '{principal.role.value}' may not {action}: needs {needed}",
            )
        return principal

    return check


Reader = Annotated[Principal, Depends(require(READ_ROLES, "read the fleet"))]
Commander = Annotated[Principal, Depends(require(COMMAND_ROLES, "command vehicles"))]
Admin = Annotated[Principal, Depends(require(ADMIN_ROLES, "manage tokens"))]
