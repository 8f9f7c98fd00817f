"""FastAPI dependencies: settings, store, fleet, Celery, and the caller's identity (CONVENTIONS §5).

REST routes authenticate with ``Authorization: Bearer <token>`` only (401 without, 403 for a role that may
not); WebSocket routes with ``?token=`` only (browsers cannot set headers on a WebSocket): a refused stream is
accepted, then closed with 4401 (bad or missing token) or 4403 (wrong role) — see :mod:`app.api.errors`.

A mutating REST request (POST/PUT/PATCH/DELETE under ``/api/v1``) of an authenticated token is counted by
the per-token rate limit (:mod:`app.api.ratelimit`, 429) in :func:`current_principal`, after the token is
known to be valid. Routes hand jobs to the workers through :class:`Broker` (``BrokerDep``): 503
``broker_unavailable`` when the queue cannot take them, fast.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Awaitable, Callable
from typing import Annotated, Any

from celery import Celery
from fastapi import Depends, HTTPException, Query, WebSocket, WebSocketException, status
from fastapi.concurrency import run_in_threadpool
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from kombu.exceptions import OperationalError
from redis.exceptions import RedisError
from starlette.requests import HTTPConnection, Request

from app.api.auth import ADMIN_ROLES, COMMAND_ROLES, READ_ROLES, Principal, Role, authenticate, hash_token
from app.api.errors import ApiError
from app.api.ratelimit import RateLimiter, counts, quick_redis
from app.fleet.service import FleetService
from app.settings import Settings
from app.store import Store

_bearer = HTTPBearer(auto_error=False, description="a CloudNav token: `Authorization: Bearer cn_...`")

WS_UNAUTHORIZED = 4401
WS_FORBIDDEN = 4403
WS_NOT_FOUND = 4404

#: ``Retry-After`` of a 503 ``broker_unavailable`` (seconds)
BROKER_RETRY_AFTER_S = 5

log = logging.getLogger(__name__)
_lazy = threading.RLock()  # re-entrant: the limiter is made with the Redis client


def get_settings(conn: HTTPConnection) -> Settings:
    return conn.app.state.settings  # type: ignore[no-any-return]


def get_store(conn: HTTPConnection) -> Store:
    return conn.app.state.store  # type: ignore[no-any-return]


def get_fleet(conn: HTTPConnection) -> FleetService:
    return conn.app.state.fleet  # type: ignore[no-any-return]


def get_celery(conn: HTTPConnection) -> Celery:
    return conn.app.state.celery  # type: ignore[no-any-return]


def _app_client(conn: HTTPConnection, name: str, make: Callable[[], Any]) -> Any:
    """``app.state.<name>``, made on first use (no I/O: a Redis client connects on its first command)."""
    state = conn.app.state
    client = getattr(state, name, None)
    if client is None:
        with _lazy:
            client = getattr(state, name, None)
            if client is None:
                client = make()
                setattr(state, name, client)
    return client


def get_quick_redis(conn: HTTPConnection) -> Any:
    """The request path's Redis client (``settings.redis.url``, 0.5 s time-outs, no retries)."""
    return _app_client(conn, "quick_redis", lambda: quick_redis(get_settings(conn).redis.url))


def get_ratelimiter(conn: HTTPConnection) -> RateLimiter:
    api = get_settings(conn).api
    return _app_client(  # type: ignore[no-any-return]
        conn, "ratelimit", lambda: RateLimiter(get_quick_redis(conn), api.rate_per_min, api.rate_burst)
    )


class BrokerUnavailable(ApiError):
    """503 ``broker_unavailable`` with ``Retry-After``: the job queue (Redis) cannot take a job now."""

    def __init__(self, cause: str) -> None:
        super().__init__(
            503,
            "broker_unavailable",
            "the job queue (Redis) is not reachable: the job was not accepted and nothing waits in a queue; "
            f"try again in {BROKER_RETRY_AFTER_S} s",
            reason=f"job queue unreachable ({cause})",
            headers={"Retry-After": str(BROKER_RETRY_AFTER_S)},
        )


class Broker:
    """How routes hand jobs to the workers. :meth:`check` pings the broker with a short time-out (call it
    before recording a job); :meth:`send_task` publishes once, without Celery's publish retries and without
    subscribing to a result (the API reads job states from the store, never Celery results: the Redis
    result backend's subscribe is what retried for 19 s in an outage). Both raise :class:`BrokerUnavailable`.
    """

    def __init__(self, celery: Celery, redis: Any) -> None:
        self.celery, self.redis = celery, redis

    def check(self) -> None:
        try:
            self.redis.ping()
        except RedisError as exc:
            raise BrokerUnavailable(type(exc).__name__) from None

    def send_task(self, name: str, args: list[str]) -> None:
        try:
            self.celery.send_task(name, args=args, ignore_result=True, retry=False)
        except (OperationalError, RedisError, OSError) as exc:
            log.warning("could not enqueue %s%s: %s", name, args, type(exc).__name__)
            raise BrokerUnavailable(type(exc).__name__) from None


def get_broker(conn: HTTPConnection) -> Broker:
    return Broker(get_celery(conn), get_quick_redis(conn))


SettingsDep = Annotated[Settings, Depends(get_settings)]
StoreDep = Annotated[Store, Depends(get_store)]
FleetDep = Annotated[FleetService, Depends(get_fleet)]
CeleryDep = Annotated[Celery, Depends(get_celery)]
BrokerDep = Annotated[Broker, Depends(get_broker)]


def _refusal(principal: Principal, roles: frozenset[Role], action: str) -> str | None:
    """Why ``principal`` may not ``action`` (None: it may)."""
    if principal.role in roles:
        return None
    needed = " or ".join(sorted(r.value for r in roles))
    return f"role '{principal.role.value}' may not {action}: needs {needed}"


def current_principal(
    request: Request,
    store: StoreDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> Principal:
    """401 without a valid bearer token; then a mutating request counts against the token's rate limit
    (429 when over it, :mod:`app.api.ratelimit`)."""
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
    if counts(request.method, request.url.path):
        get_ratelimiter(request).check(hash_token(credentials.credentials))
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
