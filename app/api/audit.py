"""The audit log of commands: every command, goal and stop sent to a vehicle or robot through the API is
recorded in the store (token id and role, command, target, parameters, outcome), whatever its outcome, and
operators read it at ``GET /api/v1/audit``."""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

from starlette.exceptions import HTTPException

from app.api.auth import Principal
from app.api.errors import DOMAIN_ERRORS, domain_error
from app.store import AuditRecord, Store

__all__ = ["audited"]

log = logging.getLogger(__name__)

T = TypeVar("T")

ACCEPTED = "accepted"


def _outcome(exc: Exception) -> tuple[str, int]:
    if isinstance(exc, HTTPException):
        return str(getattr(exc, "code", None) or f"http_{exc.status_code}"), exc.status_code
    if any(isinstance(exc, cls) for cls in DOMAIN_ERRORS):
        status_code, code, *_ = domain_error(exc)
        return code, status_code
    return "internal_error", 500


def audited(
    store: Store,
    principal: Principal,
    command: str,
    target_kind: str,
    target_id: str,
    params: Mapping[str, Any],
    action: Callable[[], T],
    *,
    status_code: int = 200,
) -> T:
    """Run ``action`` (the route's work) and record it: ``accepted`` and ``status_code``, or the error's code
    and status (the error is re-raised)."""
    try:
        out = action()
    except Exception as exc:
        result, code = _outcome(exc)
        _record(store, principal, command, target_kind, target_id, params, result, code)
        raise
    _record(store, principal, command, target_kind, target_id, params, ACCEPTED, status_code)
    return out


def _record(store: Store, principal: Principal, command: str, target_kind: str, target_id: str,
            params: Mapping[str, Any], result: str, status_code: int) -> None:
    row = AuditRecord(uuid.uuid4().hex, time.time(), principal.token_id, principal.role.value, command,
                      target_kind, target_id, dict(params), result, status_code)
    try:
        store.add_audit(row)
    except Exception:  # the command itself has happened: say loudly that its record is missing
        log.exception("audit: could not record %s %s/%s by token %s (%s)", command, target_kind, target_id,
                      principal.token_id, result)
