"""Public request and response schemas of the REST API."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator

from app.api.auth import Role
from protocol import RobotCommand, UavCommand

MAX_TAKEOFF_ALTITUDE_M = 500.0


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class UavCommandIn(_In):
    """A command for a drone; ``takeoff`` needs ``params.altitude_m`` in (0, 500]."""

    name: UavCommand
    params: dict[str, Any] = Field(default_factory=dict)
    timeout_s: float = Field(default=5.0, gt=0, le=60)

    @model_validator(mode="after")
    def _check_params(self) -> UavCommandIn:
        if self.name is UavCommand.TAKEOFF:
            alt = self.params.get("altitude_m")
            if alt is None:
                raise ValueError("params.altitude_m is required for takeoff")
            if (
                not isinstance(alt, int | float)
                or isinstance(alt, bool)
                or not 0 < alt <= MAX_TAKEOFF_ALTITUDE_M
            ):
                raise ValueError(
                    f"params.altitude_m must be a number in (0, {MAX_TAKEOFF_ALTITUDE_M:g}], got {alt!r}"
                )
        return self


class RobotCommandIn(_In):
    """A command for a ground robot (``velocity``: v_mps, w_radps, duration_s; ``goto``: x_m, y_m)."""

    name: RobotCommand
    params: dict[str, Any] = Field(default_factory=dict)
    timeout_s: float = Field(default=5.0, gt=0, le=60)


class CommandOut(BaseModel):
    """The outcome of a command, as acknowledged by the agent."""

    command_id: str
    result: str
    message: str
    t_unix_s: float


class LinkOut(BaseModel):
    kind: str
    id: str
    state: str
    rtt_ms: float | None
    since_unix_s: float
    present: bool
    agent_view: dict[str, Any] | None


class TokenIn(_In):
    name: str = Field(min_length=1, max_length=120)
    role: Role


class TokenCreated(BaseModel):
    token_id: str
    name: str
    role: str
    token: str = Field(description="the secret; shown only once")


class TokenOut(BaseModel):
    token_id: str
    name: str
    role: str
    created_unix_s: float
    revoked: bool
