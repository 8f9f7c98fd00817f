"""Health, metrics, token management and the command audit log."""

from __future__ import annotations

import time
from typing import Any

import redis
from fastapi import APIRouter, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest

from app.api.auth import Role, issue_token
from app.api.deps import Admin, Auditor, Reader, StoreDep
from app.api.errors import ApiError, error_responses
from app.api.schemas import AuditEntryPublic, HealthPublic, TokenCreate, TokenCreatedPublic, TokenPublic
from app.supervision import read_status, status_problems

router = APIRouter()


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
    timeout = st.settings.fleet.health_timeout_s

    def check_redis() -> dict[str, Any]:
        client = redis.Redis.from_url(
            st.settings.redis.url, socket_timeout=timeout, socket_connect_timeout=timeout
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
    supervisor = _supervisor_check(st.settings.data_dir)
    if supervisor is not None:
        checks["supervisor"] = supervisor
    checks["worker"] = (
        _check(check_worker) if checks["redis"]["ok"] else {"ok": False, "error": "redis unreachable"}
    )
    return {"status": "ok" if all(c["ok"] for c in checks.values()) else "degraded", "checks": checks}


def _supervisor_check(data_dir: Any) -> dict[str, Any] | None:
    """The parts of ``cloudnav up`` as its supervisor last wrote them (:mod:`app.supervision`): not ok while
    it has given up on a part, or when it went silent. None when no supervisor runs this system."""
    doc = read_status(data_dir)
    if doc is None or doc.get("state") != "running":
        return None
    problems = status_problems(doc, time.time())
    parts = {name: p.get("state") for name, p in (doc.get("parts") or {}).items()}
    out: dict[str, Any] = {"ok": not problems, "ms": None, "parts": parts}
    if problems:
        out["error"] = "; ".join(problems)
    return out


@router.get(
    "/health",
    tags=["system"],
    response_model=HealthPublic,
    responses={503: {"model": HealthPublic, "description": "Degraded: the same report, a check failed"}},
    summary="Redis, a Celery worker, the store and Zenoh, each checked with a timeout",
)
async def health(request: Request, response: Response) -> dict[str, Any]:
    body = await run_in_threadpool(_health, request)
    response.status_code = 200 if body["status"] == "ok" else 503
    return body


@router.get(
    "/metrics",
    tags=["system"],
    response_class=Response,
    responses={200: {"description": "Prometheus text exposition",
                     "content": {CONTENT_TYPE_LATEST.split(";")[0]: {"schema": {"type": "string"}}}},
               **error_responses(401)},
    summary="Prometheus metrics (a token of any role: the labels name the fleet's agents)",
)
def metrics(request: Request, _: Reader) -> Response:
    return Response(generate_latest(request.app.state.metrics.registry), media_type=CONTENT_TYPE_LATEST)


_ADMIN = error_responses(401, 403)


@router.post("/api/v1/tokens", status_code=status.HTTP_201_CREATED, response_model=TokenCreatedPublic,
             responses=error_responses(401, 403, 422), tags=["auth"], summary="Create a token (operator)")
def create_token(body: TokenCreate, store: StoreDep, _: Admin) -> TokenCreatedPublic:
    secret, row = issue_token(store, body.name, body.role)
    return TokenCreatedPublic(token_id=row.token_id, name=row.name, role=Role(row.role), token=secret)


@router.get("/api/v1/tokens", response_model=list[TokenPublic], responses=_ADMIN, tags=["auth"],
            summary="Every token, revoked ones too (no secrets)")
def list_tokens(store: StoreDep, _: Admin) -> list[TokenPublic]:
    return [
        TokenPublic(token_id=t.token_id, name=t.name, role=Role(t.role), created_unix_s=t.created_unix_s,
                    revoked=t.revoked)
        for t in store.list_tokens()
    ]


@router.delete("/api/v1/tokens/{token_id}", status_code=status.HTTP_204_NO_CONTENT, response_class=Response,
               responses={204: {"description": "Revoked"}, **error_responses(401, 403, 404, 409, 422)},
               tags=["auth"], summary="Revoke a token: it is refused at once (never the last operator token)")
def revoke_token(token_id: str, store: StoreDep, principal: Admin) -> Response:
    tokens = store.list_tokens()
    target = next((t for t in tokens if t.token_id == token_id), None)
    if target is None:
        raise ApiError(404, "token_not_found", f"no token with id '{token_id}'")
    operators = [t for t in tokens if t.role == Role.OPERATOR.value and not t.revoked]
    if target in operators and len(operators) == 1:  # one's own token too: only while another remains
        own = " (your own)" if target.token_id == principal.token_id else ""
        raise ApiError(
            409,
            "last_operator_token",
            f"token '{token_id}'{own} is the last active operator token: create another operator token first",
            reason="the last active operator token cannot be revoked: no one could manage tokens after it",
        )
    store.revoke_token(token_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@router.get("/api/v1/audit", response_model=list[AuditEntryPublic], responses=error_responses(401, 403, 422),
            tags=["auth"], summary="The audit log: every command, goal and stop sent to an agent (operator)")
def audit_log(store: StoreDep, _: Auditor, limit: int = Query(100, ge=1, le=1000)) -> list[AuditEntryPublic]:
    return [
        AuditEntryPublic(audit_id=a.audit_id, t_unix_s=a.t_unix_s, token_id=a.token_id, role=Role(a.role),
                         command=a.command, target_kind=a.target_kind, target_id=a.target_id,
                         params=a.params, result=a.result, status_code=a.status_code)
        for a in store.recent_audit(limit)
    ]
