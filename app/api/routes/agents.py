"""Agent identity on the bus: enrol an agent (its certificate and key, shown once) and revoke one.

``POST /agents/{id}/enrol`` (operator) issues the agent's certificate from the fleet CA, whose common name
is the agent id, with a fresh private key that the cloud does not keep: the answer is the only copy.
``POST /agents/{id}/revoke`` (operator) cuts the agent off the bus at once (the router re-opens without
its access-control rules) and the id is never issued again. ``GET /agents`` lists the enrolments.
Every enrolment and revocation is an event in ``/events`` naming the token that did it.
"""

from __future__ import annotations

from typing import Literal

from fastapi import APIRouter, HTTPException, Path, status
from fastapi.concurrency import run_in_threadpool
from pydantic import BaseModel, Field

from app.api.deps import Admin, FleetDep
from app.fleet.pki import AgentAlreadyEnrolled, AgentNotEnrolled, AgentRevoked, Enrolment, PkiError

router = APIRouter(prefix="/api/v1", tags=["agents"])

AgentIdPath = Path(pattern=r"^[A-Za-z0-9_-]{1,64}$", description="the agent id (key chunk of its topics)")


class EnrolIn(BaseModel):
    """What kind of agent to enrol."""

    kind: Literal["uav", "robot"] = Field(description="'uav' (a drone's UAS agent) or 'robot'")
    validity_days: int = Field(default=365, ge=1, le=3650, description="certificate lifetime")


class EnrolmentOut(BaseModel):
    """An enrolment as the CA records it (no secret in it)."""

    agent_id: str
    kind: str
    serial_hex: str
    sha256_hex: str = Field(description="SHA-256 fingerprint of the certificate")
    enrolled_unix_s: float
    not_after_unix_s: float
    revoked_unix_s: float | None
    active: bool


class IdentityOut(EnrolmentOut):
    """A new enrolment with the agent's identity: write the three PEMs to ``ca.pem``, ``cert.pem`` and
    ``key.pem`` of a folder and start the agent with ``--identity <folder>``. Shown once."""

    ca_certificate_pem: str
    certificate_pem: str
    private_key_pem: str
    bus_secured: bool = Field(description="whether the running router enforces TLS and access control")


class RevokedOut(EnrolmentOut):
    """A revoked enrolment and how long the cut took."""

    cut_off_s: float | None = Field(description="seconds from the revocation to the router without the agent")


def _out(rec: Enrolment) -> dict[str, object]:
    return rec.public()


@router.get("/agents", response_model=list[EnrolmentOut], summary="Every enrolled agent, revoked ones too")
def list_enrolments(fleet: FleetDep, _: Admin) -> list[dict[str, object]]:
    return [_out(e) for e in fleet.enrolments()]


@router.post(
    "/agents/{agent_id}/enrol",
    response_model=IdentityOut,
    status_code=status.HTTP_201_CREATED,
    summary="Enrol an agent: its certificate and private key, returned once",
)
async def enrol_agent(
    body: EnrolIn, fleet: FleetDep, who: Admin, agent_id: str = AgentIdPath
) -> dict[str, object]:
    try:
        rec, ident = await run_in_threadpool(fleet.enrol, agent_id, body.kind, _actor(who))
    except (AgentAlreadyEnrolled, AgentRevoked) as exc:
        raise HTTPException(status.HTTP_409_CONFLICT, detail=str(exc)) from None
    except ValueError as exc:
        raise HTTPException(status.HTTP_422_UNPROCESSABLE_CONTENT, detail=str(exc)) from None
    except PkiError as exc:
        raise HTTPException(status.HTTP_503_SERVICE_UNAVAILABLE, detail=str(exc)) from None
    return {
        **_out(rec),
        "ca_certificate_pem": ident.ca_pem.decode(),
        "certificate_pem": ident.cert_pem.decode(),
        "private_key_pem": ident.key_pem.decode(),
        "bus_secured": fleet.bus_secured,
    }


@router.post(
    "/agents/{agent_id}/revoke", response_model=RevokedOut, summary="Revoke an agent: cut off the bus at once"
)
async def revoke_agent(fleet: FleetDep, who: Admin, agent_id: str = AgentIdPath) -> dict[str, object]:
    try:
        rec = await run_in_threadpool(fleet.revoke, agent_id, _actor(who))
    except AgentNotEnrolled as exc:
        raise HTTPException(status.HTTP_404_NOT_FOUND, detail=str(exc)) from None
    return {**_out(rec), "cut_off_s": fleet.last_revocation_s}


def _actor(who: object) -> str:
    token_id = getattr(who, "token_id", "?")
    role = getattr(getattr(who, "role", None), "value", "?")
    return f"token {token_id} ({role})"
