"""Tokens and health."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import ConfigDict, Field

from app.api.auth import Role
from app.api.schemas.common import CreateModel, PublicModel


class TokenCreate(CreateModel):
    """A new token: who it is for and what it may do."""

    name: str = Field(min_length=1, max_length=120)
    role: Role


class TokenPublic(PublicModel):
    """A stored token (its secret is never shown again)."""

    token_id: str
    name: str
    role: Role
    created_unix_s: float
    revoked: bool


class TokenCreatedPublic(PublicModel):
    """A token just made: the only time its secret is shown."""

    token_id: str
    name: str
    role: Role
    token: str = Field(description="the secret; shown only once")


class AuditEntryPublic(PublicModel):
    """One command sent to a vehicle or robot through the API, whatever its outcome."""

    audit_id: str
    t_unix_s: float
    token_id: str = Field(description="the token that sent it (see GET /api/v1/tokens)")
    role: Role
    command: str = Field(description="the command's name ('arm', 'takeoff', 'velocity' …), 'goal' or 'stop'")
    target_kind: str = Field(description="'uav' or 'robot'")
    target_id: str
    params: dict[str, Any]
    result: str = Field(description="'accepted', else the error code answered ('command_rejected' …)")
    status_code: int = Field(description="the HTTP status answered")


class HealthCheckPublic(PublicModel):
    """One dependency: ``ok``, how long the check took, the error when not ok, and what the check learnt
    (``worker``: the answering process; ``dialect``: the store's; ``zid``, ``listen``: the Zenoh router's)."""

    model_config = ConfigDict(extra="allow")

    ok: bool
    ms: float | None = None
    error: str | None = None


class HealthPublic(PublicModel):
    """Redis, a Celery worker, the store and Zenoh, each checked with a timeout (503 when one fails)."""

    status: Literal["ok", "degraded"]
    checks: dict[str, HealthCheckPublic]
