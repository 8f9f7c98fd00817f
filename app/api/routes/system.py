"""Health, metrics and token management."""

from __future__ import annotations

import time
from typing import Any

import redis
from fastapi import APIRouter, HTTPException, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from app.api.auth import issue_token
from app.api.deps import Admin, StoreDep
from app.api.schemas import TokenCreated, TokenIn, TokenOut

router = APIRouter(tags=["system"])


def _check(fn: Any) -> dict[str, Any]:
    t0 = time.monotonic()
    try:
        detail = fn()
        return {"ok": True, "ms": round((time.monotonic() - t0) * 1000, 1), **(detail or {})}
    except Exception as exc:
        return {
            "ok": False,
            "ms": round((time.monotonic() - t0) * 1000, 1),
            "error": f"{type(exc).__name__}: {exc}",
        }


def _health(request: Request) -> dict[str, Any]:
    st = request.app.state
    timeout = st.settings.health_timeout_s

    def check_redis() -> dict[str, Any]:
        client = redis.Redis.from_url(
            st.settings.redis_url, socket_timeout=timeout, socket_connect_timeout=timeout
        )
        try:
            client.ping()
        finally:
            client.close()
        return {}

    def check_worker() -> dict[str, Any]:
        result = st.celery.send_task("cloudnav.health")
        try:
            answer = result.get(timeout=timeout)
        finally:
            result.forget()
        return {"worker": answer}

    def check_store() -> dict[str, Any]:
        st.store.ping()
        return {"dialect": st.store.engine.dialect.name}

    def check_zenoh() -> dict[str, Any]:
        bus = st.fleet.bus
        if bus is None or not bus.is_open:
            raise RuntimeError("zenoh session not open")
        return {"zid": bus.zid(), "listen": bus.listen}

    checks = {"redis": _check(check_redis), "store": _check(check_store), "zenoh": _check(check_zenoh)}
    checks["worker"] = (
        _check(check_worker) if checks["redis"]["ok"] else {"ok": False, "error": "redis unreachable"}
    )
    return {"status": "ok" if all(c["ok"] for c in checks.values()) else "degraded", "checks": checks}


@router.get("/health", summary="Redis, a Celery worker, the store and Zenoh, each checked with a timeout")
async def health(request: Request) -> JSONResponse:
    body = await run_in_threadpool(_health, request)
    return JSONResponse(body, status_code=200 if body["status"] == "ok" else 503)


@router.get("/metrics", summary="Prometheus metrics", response_class=Response)
def metrics(request: Request) -> Response:
    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)


@router.post(
    "/api/v1/tokens", status_code=status.HTTP_201_CREATED, response_model=TokenCreated, tags=["auth"]
)
def create_token(body: TokenIn, store: StoreDep, _: Admin) -> TokenCreated:
    secret, row = issue_token(store, body.name, body.role)
    return TokenCreated(token_id=row.token_id, name=row.name, role=row.role, token=secret)


@router.get("/api/v1/tokens", response_model=list[TokenOut], tags=["auth"])
def list_tokens(store: StoreDep, _: Admin) -> list[TokenOut]:
    return [
        TokenOut(
            token_id=t.token_id, name=t.name, role=t.role, created_unix_s=t.created_unix_s, revoked=t.revoked
        )
        for t in store.list_tokens()
    ]


@router.delete("/api/v1/tokens/{token_id}", status_code=status.HTTP_204_NO_CONTENT, tags=["auth"])
def revoke_token(token_id: str, store: StoreDep, _: Admin) -> Response:
    if not store.revoke_token(token_id):
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=f"no token with id '{token_id}'")
    return Response(status_code=status.HTTP_204_NO_CONTENT)
