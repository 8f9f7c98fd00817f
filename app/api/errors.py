"""One error body for every error the API answers (CONVENTIONS §11), made only by the handlers here.

Every 4xx, and every 5xx the API itself produces, has the body::

    {"error": {"code": "unknown_planner", "field": "planner", "reason": "...", "message": "..."}}

``code`` is a stable machine-readable string, ``field`` the dotted path of the failing request field
(list items as ``[i]``, no leading ``body``; ``null`` when no single field is at fault), ``reason`` why,
about that field, and ``message`` a sentence for people. Input values are never echoed back.

Routes raise; :data:`EXCEPTION_HANDLERS` (registered once, in :func:`app.api.main.create_app`) answers:

* FastAPI's :class:`~fastapi.exceptions.RequestValidationError` (pydantic: types, ranges, discriminated
  unions) -> 422, ``code`` = pydantic's error type (``missing``, ``greater_than``, ``union_tag_invalid`` …);
* :class:`~starlette.exceptions.HTTPException` (401/403/404/409/503/504 …, and :class:`ApiError`, which names
  its own ``code`` and ``field``) -> its status, headers kept (401 keeps ``WWW-Authenticate: Bearer``);
* the typed domain errors -> the status and code of :data:`DOMAIN_ERRORS`, the one table;
* anything else -> 500 ``internal_error`` (logged; nothing of it is shown).

WebSockets are accepted and then closed with the code of the :class:`~starlette.exceptions.WebSocketException`
(4401 bad or missing token, 4403 wrong role, 4404 no such resource, 1008 bad parameters), so a browser sees
the code instead of a refused handshake (1006).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import zenoh
from fastapi import status
from fastapi.exceptions import RequestValidationError, WebSocketRequestValidationError
from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from sqlalchemy.exc import OperationalError as StoreOperationalError
from sqlalchemy.exc import TimeoutError as StorePoolTimeout
from starlette.exceptions import HTTPException, WebSocketException
from starlette.requests import Request
from starlette.websockets import WebSocket, WebSocketState

from app.coordinator.exceptions import (
    MissionError,
    MissionNotFound,
    MissionRefused,
    MissionRequestInvalid,
    VehicleUnavailable,
)
from app.fleet.bus import BusError
from app.fleet.pki import AgentAlreadyEnrolled, AgentNotEnrolled, AgentRevoked, PkiError, PkiLocked
from app.navigation.exceptions import (
    GoalBlocked,
    InvalidParameter,
    NavigationError,
    NoPathFound,
    OutsideMap,
    PlannerTimedOut,
    StartBlocked,
    UnknownPlanner,
)
from app.navigator.maps.exceptions import InvalidJobRequest, InvalidTransition, RiskJobError
from app.navigator.maps.formats.exceptions import (
    MalformedED269Error,
    MalformedGeoJSONError,
    MapDataError,
    RasterFormatError,
    SourceOutsideAreaError,
)
from app.navigator.robots.maps import MapError
from app.navigator.uav.exceptions import (
    EndpointOutsideMap,
    ForbiddenEndpoint,
    NotRepairable,
    ParameterOutOfRange,
    PlanningServiceError,
    PlanRequestInvalid,
    QgcPlanError,
    StateMissing,
    UnknownMapVersion,
    UnknownPlannerName,
)
from app.riskmap.exceptions import (
    InvalidAircraft,
    InvalidGeometryError,
    InvalidMission,
    InvalidRiskParams,
    LayerShapeError,
    MapInputError,
    MapTooLargeError,
    PhysicsInputError,
    RiskMapError,
    UnknownAircraft,
    UnknownCRSError,
)

__all__ = [
    "DOMAIN_ERRORS",
    "ERROR_SCHEMA_REF",
    "EXCEPTION_HANDLERS",
    "ApiError",
    "ErrorDetail",
    "ErrorPublic",
    "error_responses",
    "http_error_response",
    "openapi_error_responses",
]

log = logging.getLogger(__name__)

#: Longest ``reason`` / ``message`` sent (a validator's text may quote its input).
MAX_TEXT = 300


# ------------------------------------------------------------------------------------------- the body
class ErrorDetail(BaseModel):
    """What went wrong."""

    code: str = Field(description="stable machine-readable cause: 'missing', 'not_found', 'unknown_planner'")
    field: str | None = Field(
        description="dotted path of the failing request field (items as [i]), or null when no one field is"
    )
    reason: str = Field(description="why, about that field")
    message: str = Field(description="a sentence for people")


class ErrorPublic(BaseModel):
    """The body of every error response."""

    error: ErrorDetail


class ApiError(HTTPException):
    """An HTTP error raised by a route that names its own ``code`` (and the ``field`` at fault, if one is)."""

    def __init__(
        self,
        status_code: int,
        code: str,
        message: str,
        *,
        field: str | None = None,
        reason: str | None = None,
        headers: Mapping[str, str] | None = None,
    ) -> None:
        super().__init__(status_code, detail=message, headers=dict(headers) if headers else None)
        self.code = code
        self.field = field
        self.reason = reason or message


def _cause(exc: Exception) -> str:
    return str(getattr(exc, "cause", "invalid"))


def _own_code(exc: Exception) -> str:
    return str(getattr(exc, "code", "invalid"))


#: Every typed domain error the API may meet: its HTTP status and ``code`` (a string, or a function of the
#: exception when the error carries its own stable id). Looked up along the exception's MRO, so a subclass
#: not listed answers as its nearest listed base; ``tests/app/api/test_errors.py`` checks that every class
#: of the domain ``exceptions`` modules is listed.
DOMAIN_ERRORS: dict[type[Exception], tuple[int, str | Callable[[Exception], str]]] = {
    # app.coordinator (missions): the code is the error's own (vehicle_busy, unknown_mission_type …)
    MissionRequestInvalid: (422, _own_code),
    MissionNotFound: (404, _own_code),
    VehicleUnavailable: (409, _own_code),
    MissionRefused: (409, _own_code),
    MissionError: (409, _own_code),
    # app.navigator.maps (risk-map jobs)
    InvalidJobRequest: (422, "invalid_riskmap_request"),
    InvalidTransition: (409, "invalid_job_transition"),
    RiskJobError: (409, "riskmap_job_error"),
    # app.navigator.uav (plans and repairs): ``cause`` is the code (start_outside_map, goal_forbidden …)
    UnknownMapVersion: (422, _cause),
    EndpointOutsideMap: (422, _cause),
    ForbiddenEndpoint: (422, _cause),
    UnknownPlannerName: (422, _cause),
    ParameterOutOfRange: (422, _cause),
    PlanRequestInvalid: (422, _cause),
    NotRepairable: (409, "not_repairable"),
    StateMissing: (409, "repair_state_missing"),
    QgcPlanError: (422, "invalid_qgc_plan"),
    PlanningServiceError: (409, "planning_error"),
    # app.navigation (planners)
    StartBlocked: (422, "start_blocked"),
    GoalBlocked: (422, "goal_blocked"),
    OutsideMap: (422, "outside_map"),
    NoPathFound: (422, "no_path"),
    PlannerTimedOut: (504, "planner_timed_out"),
    UnknownPlanner: (422, "unknown_planner"),
    InvalidParameter: (422, "invalid_parameter"),
    NavigationError: (422, "navigation_error"),
    # app.navigator.maps.formats (file formats)
    MalformedGeoJSONError: (422, "malformed_geojson"),
    MalformedED269Error: (422, "malformed_ed269"),
    RasterFormatError: (422, "unreadable_raster"),
    SourceOutsideAreaError: (422, "source_outside_area"),
    MapDataError: (422, "malformed_map_data"),
    # app.riskmap (risk model inputs)
    InvalidGeometryError: (422, "invalid_geometry"),
    UnknownCRSError: (422, "unknown_crs"),
    MapTooLargeError: (422, "map_too_large"),
    LayerShapeError: (422, "layer_shape_mismatch"),
    MapInputError: (422, "invalid_map_input"),
    InvalidAircraft: (422, "invalid_aircraft"),
    UnknownAircraft: (422, "unknown_aircraft"),
    InvalidMission: (422, "invalid_mission"),
    InvalidRiskParams: (422, "invalid_risk_params"),
    PhysicsInputError: (422, "invalid_physics_input"),
    RiskMapError: (422, "riskmap_error"),
    # app.navigator.robots (robot maps: unknown id or unreadable files)
    MapError: (404, "robot_map_not_found"),
    # app.fleet.pki (agent identities)
    AgentAlreadyEnrolled: (409, "agent_already_enrolled"),
    AgentRevoked: (409, "agent_revoked"),
    AgentNotEnrolled: (404, "agent_not_enrolled"),
    PkiLocked: (503, "pki_locked"),
    PkiError: (503, "pki_unavailable"),
    # app.fleet.bus: the session is closed (Zenoh off, or the router re-opening after an enrolment), or
    # Zenoh itself failed (the router could not re-open on its port within its 3 s)
    BusError: (503, "bus_unavailable"),
    zenoh.ZError: (503, "bus_unavailable"),
}

#: The code of an HTTPException that names none, by status.
_HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    403: "forbidden",
    404: "not_found",
    405: "method_not_allowed",
    409: "conflict",
    413: "payload_too_large",
    415: "unsupported_media_type",
    422: "unprocessable",
    429: "too_many_requests",
    500: "internal_error",
    502: "bad_gateway",
    503: "service_unavailable",
    504: "gateway_timeout",
}


def _clip(text: str, limit: int = MAX_TEXT) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _body(code: str, field: str | None, reason: str, message: str) -> dict[str, Any]:
    return {"error": {"code": code, "field": field, "reason": _clip(reason), "message": _clip(message)}}


def _answer(
    status_code: int,
    code: str,
    field: str | None,
    reason: str,
    message: str | None = None,
    headers: Mapping[str, str] | None = None,
) -> JSONResponse:
    if message is None:
        message = f"{field}: {reason}" if field else reason
    return JSONResponse(
        _body(code, field, reason, message), status_code=status_code, headers=dict(headers or {}) or None
    )


# ------------------------------------------------------------------------------------ validation errors
def _field_path(loc: Sequence[int | str], body: Any, kind: str) -> str | None:
    """The dotted path of a pydantic ``loc`` in the request, with no leading ``body``.

    The labels pydantic adds for union members (a discriminator's tag, ``str``, ``dict[str,any]``) are
    dropped: they are the parts that are no key or index of the input at that point (except a key that is
    ``missing``).
    """
    parts = list(loc)
    if parts and parts[0] == "body":
        parts = parts[1:]
    else:
        body = None  # query, path, header: keep the location as given
    out = ""
    node, walking = body, body is not None
    for i, part in enumerate(parts):
        if walking:
            in_list = isinstance(node, list) and isinstance(part, int) and 0 <= part < len(node)
            if (isinstance(node, Mapping) and part in node) or in_list:
                node = node[part]
            elif isinstance(node, Mapping) and i == len(parts) - 1 and kind == "missing":
                walking = False
            else:
                continue  # a union member's label
        out += f"[{part}]" if isinstance(part, int) else ("." if out else "") + str(part)
    return out or None


def _validation_answer(errors: Sequence[Any], body: Any) -> tuple[str, str | None, str, str]:
    first = errors[0] if errors else {"type": "invalid", "loc": (), "msg": "invalid request"}
    kind = str(first.get("type", "invalid"))
    reason = str(first.get("msg", "invalid value"))
    if kind == "json_invalid":
        err = (first.get("ctx") or {}).get("error")
        return "invalid_json", None, f"{reason}: {err}" if err else reason, "the body is not valid JSON"
    field = _field_path(first.get("loc", ()), body, kind)
    if kind in ("union_tag_invalid", "union_tag_not_found"):  # name the tag; pydantic's text quotes the input
        ctx = first.get("ctx") or {}
        tag = str(ctx.get("discriminator", "")).strip("'\"")
        if tag:
            field = f"{field}.{tag}" if field else tag
        expected = ctx.get("expected_tags")
        reason = f"must be one of {expected}" if expected else "is required (it selects the variant)"
    message = f"{field}: {reason}" if field else f"request: {reason}"
    if len(errors) > 1:
        message += f" (and {len(errors) - 1} more)"
    return kind, field, reason, message


async def _request_validation_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, RequestValidationError)
    code, field, reason, message = _validation_answer(exc.errors(), exc.body)
    return _answer(status.HTTP_422_UNPROCESSABLE_CONTENT, code, field, reason, message)


def http_error_response(exc: HTTPException) -> JSONResponse:
    """The one error body of an :class:`HTTPException` (or :class:`ApiError`): what its handler answers, and
    what a pure ASGI middleware (outside the handlers, :mod:`app.api.middleware`) sends."""
    code = getattr(exc, "code", None) or _HTTP_CODES.get(exc.status_code, f"http_{exc.status_code}")
    detail = exc.detail if isinstance(exc.detail, str) else str(exc.detail)
    reason = getattr(exc, "reason", None) or detail
    return _answer(exc.status_code, code, getattr(exc, "field", None), reason, detail, exc.headers)


async def _http_error(request: Request, exc: Exception) -> JSONResponse:
    assert isinstance(exc, HTTPException)
    if _unreadable_body(exc):
        return _answer(status.HTTP_422_UNPROCESSABLE_CONTENT, "invalid_json", None,
                       f"the body cannot be read as JSON ({type(exc.__cause__).__name__})",
                       "the body is not valid JSON")
    return http_error_response(exc)


def _unreadable_body(exc: HTTPException) -> bool:
    """FastAPI's own 400 for a body it could not decode at all (not UTF-8: ``UnicodeDecodeError``), which no
    route declares: it is the same fault as a JSON syntax error (422 ``invalid_json``), so it answers so."""
    return (exc.status_code == 400 and not isinstance(exc, ApiError)
            and isinstance(exc.__cause__, UnicodeDecodeError | ValueError))


def domain_error(exc: Exception) -> tuple[int, str, str | None, str, str]:
    """``(status, code, field, reason, message)`` of a domain error, from :data:`DOMAIN_ERRORS`."""
    for cls in type(exc).__mro__:
        if cls in DOMAIN_ERRORS:
            status_code, code = DOMAIN_ERRORS[cls]
            break
    else:  # pragma: no cover - only registered classes reach the handler
        status_code, code = 500, "internal_error"
    name = code(exc) if callable(code) else code
    field = getattr(exc, "field", None)
    reason = getattr(exc, "reason", None) or str(exc)
    return status_code, name, field if isinstance(field, str) and field else None, str(reason), str(exc)


async def _domain_error(request: Request, exc: Exception) -> JSONResponse:
    status_code, code, field, reason, message = domain_error(exc)
    return _answer(status_code, code, field, reason, message)


#: what ``Retry-After`` says when the store (database) cannot be reached
STORE_RETRY_AFTER_S = 2


async def _store_unavailable(request: Request, exc: Exception) -> JSONResponse:
    """The store's database is unreachable (PostgreSQL restarting, a connection cut, SQLite locked): 503
    ``store_unavailable`` with ``Retry-After``, at once (the driver fails fast), never a 500."""
    first = str(getattr(exc, "orig", None) or exc).strip().splitlines()[:1]
    log.warning("store unavailable on %s %s: %s", request.method, request.url.path, first[0] if first else "")
    return _answer(503, "store_unavailable", None, "the store (database) cannot be reached",
                   f"the store (database) cannot be reached; try again in {STORE_RETRY_AFTER_S} s",
                   headers={"Retry-After": str(STORE_RETRY_AFTER_S)})


async def _unhandled_error(request: Request, exc: Exception) -> JSONResponse:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    return _answer(500, "internal_error", None, "internal server error", "the server failed: see its log")


# ------------------------------------------------------------------------------------------ WebSockets
async def close_websocket(websocket: WebSocket, code: int, reason: str) -> None:
    """Accept (if not yet), then close with ``code``: a browser sees 4401/4403, not a refused handshake."""
    if websocket.application_state is WebSocketState.CONNECTING:
        await websocket.accept()
    if websocket.application_state is WebSocketState.CONNECTED:
        await websocket.close(code=code, reason=reason.encode()[:120].decode(errors="ignore"))


async def _websocket_error(websocket: WebSocket, exc: Exception) -> None:
    assert isinstance(exc, WebSocketException)
    await close_websocket(websocket, exc.code, exc.reason or "")


async def _websocket_validation_error(websocket: WebSocket, exc: Exception) -> None:
    assert isinstance(exc, WebSocketRequestValidationError)
    _, field, reason, _ = _validation_answer(exc.errors(), None)
    text = f"{field}: {reason}" if field else reason
    await close_websocket(websocket, status.WS_1008_POLICY_VIOLATION, text)


#: The handlers, for ``FastAPI(exception_handlers=...)``.
EXCEPTION_HANDLERS: dict[Any, Callable[..., Any]] = {
    RequestValidationError: _request_validation_error,
    WebSocketRequestValidationError: _websocket_validation_error,
    WebSocketException: _websocket_error,
    HTTPException: _http_error,
    **{cls: _domain_error for cls in DOMAIN_ERRORS},
    StoreOperationalError: _store_unavailable,
    StorePoolTimeout: _store_unavailable,  # no free pooled connection within store.timeout_s
    Exception: _unhandled_error,
}


# ------------------------------------------------------------------------------------------ OpenAPI
_DESCRIPTIONS = {
    400: "Bad request",
    401: "Missing, invalid or revoked token (send `Authorization: Bearer <token>`)",
    403: "The token's role may not do this",
    404: "No such resource",
    409: "The resource's state does not allow this now",
    413: "The request body is larger than the API reads (`CLOUDNAV_API_MAX_BODY_BYTES`, or "
         "`CLOUDNAV_API_MAX_UPLOAD_BYTES` under `/api/v1/riskmaps`)",
    422: "Invalid request: `error.field` names the failing field, `error.reason` says why",
    429: "Too many requests that change something with this token (`rate_limited`): wait `Retry-After` "
         "seconds",
    502: "The agent accepted the command but it failed",
    503: "A service the request needs is not available (`broker_unavailable`: the job queue; "
         "`store_unavailable`: the database; both with `Retry-After`)",
    504: "No answer in time",
}

_RETRY_AFTER = {"description": "whole seconds to wait before trying again", "schema": {"type": "integer",
                                                                                     "minimum": 1}}

#: the headers an error status is declared with
_HEADERS: dict[int, dict[str, dict[str, Any]]] = {
    401: {"WWW-Authenticate": {"description": "`Bearer`", "schema": {"type": "string"}}},
    429: {"Retry-After": {**_RETRY_AFTER, "required": True}},
    503: {"Retry-After": {**_RETRY_AFTER, "description": "whole seconds to wait before trying again (sent "
                                                         "with `broker_unavailable`, `store_unavailable`)"}},
}


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """The ``responses=`` entries of these error statuses, each with the one error body as its schema."""
    out: dict[int | str, dict[str, Any]] = {}
    for s in statuses:
        entry: dict[str, Any] = {"model": ErrorPublic, "description": _DESCRIPTIONS[s]}
        if s in _HEADERS:
            entry["headers"] = _HEADERS[s]
        out[s] = entry
    return out


ERROR_SCHEMA_REF = "#/components/schemas/ErrorPublic"


def openapi_error_responses(*statuses: int) -> dict[str, dict[str, Any]]:
    """The same entries as :func:`error_responses`, as they are in the OpenAPI document (for the statuses
    the app declares on every route they apply to after the routes are built, :mod:`app.api.main`)."""
    out: dict[str, dict[str, Any]] = {}
    for s in statuses:
        entry: dict[str, Any] = {"description": _DESCRIPTIONS[s],
                                 "content": {"application/json": {"schema": {"$ref": ERROR_SCHEMA_REF}}}}
        if s in _HEADERS:
            entry["headers"] = _HEADERS[s]
        out[str(s)] = entry
    return out
